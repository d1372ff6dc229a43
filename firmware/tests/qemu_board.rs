//! The board firmware in QEMU: builds `firmware/board-mps2-an500` for
//! thumbv7em-none-eabihf, boots it in `qemu-system-arm -machine mps2-an500`
//! with UART0 bridged to a TCP socket, handshakes with
//! `ballista_shared::session::HostSession`, streams a throw with a timed
//! release, and checks the reported release and trajectory-done events and
//! the instant the board's one-shot switched the gripper output; stops the
//! arm at speed on an underrun and on the session watchdog, and checks what
//! those stops cost.
//!
//! Fails (does not skip) when qemu-system-arm or the target is missing.

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ballista_shared::link::LinkConfig;
use ballista_shared::message::{
    ControllerMessage, Event, HostMessage, Phase, StartTime, TrajectoryHeader,
};
use ballista_shared::session::{HostEvent, HostSession};
use ballista_shared::units::{
    joint_vector, Interpolation, Knot, ReleaseEvent, ReleaseMode, Tolerances,
};
use ballista_shared::MAX_FRAME_LEN;

#[path = "../benches/support/cosine.rs"]
mod cosine;
#[path = "../benches/support/worst_segment.rs"]
mod worst_segment;

fn board_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("board-mps2-an500")
}

/// Builds the board image with its own target directory and lock file.
fn build_board() -> PathBuf {
    let dir = board_dir();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let status = Command::new(cargo)
        .current_dir(&dir)
        .args(["build", "--release", "--locked", "--target-dir"])
        .arg(dir.join("target"))
        // The board has its own target dir and config; do not inherit the
        // host build's.
        .env_remove("CARGO_TARGET_DIR")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .status()
        .expect("cargo runs");
    assert!(
        status.success(),
        "board firmware build failed (is the thumbv7em-none-eabihf target installed?)"
    );
    dir.join("target/thumbv7em-none-eabihf/release/ballista-board-mps2-an500")
}

/// Kills QEMU when the test ends, however it ends.
struct Qemu(Child);

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn boot(image: &Path, port: u16, icount: &str) -> (Qemu, mpsc::Receiver<String>) {
    let child = Command::new("qemu-system-arm")
        .args(["-machine", "mps2-an500", "-nographic", "-monitor", "none"])
        .args(["-icount", icount])
        .arg("-serial")
        .arg(format!("tcp:127.0.0.1:{port}"))
        .args(["-serial", "stdio", "-kernel"])
        .arg(image)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("qemu-system-arm must be installed (Debian package qemu-system-arm): {e}")
        });
    let mut qemu = Qemu(child);
    let stdout = qemu.0.stdout.take().expect("piped");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (qemu, rx)
}

const HOME: [f32; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];
const AMP: [f32; 6] = [1.2, -0.6, 0.9, 0.5, -0.4, 0.8];
const DURATION_S: f32 = 1.5;

/// The throw: rest to rest from HOME, cosine profile, knots every 10 ms.
fn throw_knots() -> Vec<Knot> {
    cosine_knots(&HOME, DURATION_S, 10_000)
}

/// Rest to rest from `from` by AMP in `duration_s`, a cosine profile, knots
/// every `step_us`.
fn cosine_knots(from: &[f32; 6], duration_s: f32, step_us: u32) -> Vec<Knot> {
    let joints = std::array::from_fn(|j| (AMP[j], 1.0));
    cosine::cosine_knots(from, &joints, duration_s, step_us)
}

/// Segments of the knot check's worst case, every other one (two cannot
/// follow each other: the first leaves its end knot's acceleration with the
/// sign that rules out 4 stationary points of position in the next), joined
/// by the costliest segments that can follow one: 595 ms, 11.2 mrad on, at
/// the same speed, with 2 stationary points of position, 3 of speed and 2
/// of acceleration. Rest at HOME, a 200 ms ramp, 8 worst segments and 7
/// joins, and a 200 ms stop. Every 4-knot frame after the first closes two
/// worst segments and two joins.
fn worst_knots() -> Vec<Knot> {
    let [a, b] = worst_segment::worst_segment(&HOME);
    let period_us = b.t_us - a.t_us;
    let t_s = period_us as f32 * 1e-6;
    let knot = |t_us: u32, q: &[f32; 6], qd: &[f32], qdd: &[f32]| Knot {
        t_us,
        q_rad: joint_vector(q),
        qd_rad_s: joint_vector(qd),
        qdd_rad_s2: joint_vector(qdd),
    };
    let mut q = HOME;
    let mut knots = vec![knot(0, &q, &[0.0; 6], &[0.0; 6])];
    let mut t_us = 0;
    let mut next = |after_us: u32, advance: &dyn Fn(usize) -> f32, qd: &[f32], qdd: &[f32]| {
        t_us += after_us;
        for (j, qj) in q.iter_mut().enumerate() {
            *qj += advance(j);
        }
        knots.push(knot(t_us, &q, qd, qdd));
    };
    let (v, a0, a1) = (&a.qd_rad_s, &a.qdd_rad_s2, &b.qdd_rad_s2);
    next(period_us, &|j| 0.5 * v[j] * t_s, v, a0);
    for i in 0..8 {
        next(period_us, &|j| b.q_rad[j] - a.q_rad[j], v, a1);
        if i < 7 {
            next(595_000, &|_| 0.0112, v, a0);
        }
    }
    next(period_us, &|j| 0.5 * v[j] * t_s, &[0.0; 6], &[0.0; 6]);
    knots
}

/// The host side: a HostSession over the TCP-bridged UART.
struct Host {
    session: HostSession,
    stream: TcpStream,
    start: Instant,
    messages: Vec<ControllerMessage>,
    connected: bool,
    log: mpsc::Receiver<String>,
    log_lines: Vec<String>,
}

impl Host {
    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    /// Writes what is due, reads what arrived.
    fn pump(&mut self) {
        let mut frame = [0u8; MAX_FRAME_LEN];
        while let Some(n) = self.session.poll_transmit(self.now_us(), &mut frame) {
            self.stream.write_all(&frame[..n]).expect("write to UART0");
        }
        self.listen();
    }

    /// Reads what arrived (and the board's log) and writes nothing: to the
    /// board, a host gone silent.
    fn listen(&mut self) {
        while let Ok(line) = self.log.try_recv() {
            self.log_lines.push(line);
        }
        let mut buf = [0u8; 4096];
        match self.stream.read(&mut buf) {
            Ok(0) => panic!("QEMU closed UART0"),
            Ok(n) => {
                let mut rest = &buf[..n];
                while !rest.is_empty() {
                    let (used, event) = self.session.receive(rest, self.now_us());
                    rest = &rest[used..];
                    match event {
                        Some(HostEvent::Connected(_)) => self.connected = true,
                        Some(HostEvent::Message(m)) => self.messages.push(m),
                        _ => {}
                    }
                }
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => panic!("read UART0: {e}"),
        }
    }

    fn pump_until(&mut self, what: &str, timeout: Duration, mut done: impl FnMut(&Host) -> bool) {
        let deadline = Instant::now() + timeout;
        while !done(self) {
            if Instant::now() >= deadline {
                let other: Vec<_> = self
                    .messages
                    .iter()
                    .filter(|m| !matches!(m, ControllerMessage::Telemetry(_)))
                    .take(20)
                    .collect();
                panic!(
                    "timed out waiting for {what}; got {other:?}; board log {:?}",
                    self.log_lines
                );
            }
            self.pump();
        }
    }

    /// Configures telemetry every 8 ms and the session watchdog.
    fn configure(&mut self, watchdog_ms: u32) {
        let config = ballista_shared::message::Config {
            telemetry_period_us: 8_000,
            watchdog_ms,
            underrun_margin_knots: 0,
        };
        self.session
            .send(HostMessage::Configure(config), 0)
            .unwrap();
    }

    /// Opens a new session (after the board closed the last one).
    fn reconnect(&mut self) {
        self.session = HostSession::new(0x5EEE, 50_000, LinkConfig::default());
        self.connected = false;
        self.session.connect().unwrap();
        self.pump_until("Welcome", Duration::from_secs(20), |h| h.connected);
    }

    /// The commanded pose in the first telemetry after the latest
    /// `Stopped` event (waiting for it).
    fn telemetry_after_stop(&mut self) -> [f32; 6] {
        let stopped = self
            .messages
            .iter()
            .rposition(|m| matches!(m, ControllerMessage::Event(Event::Stopped { .. })))
            .expect("a stop was reported");
        let after = |h: &Host| {
            h.messages[stopped..].iter().find_map(|m| match m {
                ControllerMessage::Telemetry(t) => Some(t.q_cmd_rad.clone()),
                _ => None,
            })
        };
        self.pump_until("telemetry after the stop", Duration::from_secs(10), |h| {
            after(h).is_some()
        });
        let q = after(self).unwrap();
        std::array::from_fn(|j| q[j])
    }

    fn events(&self) -> impl Iterator<Item = &Event> {
        self.messages.iter().filter_map(|m| match m {
            ControllerMessage::Event(e) => Some(e),
            _ => None,
        })
    }
}

/// Boots the board and connects a host to it.
fn connect(icount: &str) -> (Qemu, Host) {
    let image = build_board();
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().unwrap().port();
    let (qemu, log) = boot(&image, port, icount);
    listener.set_nonblocking(false).unwrap();
    let (stream, _) = listener.accept().expect("QEMU connects UART0");
    stream
        .set_read_timeout(Some(Duration::from_millis(2)))
        .unwrap();
    stream.set_nodelay(true).unwrap();
    let mut host = Host {
        session: HostSession::new(0x5EED, 50_000, LinkConfig::default()),
        stream,
        start: Instant::now(),
        messages: Vec::new(),
        connected: false,
        log,
        log_lines: Vec::new(),
    };

    host.session.connect().unwrap();
    host.pump_until("Welcome", Duration::from_secs(20), |h| h.connected);
    let caps = host.session.capabilities().unwrap().clone();
    assert_eq!(
        (caps.dof, caps.knot_capacity, caps.servo_period_us),
        (6, 256, 1000)
    );
    // An emulator on a busy machine may stall for a while: give the
    // watchdog room (what a host on a slow link would do).
    host.configure(3_000);
    // The board's simulated arm reports its pose in telemetry.
    host.pump_until("telemetry", Duration::from_secs(10), |h| {
        h.messages
            .iter()
            .any(|m| matches!(m, ControllerMessage::Telemetry(_)))
    });
    let q_meas = host
        .messages
        .iter()
        .find_map(|m| match m {
            ControllerMessage::Telemetry(t) => Some(t.q_meas_rad.clone()),
            _ => None,
        })
        .unwrap();
    for (q, h) in q_meas.iter().zip(HOME) {
        assert!((q - h).abs() < 1e-4, "board starts at home");
    }

    (qemu, host)
}

/// Streams the throw with its timed release and waits for it to finish.
fn throw(host: &mut Host) -> (u32, u32) {
    let knots = throw_knots();
    let (t_r, lead) = (900_000u32, 10_000u32);
    let release = ReleaseEvent {
        t_us: t_r,
        q_rad: knots[90].q_rad.clone(),
        tolerance_rad: joint_vector(&[0.05; 6]),
        lead_us: lead,
        mode: ReleaseMode::Timed,
    };
    stream(host, 42, &knots, Some(release));
    (t_r, lead)
}

/// Streams trajectory `id` (quintic, started at once, with `release` armed
/// if given) in frames of up to 4 knots as the credit allows, and waits for
/// it to finish.
fn stream(host: &mut Host, id: u32, knots: &[Knot], release: Option<ReleaseEvent>) {
    begin(host, id, release);
    send_knots(host, id, knots);
    host.session
        .send(
            HostMessage::TrajectoryEnd {
                trajectory_id: id,
                knot_count: knots.len() as u32,
            },
            0,
        )
        .unwrap();
    host.pump_until("TrajectoryDone", Duration::from_secs(120), |h| {
        h.events().any(
            |e| matches!(e, Event::TrajectoryDone { trajectory_id, .. } if *trajectory_id == id),
        )
    });
}

/// Begins trajectory `id`: quintic, started at once (when its knots are
/// complete or fill the buffer), with `release` armed if given.
fn begin(host: &mut Host, id: u32, release: Option<ReleaseEvent>) {
    let header = TrajectoryHeader {
        trajectory_id: id,
        dof: 6,
        interpolation: Interpolation::Quintic,
        start: StartTime::Immediately,
        tolerances: Tolerances::default(),
        replace_at_us: None,
    };
    host.session
        .send(HostMessage::TrajectoryBegin(header), 0)
        .unwrap();
    if let Some(release) = release {
        host.session
            .send(
                HostMessage::ReleaseArm {
                    trajectory_id: id,
                    release,
                },
                0,
            )
            .unwrap();
    }
}

/// Sends `knots` of trajectory `id`, from its first, in frames of up to 4
/// as the credit allows.
fn send_knots(host: &mut Host, id: u32, knots: &[Knot]) {
    let mut sent = 0;
    let deadline = Instant::now() + Duration::from_secs(30);
    while sent < knots.len() {
        assert!(
            Instant::now() < deadline,
            "streaming stalled at knot {sent}"
        );
        let n = usize::from(host.session.link().knot_window())
            .min(4)
            .min(knots.len() - sent);
        if n > 0 && host.session.link().unacked_len() < 24 {
            let msg = HostMessage::TrajectoryKnots {
                trajectory_id: id,
                first_index: sent as u32,
                knots: heapless::Vec::from_slice(&knots[sent..sent + n]).unwrap(),
            };
            host.session.send(msg, n as u16).unwrap();
            sent += n;
        }
        host.pump();
    }
}

#[test]
fn qemu_board_handshakes_throws_and_reports_release_and_done() {
    // Instruction-counted virtual time (8 ns per instruction), kept from
    // running ahead of real time: the board's timing does not depend on how
    // busy the host is.
    let (_qemu, mut host) = connect("shift=3,align=on");
    let (t_r, lead) = throw(&mut host);
    let knots = throw_knots();
    let started = host.events().find_map(|e| match e {
        Event::TrajectoryStarted {
            trajectory_id: 42,
            controller_time_us,
        } => Some(*controller_time_us),
        _ => None,
    });
    let t0 = started.expect("TrajectoryStarted reported");
    let (fired_at, path_time, q_cmd, q_meas) = host
        .events()
        .find_map(|e| match e {
            Event::ReleaseFired {
                trajectory_id: 42,
                controller_time_us,
                path_time_us,
                q_cmd_rad,
                q_meas_rad,
            } => Some((
                *controller_time_us,
                *path_time_us,
                q_cmd_rad.clone(),
                q_meas_rad.clone(),
            )),
            _ => None,
        })
        .expect("ReleaseFired reported");
    assert_eq!(path_time, t_r - lead);
    assert_eq!(
        fired_at,
        t0 + u64::from(t_r - lead),
        "release at t_r − lead on the controller clock"
    );
    for j in 0..6 {
        assert!(
            (q_cmd[j] - knots[89].q_rad[j]).abs() < 0.05,
            "commanded state near the release state"
        );
        assert!(
            (q_meas[j] - q_cmd[j]).abs() < 0.05,
            "the simulated arm follows"
        );
    }
    assert!(!host.events().any(|e| matches!(
        e,
        Event::ReleaseGated { .. } | Event::Fault { .. } | Event::Underrun { .. }
    )));

    // The board's one-shot switched the output at that instant, to within
    // the few instructions between reading the clock and arming the timer.
    let prefix = "release output switched at_us=";
    host.pump_until(
        "the release line in the board log",
        Duration::from_secs(5),
        |h| h.log_lines.iter().any(|l| l.starts_with(prefix)),
    );
    let line = host
        .log_lines
        .iter()
        .find(|l| l.starts_with(prefix))
        .unwrap();
    let switched: u64 = line[prefix.len()..].trim().parse().unwrap();
    eprintln!("release planned at {fired_at} µs, board output switched at {switched} µs");
    let armed: Vec<_> = host
        .log_lines
        .iter()
        .filter(|l| l.starts_with("release"))
        .collect();
    assert!(
        switched.abs_diff(fired_at) <= 20,
        "output switched at {switched} µs, planned {fired_at} µs: {armed:?}"
    );
    // The boot's stack: the statics are built in place (6,112–6,128 B measured;
    // 50,648 B when the executor, ≈ 25 KiB, passed through the stack twice,
    // and 29,848 B in a review's build that copied it once).
    let boot = log_line(
        &mut host,
        0,
        "ballista mps2-an500 boot",
        Duration::from_secs(5),
    );
    let boot_stack = boot
        .split("stack used at boot ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no boot stack figure in {boot}"));
    println!("board boot: stack used at boot {boot_stack} B");
    assert!(boot_stack < 8 * 1024, "{boot}");
    // The lost-tick count, checked at boot: a hold of 2.5 servo periods
    // loses one tick, and the board counts it.
    let check = log_line(&mut host, 0, "clock self-check", Duration::from_secs(5));
    assert_eq!(log_field(&check, "lost_ticks"), 1, "{check}");
    // And none lost since, through the throw (a bench line comes every
    // 1,000 ticks).
    let start = host.log_lines.len();
    let line = log_line(&mut host, start, "bench_receive ", Duration::from_secs(30));
    assert_eq!(log_field(&line, "lost_ticks"), 0, "{line}");
}

/// The first board log line from index `start` on that begins with
/// `prefix`, waiting for it up to `timeout`.
fn log_line(host: &mut Host, start: usize, prefix: &str, timeout: Duration) -> String {
    host.pump_until(prefix, timeout, |h| {
        h.log_lines[start..].iter().any(|l| l.starts_with(prefix))
    });
    host.log_lines[start..]
        .iter()
        .find(|l| l.starts_with(prefix))
        .unwrap()
        .clone()
}

/// The number after `name=` in a log line.
fn log_field(line: &str, name: &str) -> u64 {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(&format!("{name}=")))
        .unwrap_or_else(|| panic!("no {name} in {line}"))
        .parse()
        .unwrap()
}

/// The latest a tick may start after its SysTick, and the longest the main
/// loop may hold the executor (which masks the tick), instructions: 2 % of
/// the 1 ms period at `-icount shift=0`. Both include the receive interrupt,
/// which outranks the tick and which QEMU feeds bytes back to back
/// (BENCHMARKS.md has the figures).
const TICK_START_LATE_MAX_INSTRUCTIONS: u64 = 20_000;

/// Instructions per servo tick on the board, measured in QEMU with one
/// instruction per nanosecond of virtual time (`-icount shift=0`): the board
/// reads SysTick (25 MHz, 40 ns per count) before and after each tick and
/// logs the running sum. The same for each call that hands received bytes
/// to the controller (decoding frames, checking and buffering their knots;
/// wall time, the ticks that preempt the call included), and the latest a
/// tick started after its SysTick. Slow (the emulated
/// board runs several times slower than real time); run with `--ignored
/// --nocapture` for BENCHMARKS.md.
#[test]
#[ignore]
fn qemu_board_tick_instruction_count() {
    let (_qemu, mut host) = connect("shift=0");
    throw(&mut host);
    let start = host.log_lines.len();
    let line = log_line(&mut host, start, "bench ", Duration::from_secs(120));
    let field = |name: &str| log_field(&line, name);
    let (ticks, counts, max) = (
        field("running_ticks"),
        field("running_counts"),
        field("running_max"),
    );
    let (idle_ticks, idle_counts) = (field("idle_ticks"), field("idle_counts"));
    assert!(ticks > 1000, "the throw ran: {line}");
    // The log is queued, never waited for; nothing of it was lost here.
    assert_eq!(field("log_dropped_lines"), 0, "{line}");
    // Every tick ran in its own period.
    assert_eq!(field("overruns"), 0, "{line}");
    println!(
        "board tick, running (6 DoF quintic): {:.0} instructions mean over {ticks} ticks, max {} ; idle: {:.0} mean over {idle_ticks}",
        counts as f64 * 40.0 / ticks as f64,
        max * 40,
        idle_counts as f64 * 40.0 / idle_ticks as f64
    );
    // The receive line follows the bench line.
    let line = log_line(&mut host, start, "bench_receive ", Duration::from_secs(30));
    let field = |name: &str| log_field(&line, name);
    let calls = field("calls");
    // The throw's 151 knots came in at least 38 frames.
    assert!(calls >= 38, "{line}");
    // (A receive call here is ≈ 57,000 instructions.)
    assert_preempted(&line);
    println!(
        "board receive calls (decode, check, buffer): {calls}, {:.0} instructions mean, {}",
        field("counts") as f64 * 40.0 / calls as f64,
        receive_figures(&line)
    );
}

/// What every `bench_receive` line must show: the tick preempts ingestion,
/// so it waits at most for a short hold of the executor or the receive
/// interrupt, never for a receive call; and the running board's stack
/// (4.7–5.2 KiB measured; 49 KiB when the statics' construction stayed
/// reserved in `main`'s frame).
fn assert_preempted(line: &str) {
    let field = |name: &str| log_field(line, name);
    assert!(
        field("tick_start_late_max") * 40 <= TICK_START_LATE_MAX_INSTRUCTIONS,
        "{line}"
    );
    assert!(
        field("hold_max") * 40 <= TICK_START_LATE_MAX_INSTRUCTIONS,
        "{line}"
    );
    // Every servo period had its tick (Timer1's clock against the ticks).
    assert_eq!(field("lost_ticks"), 0, "{line}");
    assert!(field("stack_used") < 8 * 1024, "{line}");
}

/// A `bench_receive` line's figures for BENCHMARKS.md, in instructions
/// (counts × 40 at `-icount shift=0`) and bytes.
fn receive_figures(line: &str) -> String {
    let field = |name: &str| log_field(line, name);
    format!(
        "max {} instructions; tick start after its SysTick: max {} instructions; longest hold of the executor {}; receive queue full {} times, UART overruns {}; stack used {} B",
        field("max") * 40,
        field("tick_start_late_max") * 40,
        field("hold_max") * 40,
        field("rx_full"),
        field("rx_overruns"),
        field("stack_used")
    )
}

/// The same receive figures for a trajectory of the knot check's worst
/// segments ([`worst_knots`]): every frame after the first closes two.
#[test]
#[ignore]
fn qemu_board_worst_knot_ingestion() {
    let (_qemu, mut host) = connect("shift=0");
    stream(&mut host, 43, &worst_knots(), None);
    let start = host.log_lines.len();
    let bench = log_line(&mut host, start, "bench ", Duration::from_secs(30));
    // Every tick ran in its own period.
    assert_eq!(log_field(&bench, "overruns"), 0, "{bench}");
    let line = log_line(&mut host, start, "bench_receive ", Duration::from_secs(30));
    let field = |name: &str| log_field(&line, name);
    let calls = field("calls");
    // The worst frames cost more than the throw's (≈ 57,000 instructions).
    assert!(field("max") > 2_000, "{line}");
    // And no tick waited for one.
    assert_preempted(&line);
    println!(
        "board receive calls, worst segments: {calls}, {}",
        receive_figures(&line)
    );
}

/// Sign changes of the speed, acceleration and jerk inside the quintic
/// segment from `k0` to `k1` on joint 0 (stationary points of position,
/// speed and acceleration), counted on a grid of 100,000 in f64.
fn stationary_points(k0: &Knot, k1: &Knot) -> [usize; 3] {
    let t = f64::from(k1.t_us - k0.t_us) * 1e-6;
    let f = |x: &[f32]| f64::from(x[0]);
    let (p0, v0, a0) = (f(&k0.q_rad), f(&k0.qd_rad_s), f(&k0.qdd_rad_s2));
    let (p1, v1, a1) = (f(&k1.q_rad), f(&k1.qd_rad_s), f(&k1.qdd_rad_s2));
    let h = p1 - p0;
    let c3 = (20.0 * h - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t * t) / (2.0 * t.powi(3));
    let c4 = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t * t)
        / (2.0 * t.powi(4));
    let c5 = (12.0 * h - 6.0 * (v1 + v0) * t + (a1 - a0) * t * t) / (2.0 * t.powi(5));
    let derivatives = [
        |x: f64, c: [f64; 5]| {
            c[0] + x * (c[1] + x * (3.0 * c[2] + x * (4.0 * c[3] + x * 5.0 * c[4])))
        },
        |x: f64, c: [f64; 5]| c[1] + x * (6.0 * c[2] + x * (12.0 * c[3] + x * 20.0 * c[4])),
        |x: f64, c: [f64; 5]| 6.0 * c[2] + x * (24.0 * c[3] + x * 60.0 * c[4]),
    ];
    let c = [v0, a0, c3, c4, c5];
    derivatives.map(|d| {
        let n = 100_000;
        (1..n)
            .map(|i| d(t * i as f64 / n as f64, c).signum())
            .collect::<Vec<_>>()
            .windows(2)
            .filter(|w| w[0] != w[1])
            .count()
    })
}

#[test]
fn the_worst_knots_have_the_stationary_points_they_are_built_for() {
    let [a, b] = worst_segment::worst_segment(&HOME);
    assert_eq!(stationary_points(&a, &b), [4, 3, 2]);
    let knots = worst_knots();
    // Knot 2 closes a worst segment, knot 3 a join.
    assert_eq!(stationary_points(&knots[1], &knots[2]), [4, 3, 2]);
    assert_eq!(stationary_points(&knots[2], &knots[3]), [2, 3, 2]);
    // The controller's own check takes the whole trajectory.
    let config = ballista_firmware::ControllerConfig::ur5e_default();
    let mut v = ballista_firmware::KnotValidator::new(
        6,
        &config.limits,
        Interpolation::Quintic,
        config.servo_period_us,
    );
    for k in &knots {
        v.check(k).unwrap();
    }
    v.check_end(config.stopped_velocity_rad_s).unwrap();
}

/// The most the tick that plans a stop may cost on the board: 3 % of the
/// 1 ms period at one instruction per nanosecond (`-icount shift=0`).
const STOP_PLAN_MAX_INSTRUCTIONS: u64 = 30_000;

/// Off-path stops at speed on the board, and what they cost: an underrun
/// plans its stop inside the tick; the session watchdog plans its stop in
/// the main loop, while it holds the executor.
#[test]
fn qemu_board_stops_at_speed_on_an_underrun_and_on_the_watchdog() {
    let (_qemu, mut host) = connect("shift=0");
    // 2.55 s, knots every 5 ms: the buffer's 256 knots end at the peak
    // speed (0.74 rad/s on joint 0). They fill the buffer, which starts the
    // trajectory; the host sends no more, and it runs out.
    let knots = cosine_knots(&HOME, 2.55, 5_000);
    begin(&mut host, 45, None);
    send_knots(&mut host, 45, &knots[..256]);
    host.pump_until("the underrun's stop", Duration::from_secs(60), |h| {
        h.events()
            .skip_while(|e| {
                !matches!(
                    e,
                    Event::Underrun {
                        trajectory_id: 45,
                        ..
                    }
                )
            })
            .any(|e| matches!(e, Event::Stopped { .. }))
    });
    let underrun_at = host
        .events()
        .find_map(|e| match e {
            Event::Underrun {
                trajectory_id: 45,
                path_time_us,
            } => Some(*path_time_us),
            _ => None,
        })
        .unwrap();
    // Past the last knot sent (1.275 s), within a period.
    assert!(
        (1_275_000..=1_276_000).contains(&underrun_at),
        "underrun at {underrun_at} µs"
    );

    // The board's stop counts after the underrun's stop: the second
    // bench_stop line after its end (log lines and events travel apart).
    let after_underrun = {
        let start = host.log_lines.len();
        let _ = log_line(&mut host, start, "bench_stop ", Duration::from_secs(60));
        let start = host.log_lines.len();
        log_line(&mut host, start, "bench_stop ", Duration::from_secs(60))
    };
    assert_eq!(
        log_field(&after_underrun, "planned_ticks"),
        1,
        "{after_underrun}"
    );

    // The watchdog: 300 ms of the board's time, and the host goes silent
    // once the next trajectory runs near its peak speed. Until then the
    // host's heartbeat keeps the session, every 50 ms of real time: QEMU
    // at `shift=0` runs 4–10 times slower than real time here, and the
    // margin holds for one up to 6 times faster.
    host.configure(300);
    // From where the stop left the arm.
    let at_rest = host.telemetry_after_stop();
    let knots = cosine_knots(&at_rest, 2.55, 5_000);
    begin(&mut host, 46, None);
    send_knots(&mut host, 46, &knots[..256]);
    // Near its peak speed (0.67 of it at 0.6 s, 0.89 at 0.9 s, about when
    // the watchdog ends the session) before the host goes silent.
    let path_time = |h: &Host| {
        h.messages.iter().rev().find_map(|m| match m {
            ControllerMessage::Telemetry(t)
                if t.trajectory_id == 46 && t.phase == Phase::Running =>
            {
                Some(t.path_time_us)
            }
            _ => None,
        })
    };
    host.pump_until("trajectory 46 at 0.6 s", Duration::from_secs(30), |h| {
        path_time(h).is_some_and(|t| t >= 600_000)
    });
    // Silent until the telemetry ends (the board sends it only within a
    // session, and the watchdog closed it), then a new session, which
    // receives the events that waited.
    let silent_since = Instant::now();
    let mut last_telemetry = Instant::now();
    let mut seen = host.messages.len();
    while last_telemetry.elapsed() < Duration::from_millis(500) {
        assert!(
            silent_since.elapsed() < Duration::from_secs(30),
            "the watchdog did not end the session"
        );
        host.listen();
        if host.messages[seen..]
            .iter()
            .any(|m| matches!(m, ControllerMessage::Telemetry(_)))
        {
            last_telemetry = Instant::now();
        }
        seen = host.messages.len();
    }
    // The last telemetry the session carried: the arm still at speed.
    let qd_cmd = host
        .messages
        .iter()
        .rev()
        .find_map(|m| match m {
            ControllerMessage::Telemetry(t) => Some(t.qd_cmd_rad_s[0]),
            _ => None,
        })
        .unwrap();
    assert!(
        qd_cmd.abs() > 0.4,
        "joint 0 at {qd_cmd} rad/s when the watchdog stopped it"
    );
    host.reconnect();
    host.pump_until("the watchdog's stop", Duration::from_secs(30), |h| {
        h.events()
            .skip_while(|e| !matches!(e, Event::WatchdogStop { .. }))
            .any(|e| matches!(e, Event::Stopped { .. }))
    });
    assert!(
        !host.events().any(|e| matches!(
            e,
            Event::Underrun {
                trajectory_id: 46,
                ..
            }
        )),
        "the watchdog, not an underrun, stopped trajectory 46"
    );

    // The figures once the stop has ended: the second set of bench lines
    // after the watchdog stop (a second apart; a stop from this speed takes
    // well under one).
    let start = host.log_lines.len();
    let _ = log_line(&mut host, start, "bench_receive ", Duration::from_secs(60));
    let start = host.log_lines.len();
    let bench = log_line(&mut host, start, "bench ", Duration::from_secs(60));
    let stop = log_line(&mut host, start, "bench_stop ", Duration::from_secs(60));
    let receive = log_line(&mut host, start, "bench_receive ", Duration::from_secs(60));
    assert_eq!(log_field(&bench, "overruns"), 0, "{bench}");
    assert_eq!(log_field(&bench, "log_dropped_lines"), 0, "{bench}");
    let field = |name: &str| log_field(&stop, name);
    // The underrun's tick planned a stop; the watchdog's was planned
    // outside the tick.
    assert_eq!(field("planned_ticks"), 1, "{stop}");
    // Both stops ran their course (about 0.19 s and 0.17 s).
    let underrun_stop_ticks = log_field(&after_underrun, "stopping_ticks");
    assert!(underrun_stop_ticks > 100, "{after_underrun}");
    assert!(
        field("stopping_ticks") > underrun_stop_ticks + 100,
        "{stop}"
    );
    // The tick that plans the stop is the costliest tick measured
    // (9,600–10,400 instructions, 4.5 times a running tick; 95,800 before
    // step 1 was ported): 3 % of the period at most.
    assert!(
        field("planned_max") * 40 <= STOP_PLAN_MAX_INSTRUCTIONS,
        "{stop}"
    );
    // The watchdog's stop planned in the main loop's hold (7,880–7,920,
    // timed on Timer1's clock like every hold) stays within the
    // bound of every other hold, and the planner's frames fit the running
    // board's stack.
    assert_preempted(&receive);
    println!(
        "board stops: the tick that plans the stop {} instructions; stopping ticks {} , {:.0} instructions mean, max {}; longest hold of the executor (the watchdog's stop from {qd_cmd:.2} rad/s planned in it) {} instructions; stack used {} B",
        field("planned_max") * 40,
        field("stopping_ticks"),
        field("stopping_counts") as f64 * 40.0 / field("stopping_ticks") as f64,
        field("stopping_max") * 40,
        log_field(&receive, "hold_max") * 40,
        log_field(&receive, "stack_used"),
    );
}
