//! One chip's sample clock on the base unit's: where its samples were taken in stream time, from
//! the times at which the unit read them.
//!
//! Every MPU-9250 samples on its own oscillator, within ±1 % of nominal (datasheet, PLL clock), so
//! two chips' sample `i` are up to 2 % of the stream time apart: 1.2 s after a minute. The unit's
//! clock (its crystal, tens of ppm) stamps each FIFO read (`ImuData::t_dev_us`); the read's last
//! record was taken no later than the read. From those stamps this fits, per chip,
//! `t = offset + τ (1 + drift)` with `τ = index × nominal period`: the drift by least squares over
//! every continuous run of indices (pooled, one offset per run), the run's offset as the lower
//! envelope of `t_read − τ (1 + drift)` over the last seconds (the reads just after a sample).
//!
//! Causal and deterministic from the frames alone, so a replay of the raw log gives the live times.
//! An exact clock read on its own ticks (the `ideal` simulator) gives drift 0 and offset 0 exactly:
//! both are rounded (0.1 ppm, 1 µs), so its times stay `index × period` bit for bit.

use std::collections::VecDeque;

use handmocap_protocol::ImuData;

/// Span of fitted sample times before the drift is used, s: with reads every 10 ms and a read lag of
/// up to 1 ms, the slope is then known to about 0.03 %.
const MIN_SPAN_S: f64 = 0.5;
/// A chip further off than this is not a clock but a fault: its drift is held at the bound.
const MAX_DRIFT: f64 = 0.03;
/// How far back the envelope looks, s of sample time.
const ENVELOPE_S: f64 = 2.0;
/// The envelope is recomputed over its window every this many reads.
const REFRESH: u32 = 32;

/// Running mean and co-moments of one run's (τ, r) pairs (Welford), r = t_read − τ.
#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    n: f64,
    mean_tau: f64,
    mean_r: f64,
    c_tt: f64,
    c_tr: f64,
    first_tau: Option<f64>,
    last_tau: f64,
}

impl Moments {
    fn push(&mut self, tau: f64, r: f64) {
        self.n += 1.0;
        let d_tau = tau - self.mean_tau;
        self.mean_tau += d_tau / self.n;
        self.mean_r += (r - self.mean_r) / self.n;
        self.c_tt += d_tau * (tau - self.mean_tau);
        self.c_tr += d_tau * (r - self.mean_r);
        self.first_tau.get_or_insert(tau);
        self.last_tau = tau;
    }

    fn span(&self) -> f64 {
        self.first_tau.map_or(0.0, |f| self.last_tau - f)
    }
}

/// One chip's sample clock on the stream's time line.
#[derive(Clone, Debug)]
pub struct SampleClock {
    period_s: f64,
    /// The unit's clock at the stream's start (µs); `None`: unknown, times stay nominal.
    start_us: Option<u64>,
    /// The index the next frame continues with, if it is in the same run.
    next_index: Option<u32>,
    /// Runs before this one: their co-moments and spans, pooled.
    done_tt: f64,
    done_tr: f64,
    done_span: f64,
    run: Moments,
    drift: f64,
    /// This run's reads: (τ of the last record, r).
    recent: VecDeque<(f64, f64)>,
    offset_s: Option<f64>,
    since_refresh: u32,
}

impl SampleClock {
    pub fn new(period_s: f64) -> SampleClock {
        SampleClock {
            period_s,
            start_us: None,
            next_index: None,
            done_tt: 0.0,
            done_tr: 0.0,
            done_span: 0.0,
            run: Moments::default(),
            drift: 0.0,
            recent: VecDeque::new(),
            offset_s: None,
            since_refresh: 0,
        }
    }

    /// A new stream, started at the unit's `t_dev_us`: everything learnt is forgotten.
    pub fn start(&mut self, t_dev_us: u64) {
        *self = SampleClock::new(self.period_s);
        self.start_us = Some(t_dev_us);
    }

    /// The fitted drift: the chip's nominal time runs `1 + drift` times as fast as stream time's
    /// samples would (positive: its samples come later than nominal, a slow clock).
    pub fn drift(&self) -> f64 {
        self.drift
    }

    /// Stream time of chip time `tau_s` (index × nominal period, or the magnetometer's nominal
    /// time).
    pub fn stream_time_s(&self, tau_s: f64) -> f64 {
        self.offset_s.unwrap_or(0.0) + tau_s + tau_s * self.drift
    }

    /// Takes one frame's read time.
    pub fn observe(&mut self, frame: &ImuData) {
        let (Some(start), Some(n)) = (self.start_us, frame.records.len().checked_sub(1)) else {
            return;
        };
        let Some(elapsed_us) = frame.t_dev_us.checked_sub(start) else {
            return;
        };
        let last = frame.first_index.wrapping_add(n as u32);
        if self.next_index != Some(frame.first_index) {
            self.new_run();
        }
        self.next_index = Some(last.wrapping_add(1));
        let tau = f64::from(last) * self.period_s;
        let r = elapsed_us as f64 * 1e-6 - tau;
        if !r.is_finite() {
            return;
        }
        self.run.push(tau, r);
        let drift = self.fit_drift();
        self.recent.push_back((tau, r));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| tau - t > ENVELOPE_S)
        {
            self.recent.pop_front();
        }
        self.since_refresh += 1;
        if drift != self.drift || self.since_refresh >= REFRESH || self.offset_s.is_none() {
            self.drift = drift;
            self.since_refresh = 0;
            self.offset_s = self
                .recent
                .iter()
                .map(|(t, r)| r - t * drift)
                .reduce(f64::min)
                .map(round_us);
        } else {
            let here = round_us(r - tau * drift);
            self.offset_s = self.offset_s.map(|o| o.min(here));
        }
    }

    fn new_run(&mut self) {
        self.done_tt += self.run.c_tt;
        self.done_tr += self.run.c_tr;
        self.done_span += self.run.span();
        self.run = Moments::default();
        self.recent.clear();
        self.offset_s = None;
        self.since_refresh = 0;
    }

    /// The pooled slope of r on τ once enough time has been seen, rounded to 0.1 ppm.
    fn fit_drift(&self) -> f64 {
        let span = self.done_span + self.run.span();
        let c_tt = self.done_tt + self.run.c_tt;
        if span < MIN_SPAN_S || c_tt <= 0.0 {
            return self.drift;
        }
        let slope = (self.done_tr + self.run.c_tr) / c_tt;
        if !slope.is_finite() {
            return self.drift;
        }
        (slope.clamp(-MAX_DRIFT, MAX_DRIFT) * 1e7).round() * 1e-7
    }
}

/// Seconds rounded to whole microseconds (the unit's clock's resolution).
fn round_us(s: f64) -> f64 {
    (s * 1e6).round() * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_protocol::{ImuId, RawAccGyr};

    /// Frames of ten records read every 10 ms of the unit's clock, from a chip whose clock runs
    /// `ratio` times nominal and which started `phase_ms` into its first period.
    fn frames(ratio: f64, phase_ms: f64, seconds: f64) -> Vec<ImuData> {
        let mut out = Vec::new();
        let mut next = 0u32;
        let imu = ImuId::all().next().unwrap_or_else(|| unreachable!());
        for read in 1..=(seconds * 100.0) as u64 {
            let t_ms = read as f64 * 10.0;
            // Sample i is taken at (i + phase) / ratio ms.
            let taken = ((t_ms * ratio - phase_ms).floor() as i64 + 1).max(0) as u32;
            let n = taken.saturating_sub(next);
            out.push(ImuData {
                imu,
                seq: read as u16,
                t_dev_us: 5_000_000 + (t_ms * 1000.0) as u64,
                first_index: next,
                records: vec![RawAccGyr::default(); n as usize],
                mag_first_index: 0,
                mags: Vec::new(),
            });
            next = taken;
        }
        out
    }

    fn clock_after(frames: &[ImuData]) -> SampleClock {
        let mut c = SampleClock::new(1e-3);
        c.start(5_000_000);
        for f in frames {
            c.observe(f);
        }
        c
    }

    #[test]
    fn an_exact_clock_read_on_its_ticks_keeps_its_nominal_times_bit_for_bit() {
        let c = clock_after(&frames(1.0, 0.0, 20.0));
        assert_eq!(c.drift(), 0.0);
        for i in [0u32, 1, 999, 12_345, 19_999] {
            let tau = f64::from(i) * 1e-3;
            assert_eq!(c.stream_time_s(tau).to_bits(), tau.to_bits(), "{i}");
        }
    }

    #[test]
    fn a_chip_half_a_percent_off_is_placed_within_a_fraction_of_a_millisecond() {
        for (ratio, phase) in [(1.005, 0.3), (0.995, 0.7), (1.0003, 0.5), (0.9911, 0.05)] {
            let fs = frames(ratio, phase, 30.0);
            let mut c = SampleClock::new(1e-3);
            c.start(5_000_000);
            let mut worst_after_1s: f64 = 0.0;
            for f in &fs {
                c.observe(f);
                let Some(n) = f.records.len().checked_sub(1) else {
                    continue;
                };
                let last = f.first_index + n as u32;
                let truth = (f64::from(last) + phase) / ratio * 1e-3;
                let got = c.stream_time_s(f64::from(last) * 1e-3);
                if truth > 1.0 {
                    worst_after_1s = worst_after_1s.max((got - truth).abs());
                }
            }
            // Nominal times would be 0.5 % × 30 s = 150 ms off by the end.
            assert!(
                worst_after_1s < 1.0e-3,
                "ratio {ratio}: {:.3} ms",
                worst_after_1s * 1e3
            );
            let want = 1.0 / ratio - 1.0;
            assert!(
                (c.drift() - want).abs() < 2e-5,
                "ratio {ratio}: drift {} want {want}",
                c.drift()
            );
        }
    }

    #[test]
    fn without_the_streams_start_times_stay_nominal() {
        let mut c = SampleClock::new(1e-3);
        for f in &frames(1.005, 0.0, 5.0) {
            c.observe(f);
        }
        assert_eq!(c.stream_time_s(2.5), 2.5);
    }
}
