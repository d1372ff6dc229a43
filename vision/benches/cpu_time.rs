//! CPU time (not wall time) per grasp estimation and per generated scene.
//!
//! The development machine is shared and heavily loaded, so wall-clock
//! figures from criterion overstate the cost; this bench reads the thread's
//! own CPU time (`CLOCK_THREAD_CPUTIME_ID`, as `ballista-host`'s cpu_time
//! bench does). `/proc/thread-self/schedstat`, which it read before, counts
//! in scheduler ticks (4 ms) on some kernels (this machine's among them).

mod common;

use ballista_vision::grasp::{estimate, EstimatorConfig};
use ballista_vision::scene::{generate_scene, Preset, SceneConfig, Sensor};
use std::hint::black_box;

/// CPU time of the calling thread, nanoseconds.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let pile = common::Pile::new();
    let frame = pile.frame();
    let cfg = EstimatorConfig::default();
    let mut ms = Vec::new();
    for _ in 0..40 {
        let t0 = thread_cpu_ns();
        black_box(estimate(black_box(&frame), &cfg, None, 1));
        ms.push((thread_cpu_ns() - t0) as f64 / 1e6);
    }
    println!(
        "grasp estimate 1280x720 pile of {}: median {:.2} ms CPU (40 runs)",
        pile.scene.objects.len(),
        median(ms)
    );

    for max in [10usize, 20] {
        let sensor = Sensor::ideal().with_width(640);
        let config = SceneConfig::bin_overhead(Preset::Mix { max_objects: max }, sensor);
        let mut ms = Vec::new();
        for i in 0..40u64 {
            let t0 = thread_cpu_ns();
            black_box(generate_scene(&config, 1, i));
            ms.push((thread_cpu_ns() - t0) as f64 / 1e6);
        }
        let total: f64 = ms.iter().sum();
        println!(
            "scene generation 640x480 mix{max}: median {:.1} ms CPU, {:.1} scenes/s CPU over 40 scenes",
            median(ms),
            40.0 / (total / 1000.0)
        );
    }
}
