//! Feeds arbitrary bytes, in arbitrary chunk sizes, to the frame decoder and
//! the controller's session layer: nothing may panic, and a valid frame
//! appended after the garbage must still decode.
#![no_main]

use ballista_shared::frame::{encode_frame, Body, Decoded, Envelope, FrameDecoder};
use ballista_shared::link::LinkConfig;
use ballista_shared::message::{Capabilities, ControllerMessage, HostMessage, PROTOCOL_VERSION};
use ballista_shared::session::ControllerSession;
use ballista_shared::units::JointLimits;
use ballista_shared::MAX_FRAME_LEN;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, bytes)) = data.split_first() else { return };
    let chunk = usize::from(chunk).max(1);

    let mut host_side = FrameDecoder::new();
    let mut ctrl_side = FrameDecoder::new();
    for piece in bytes.chunks(chunk) {
        let mut rest = piece;
        while !rest.is_empty() {
            let (used, _) = host_side.feed::<ControllerMessage>(rest);
            rest = &rest[used..];
        }
        let mut rest = piece;
        while !rest.is_empty() {
            let (used, _) = ctrl_side.feed::<HostMessage>(rest);
            rest = &rest[used..];
        }
    }

    let mut session = ControllerSession::new(
        Capabilities {
            protocol_version: PROTOCOL_VERSION,
            dof: 6,
            servo_period_us: 1000,
            knot_capacity: 256,
            limits: JointLimits::new(),
            max_frame_len: MAX_FRAME_LEN as u16,
            stopped_velocity_rad_s: 0.01,
        },
        200,
        LinkConfig::default(),
    );
    let mut out = [0u8; MAX_FRAME_LEN];
    let mut rest = bytes;
    let mut now = 0u64;
    while !rest.is_empty() {
        let (used, _) = session.receive(rest, now);
        rest = &rest[used..];
        now += 100;
        while session.poll_transmit(now, &mut out).is_some() {}
        let _ = session.poll(now);
    }

    // Resynchronization: after a delimiter, a valid frame decodes.
    let env = Envelope { session_id: 1, seq: 2, ack: 3, credit: 4, body: Body::Reliable(HostMessage::Heartbeat) };
    let n = encode_frame(&env, &mut out).expect("heartbeat fits");
    let mut rest: &[u8] = &[0u8];
    while !rest.is_empty() {
        let (used, _) = ctrl_side.feed::<HostMessage>(rest);
        rest = &rest[used..];
    }
    let (_, got) = ctrl_side.feed::<HostMessage>(&out[..n]);
    assert_eq!(got, Some(Decoded::Frame(env)));
});
