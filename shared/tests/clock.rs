//! The clock estimator recovers a 50 ppm drift and a 3 ms offset to within
//! 20 µs under jittered, asymmetric delays.

use ballista_shared::clock::{ClockConfig, ClockEstimator, ClockSample};
use ballista_shared::session::CLOCK_WINDOW;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The simulated controller clock: 3 ms ahead of the host and 50 ppm fast.
fn controller_at(host_us: f64) -> f64 {
    3_000.0 + host_us * (1.0 + 50e-6)
}

/// One-way delay: 150 µs base, uniform jitter, and a rare long queueing
/// stall (as on a loaded USB or TCP link).
fn delay_us(rng: &mut ChaCha8Rng) -> f64 {
    let base = 150.0 + rng.random_range(0.0..120.0);
    if rng.random_bool(0.1) {
        base + rng.random_range(500.0..5_000.0)
    } else {
        base
    }
}

#[test]
fn estimator_recovers_drift_and_offset_within_20_us_under_jitter() {
    for seed in 0..20u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut est = ClockEstimator::<CLOCK_WINDOW>::new(ClockConfig::default());
        let mut host = 10_000_000.0f64;
        let mut worst = 0.0f64;
        let mut worst_ahead = 0.0f64;
        for i in 0..2_400 {
            // One exchange every 50 ms for two minutes.
            host += 50_000.0 + rng.random_range(0.0..1_000.0);
            let up = delay_us(&mut rng);
            let down = delay_us(&mut rng);
            let c = controller_at(host + up);
            est.add(ClockSample {
                host_send_us: host as u64,
                controller_us: c as u64,
                host_recv_us: (host + up + down) as u64,
            });
            if i >= CLOCK_WINDOW {
                let fit = est.fit().expect("enough samples");
                // Now, and a second ahead (scheduling a trajectory start).
                let err = fit.to_controller(host as u64) as f64 - controller_at(host);
                worst = worst.max(err.abs());
                let h = host + 1_000_000.0;
                let err = fit.to_controller(h as u64) as f64 - controller_at(h);
                worst_ahead = worst_ahead.max(err.abs());
                assert!((fit.drift_ppm - 50.0).abs() < 15.0, "seed {seed}: {fit:?}");
            }
        }
        eprintln!("seed {seed}: worst {worst:.1} µs, 1 s ahead {worst_ahead:.1} µs");
        assert!(
            worst < 20.0 && worst_ahead < 20.0,
            "seed {seed}: worst error {worst:.1} µs"
        );
    }
}

#[test]
fn to_host_inverts_to_controller() {
    let mut est = ClockEstimator::<16>::new(ClockConfig::default());
    for i in 0..16u64 {
        let h = 1_000_000 + i * 50_000;
        est.add(ClockSample {
            host_send_us: h,
            controller_us: (controller_at(h as f64 + 100.0)) as u64,
            host_recv_us: h + 200,
        });
    }
    let fit = est.fit().unwrap();
    for h in [2_000_000u64, 5_000_000, 60_000_000] {
        let back = fit.to_host(fit.to_controller(h));
        assert!(back.abs_diff(h) <= 1, "{h} -> {back}");
    }
}

#[test]
fn no_estimate_before_enough_samples() {
    let mut est = ClockEstimator::<16>::new(ClockConfig::default());
    for i in 0..3u64 {
        est.add(ClockSample {
            host_send_us: i,
            controller_us: i,
            host_recv_us: i + 10,
        });
    }
    assert!(est.fit().is_none());
}

#[test]
fn one_exceptionally_fast_exchange_never_takes_the_fit_away() {
    // What a loaded host sees: a lucky 150 µs round trip among ones near
    // 1 ms. Within 200 µs of it lie only three exchanges; the fit still
    // keeps the 4 fastest (its minimum), so it never disappears mid-stream.
    let mut est = ClockEstimator::<CLOCK_WINDOW>::new(ClockConfig::default());
    let mut t = 1_000_000u64;
    let mut push = |est: &mut ClockEstimator<CLOCK_WINDOW>, rtt: u64| {
        est.add(ClockSample {
            host_send_us: t,
            controller_us: t + 5_000 + rtt / 2,
            host_recv_us: t + rtt,
        });
        t += 5_000;
    };
    for k in 0..40 {
        push(&mut est, 900 + (k % 7) * 40);
    }
    let before = est.fit().expect("a fit from the slow exchanges");
    push(&mut est, 150);
    push(&mut est, 300);
    push(&mut est, 300);
    let fit = est.fit().expect("still a fit");
    assert!(fit.samples_used >= 4, "{fit:?}");
    assert_eq!(fit.min_rtt_us, 150);
    assert!((fit.offset_us - 5_000.0).abs() < 1.0, "{fit:?}");
    assert!(before.samples_used >= 4);
    assert!(fit.drift_ppm.abs() <= 500.0);
}

#[test]
fn a_nan_drift_bound_neither_panics_nor_clamps() {
    // A 1000 ppm drift: clamped to ±500 ppm by default, untouched (and no
    // panic) with a NaN bound.
    let fit_with = |max_drift_ppm: f64| {
        let mut est = ClockEstimator::<CLOCK_WINDOW>::new(ClockConfig {
            max_drift_ppm,
            ..ClockConfig::default()
        });
        for k in 0..20u64 {
            let t = 1_000_000 + k * 100_000;
            est.add(ClockSample {
                host_send_us: t,
                controller_us: t + t / 1_000 + 100,
                host_recv_us: t + 200,
            });
        }
        est.fit().expect("a fit")
    };
    assert!((fit_with(500.0).drift_ppm - 500.0).abs() < 1e-6);
    assert!((fit_with(f64::NAN).drift_ppm - 1_000.0).abs() < 1.0);
}
