//! Cosine moves for the tick bench and the QEMU tests: each joint from rest
//! to rest along `A·(1 − cos(π·n·t/T))/2`, `n` half periods in `T` (one: a
//! move by `A`; two: out and back).

use ballista_shared::units::{joint_vector, Knot};

/// Knots every `step_us` over `duration_s` from `from`; `joints[j]` is joint
/// j's amplitude (rad) and half periods. The last knot is at rest.
pub fn cosine_knots(
    from: &[f32; 6],
    joints: &[(f32, f32); 6],
    duration_s: f32,
    step_us: u32,
) -> Vec<Knot> {
    let n = (duration_s * 1e6) as u32 / step_us;
    let w = |j: usize| std::f32::consts::PI * joints[j].1 / duration_s;
    (0..=n)
        .map(|k| {
            let t = (k * step_us) as f32 * 1e-6;
            let last = k == n;
            let q: Vec<f32> = (0..6)
                .map(|j| from[j] + joints[j].0 * 0.5 * (1.0 - (w(j) * t).cos()))
                .collect();
            let qd: Vec<f32> = (0..6)
                .map(|j| {
                    if last {
                        0.0
                    } else {
                        joints[j].0 * 0.5 * w(j) * (w(j) * t).sin()
                    }
                })
                .collect();
            let qdd: Vec<f32> = (0..6)
                .map(|j| joints[j].0 * 0.5 * w(j) * w(j) * (w(j) * t).cos())
                .collect();
            Knot {
                t_us: k * step_us,
                q_rad: joint_vector(&q),
                qd_rad_s: joint_vector(&qd),
                qdd_rad_s2: joint_vector(&qdd),
            }
        })
        .collect()
}
