//! Framing: round trips of every message, and corrupt, truncated and garbage
//! streams rejected with typed errors while the decoder recovers at the next
//! frame.

mod common;

use ballista_shared::frame::{
    decode_frame, encode_frame, Body, Decoded, Envelope, FrameDecoder, DELIMITER, MAX_ENVELOPE_LEN,
    MAX_FRAME_LEN,
};
use ballista_shared::message::*;
use ballista_shared::units::*;
use ballista_shared::FrameError;
use common::strategies::*;
use proptest::prelude::*;
use serde::{de::DeserializeOwned, Serialize};

fn body<M: Clone + std::fmt::Debug + 'static>() -> impl Fn(M, u8) -> Body<M> {
    |m, k| match k % 3 {
        0 => Body::Reliable(m),
        1 => Body::Datagram(m),
        _ => Body::Ack,
    }
}

fn frame_of<M: Serialize>(env: &Envelope<M>) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(env, &mut out).expect("every message fits a frame");
    out[..n].to_vec()
}

/// Feeds `bytes` in chunks of `chunk` and collects every outcome.
fn decode_all<M: DeserializeOwned>(bytes: &[u8], chunk: usize) -> Vec<Decoded<M>> {
    let mut dec = FrameDecoder::new();
    let mut out = Vec::new();
    for piece in bytes.chunks(chunk.max(1)) {
        let mut rest = piece;
        while !rest.is_empty() {
            let (used, got) = dec.feed::<M>(rest);
            rest = &rest[used..];
            if let Some(d) = got {
                out.push(d);
            }
        }
    }
    out
}

fn header() -> impl Strategy<Value = (u8, u8, u8, u16, u8)> {
    (
        any::<u8>(),
        any::<u8>(),
        any::<u8>(),
        any::<u16>(),
        any::<u8>(),
    )
}

proptest! {
    #[test]
    fn every_host_message_round_trips(m in host_message(), (s, q, a, c, k) in header(), chunk in 1usize..64) {
        let env = Envelope { session_id: s, seq: q, ack: a, credit: c, body: body()(m, k) };
        let bytes = frame_of(&env);
        prop_assert!(bytes.len() <= MAX_FRAME_LEN);
        prop_assert_eq!(bytes.iter().filter(|&&b| b == 0).count(), 1, "only the delimiter is zero");
        let got = decode_all::<HostMessage>(&bytes, chunk);
        prop_assert_eq!(got, vec![Decoded::Frame(env)]);
    }

    #[test]
    fn every_controller_message_round_trips(m in controller_message(), (s, q, a, c, k) in header(), chunk in 1usize..64) {
        let env = Envelope { session_id: s, seq: q, ack: a, credit: c, body: body()(m, k) };
        let bytes = frame_of(&env);
        let got = decode_all::<ControllerMessage>(&bytes, chunk);
        prop_assert_eq!(got, vec![Decoded::Frame(env)]);
    }

    #[test]
    fn a_flipped_bit_is_rejected_and_the_next_frame_still_decodes(m in host_message(), bit in any::<usize>(), chunk in 1usize..64) {
        let env = Envelope { session_id: 1, seq: 2, ack: 3, credit: 4, body: Body::Reliable(m) };
        let good = frame_of(&env);
        let mut bad = good.clone();
        let i = bit % ((bad.len() - 1) * 8);
        bad[i / 8] ^= 1 << (i % 8);
        let mut stream = bad.clone();
        stream.extend_from_slice(&good);
        let got = decode_all::<HostMessage>(&stream, chunk);
        // The corrupt frame yields an error (or, when the flip created a new
        // delimiter, two errors); never a wrong envelope.
        prop_assert_eq!(got.last(), Some(&Decoded::Frame(env.clone())));
        for d in &got[..got.len() - 1] {
            prop_assert!(matches!(d, Decoded::Error(_)), "corrupt frame decoded as {:?}", d);
        }
        prop_assert!(!got[..got.len() - 1].is_empty());
    }

    #[test]
    fn a_truncated_frame_is_rejected_and_the_next_frame_still_decodes(m in host_message(), cut in any::<usize>()) {
        let env = Envelope { session_id: 9, seq: 0, ack: 0, credit: 0, body: Body::Reliable(m) };
        let good = frame_of(&env);
        let keep = 1 + cut % (good.len() - 2);
        let mut stream = good[..keep].to_vec();
        stream.push(DELIMITER);
        stream.extend_from_slice(&good);
        let got = decode_all::<HostMessage>(&stream, 7);
        prop_assert_eq!(got.len(), 2);
        prop_assert!(matches!(got[0], Decoded::Error(_)));
        prop_assert_eq!(&got[1], &Decoded::Frame(env));
    }

    #[test]
    fn garbage_never_panics_and_frames_after_it_decode(garbage in proptest::collection::vec(any::<u8>(), 0..2000), chunk in 1usize..300) {
        let env = Envelope { session_id: 5, seq: 6, ack: 7, credit: 8, body: Body::Reliable(HostMessage::Heartbeat) };
        let good = frame_of(&env);
        let mut stream = garbage;
        stream.push(DELIMITER);
        stream.extend_from_slice(&good);
        let got = decode_all::<HostMessage>(&stream, chunk);
        prop_assert_eq!(got.last(), Some(&Decoded::Frame(env)));
    }
}

#[test]
fn an_overlong_frame_is_rejected_as_too_long() {
    let mut stream = vec![0x55u8; MAX_FRAME_LEN * 3];
    stream.push(DELIMITER);
    let env = Envelope {
        session_id: 1,
        seq: 1,
        ack: 1,
        credit: 1,
        body: Body::<HostMessage>::Ack,
    };
    stream.extend_from_slice(&frame_of(&env));
    let got = decode_all::<HostMessage>(&stream, 100);
    assert_eq!(
        got,
        vec![Decoded::Error(FrameError::TooLong), Decoded::Frame(env)]
    );
}

#[test]
fn a_wrong_crc_is_a_crc_error() {
    // Build a frame by hand whose CRC is off by one.
    let env = Envelope {
        session_id: 1,
        seq: 1,
        ack: 1,
        credit: 1,
        body: Body::Reliable(HostMessage::Stop),
    };
    let mut raw = postcard::to_stdvec(&env).unwrap();
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&raw) ^ 1;
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut enc = cobs::encode_vec(&raw);
    let err = decode_frame::<HostMessage>(&mut enc).unwrap_err();
    assert_eq!(err, FrameError::Crc);
}

#[test]
fn a_valid_crc_over_a_foreign_payload_is_a_payload_error() {
    let raw = [0xffu8, 0xff, 0xff, 0xff, 0xff, 0xff];
    let mut with_crc = raw.to_vec();
    with_crc.extend_from_slice(
        &crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC)
            .checksum(&raw)
            .to_le_bytes(),
    );
    let mut enc = cobs::encode_vec(&with_crc);
    assert_eq!(
        decode_frame::<HostMessage>(&mut enc).unwrap_err(),
        FrameError::Payload
    );
}

#[test]
fn a_frame_shorter_than_its_crc_is_too_short() {
    let mut enc = cobs::encode_vec(&[1, 2, 3]);
    assert_eq!(
        decode_frame::<HostMessage>(&mut enc).unwrap_err(),
        FrameError::TooShort
    );
}

fn full_joints(x: f32) -> JointVector {
    joint_vector(&[x; MAX_JOINTS])
}

fn largest_knot() -> Knot {
    Knot {
        t_us: u32::MAX,
        q_rad: full_joints(f32::MAX),
        qd_rad_s: full_joints(f32::MAX),
        qdd_rad_s2: full_joints(f32::MAX),
    }
}

#[test]
fn the_largest_possible_messages_fit_a_frame() {
    let knots = HostMessage::TrajectoryKnots {
        trajectory_id: u32::MAX,
        first_index: u32::MAX,
        knots: (0..MAX_KNOTS_PER_MESSAGE).map(|_| largest_knot()).collect(),
    };
    let env = Envelope {
        session_id: u8::MAX,
        seq: u8::MAX,
        ack: u8::MAX,
        credit: u16::MAX,
        body: Body::Reliable(knots),
    };
    let raw = postcard::to_stdvec(&env).unwrap();
    assert!(raw.len() <= MAX_ENVELOPE_LEN, "{} bytes", raw.len());
    assert!(frame_of(&env).len() <= MAX_FRAME_LEN);
    let limit = JointLimit {
        position_min_rad: f32::MAX,
        position_max_rad: f32::MAX,
        velocity_max_rad_s: f32::MAX,
        acceleration_max_rad_s2: f32::MAX,
        jerk_max_rad_s3: f32::MAX,
    };
    let welcome = ControllerMessage::Welcome {
        host_nonce: u32::MAX,
        capabilities: Capabilities {
            protocol_version: u16::MAX,
            dof: u8::MAX,
            servo_period_us: u32::MAX,
            knot_capacity: u16::MAX,
            limits: (0..MAX_JOINTS).map(|_| limit).collect(),
            max_frame_len: u16::MAX,
            stopped_velocity_rad_s: f32::MAX,
        },
    };
    let env = Envelope {
        session_id: u8::MAX,
        seq: u8::MAX,
        ack: u8::MAX,
        credit: u16::MAX,
        body: Body::Reliable(welcome),
    };
    assert!(postcard::to_stdvec(&env).unwrap().len() <= MAX_ENVELOPE_LEN);
}

#[test]
fn framing_overhead_is_at_most_twelve_bytes_for_a_six_dof_knot_frame() {
    let knot = Knot {
        t_us: 1_234_000,
        q_rad: joint_vector(&[0.1, -1.2, 1.3, -0.4, 1.5, 0.6]),
        qd_rad_s: joint_vector(&[0.5; 6]),
        qdd_rad_s2: joint_vector(&[-2.0; 6]),
    };
    let msg = HostMessage::TrajectoryKnots {
        trajectory_id: 7,
        first_index: 1200,
        knots: [knot].into_iter().collect(),
    };
    let payload = postcard::to_stdvec(&msg).unwrap().len();
    let env = Envelope {
        session_id: 3,
        seq: 200,
        ack: 17,
        credit: 256,
        body: Body::Reliable(msg),
    };
    let wire = frame_of(&env).len();
    assert!(wire - payload <= 12, "payload {payload} wire {wire}");
}

/// The example frames printed in docs/protocol.md, byte for byte.
#[test]
fn documented_example_frames_match_the_encoder() {
    let heartbeat = Envelope {
        session_id: 1,
        seq: 5,
        ack: 2,
        credit: 0,
        body: Body::Reliable(HostMessage::Heartbeat),
    };
    assert_eq!(hex(&frame_of(&heartbeat)), "0401050207010b34ddbe9600");
    let knot = Envelope {
        session_id: 1,
        seq: 6,
        ack: 2,
        credit: 0,
        body: Body::Reliable(HostMessage::TrajectoryKnots {
            trajectory_id: 1,
            first_index: 0,
            knots: [Knot {
                t_us: 2000,
                q_rad: joint_vector(&[0.5, -1.0]),
                qd_rad_s: joint_vector(&[0.25, 0.0]),
                qdd_rad_s2: JointVector::new(),
            }]
            .into_iter()
            .collect(),
        }),
    };
    assert_eq!(
        hex(&frame_of(&knot)),
        "04010602040103010501d00f020101023f010480bf020103803e0101010105a88906e900"
    );
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
