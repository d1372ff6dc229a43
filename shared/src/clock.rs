//! Clock sync: the host estimates the controller clock's offset and drift
//! from request/reply timestamps, so it can schedule a trajectory to start at
//! an exact controller time.
//!
//! Each exchange gives host send time `t0`, controller time `c` and host
//! receive time `t2`. Assuming the reply was stamped near the middle of the
//! round trip, `c − (t0 + t2)/2` samples the offset with an error of at most
//! half the round-trip asymmetry. The estimator keeps the last `N` samples,
//! rejects those whose round trip is well above the window's minimum (they
//! carry the most asymmetric queuing delay) but always keeps the
//! `min_samples` fastest, and fits offset and drift by least squares over
//! them, the drift clamped to a physically plausible bound.

use heapless::Deque;

/// One request/reply exchange.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockSample {
    /// Host time when the request was sent, µs.
    pub host_send_us: u64,
    /// Controller time in the reply, µs.
    pub controller_us: u64,
    /// Host time when the reply arrived, µs.
    pub host_recv_us: u64,
}

/// Parameters of the estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockConfig {
    /// Samples whose round trip exceeds the window minimum by more than this
    /// are rejected as outliers, µs.
    pub rtt_margin_us: u64,
    /// Samples needed before an estimate is given.
    pub min_samples: usize,
    /// Largest plausible drift between the two clocks, ppm: a fitted slope
    /// beyond it (a few fast exchanges over a short baseline) is clamped.
    /// Quartz oscillators stay within ±100 ppm.
    pub max_drift_ppm: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            rtt_margin_us: 200,
            min_samples: 4,
            max_drift_ppm: 500.0,
        }
    }
}

/// The current offset and drift fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockFit {
    /// Host time the fit is centred on, µs.
    pub host_ref_us: u64,
    /// Controller minus host time at `host_ref_us`, µs.
    pub offset_us: f64,
    /// Controller rate minus host rate, parts per million.
    pub drift_ppm: f64,
    /// Samples used after outlier rejection.
    pub samples_used: usize,
    /// Smallest round trip in the window, µs.
    pub min_rtt_us: u64,
}

impl ClockFit {
    /// Controller time corresponding to a host time, µs.
    pub fn to_controller(&self, host_us: u64) -> u64 {
        let dh = host_us as f64 - self.host_ref_us as f64;
        let c = host_us as f64 + self.offset_us + dh * self.drift_ppm * 1e-6;
        round_non_negative(c)
    }

    /// Host time corresponding to a controller time, µs.
    pub fn to_host(&self, controller_us: u64) -> u64 {
        // Invert c = h + off + (h − ref)·d: h = (c − off + ref·d) / (1 + d).
        let d = self.drift_ppm * 1e-6;
        let h = (controller_us as f64 - self.offset_us + self.host_ref_us as f64 * d) / (1.0 + d);
        round_non_negative(h)
    }
}

/// Windowed least-squares estimator of controller clock offset and drift.
pub struct ClockEstimator<const N: usize> {
    config: ClockConfig,
    samples: Deque<ClockSample, N>,
    fit: Option<ClockFit>,
}

impl<const N: usize> ClockEstimator<N> {
    /// An empty estimator.
    pub fn new(config: ClockConfig) -> Self {
        Self {
            config,
            samples: Deque::new(),
            fit: None,
        }
    }

    /// Adds an exchange and refits. Samples with a negative round trip are
    /// ignored.
    pub fn add(&mut self, sample: ClockSample) {
        if sample.host_recv_us < sample.host_send_us {
            return;
        }
        if self.samples.is_full() {
            self.samples.pop_front();
        }
        // Not full after the pop above: push cannot fail.
        let _ = self.samples.push_back(sample);
        self.fit = self.refit();
    }

    /// The current fit, once enough samples arrived.
    pub fn fit(&self) -> Option<ClockFit> {
        self.fit
    }

    /// Number of samples in the window.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    fn refit(&self) -> Option<ClockFit> {
        let rtt = |s: &ClockSample| s.host_recv_us - s.host_send_us;
        let min_rtt = self.samples.iter().map(rtt).min()?;
        // The faster half of the window: a short round trip bounds the
        // asymmetry of its two legs.
        let mut rtts: heapless::Vec<u64, N> = self.samples.iter().map(rtt).collect();
        rtts.sort_unstable();
        let median = rtts.get(rtts.len() / 2).copied().unwrap_or(min_rtt);
        // At least the `min_samples` fastest, so that one exceptionally
        // fast exchange cannot leave too few to fit (the host would lose
        // its clock mid-stream and stop sending knots).
        let floor = rtts
            .get(self.config.min_samples.max(1) - 1)
            .copied()
            .unwrap_or(u64::MAX);
        let cutoff = median.min(min_rtt + self.config.rtt_margin_us).max(floor);
        let keep = |s: &&ClockSample| rtt(s) <= cutoff;
        let n = self.samples.iter().filter(keep).count();
        if n < self.config.min_samples.max(1) {
            return None;
        }
        // Centre on the mean host midpoint so the slope and intercept are
        // uncorrelated and f64 keeps sub-µs precision.
        let mid = |s: &ClockSample| (s.host_send_us as f64 + s.host_recv_us as f64) * 0.5;
        let first = self.samples.front()?.host_send_us;
        let x_mean = self
            .samples
            .iter()
            .filter(keep)
            .map(|s| mid(s) - first as f64)
            .sum::<f64>()
            / n as f64;
        let (mut sxx, mut sxy, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        for s in self.samples.iter().filter(keep) {
            let x = mid(s) - first as f64 - x_mean;
            let y = s.controller_us as f64 - mid(s);
            sxx += x * x;
            sxy += x * y;
            sy += y;
        }
        let y_mean = sy / n as f64;
        let max = self.config.max_drift_ppm.abs() * 1e-6;
        let slope = if sxx > 1.0 {
            // max/min, not clamp: a NaN bound leaves the slope unclamped
            // instead of panicking.
            (sxy / sxx).max(-max).min(max)
        } else {
            0.0
        };
        let host_ref = first as f64 + x_mean;
        let host_ref_us = round_non_negative(host_ref);
        Some(ClockFit {
            host_ref_us,
            offset_us: y_mean + slope * (host_ref_us as f64 - host_ref),
            drift_ppm: slope * 1e6,
            samples_used: n,
            min_rtt_us: min_rtt,
        })
    }
}

/// Rounds to the nearest integer, clamping negatives to 0 (no `f64::round` in core).
fn round_non_negative(x: f64) -> u64 {
    if x <= 0.0 {
        0
    } else {
        (x + 0.5) as u64
    }
}
