//! The live plot history: a bounded ring of joint-angle frames (the newest [`HISTORY_S`] seconds at
//! most, so memory stays flat however long the app runs) and min/max decimation, so a 30 s window of
//! 100 Hz data draws as at most two points per pixel column without hiding peaks.

use std::collections::VecDeque;

use handmocap_core::anatomy::{Joint, JointDof, PerJoint};
use handmocap_core::kinematics::JointAngles;

/// Longest history kept, s (the largest plot window).
pub const HISTORY_S: f64 = 120.0;
/// Frames kept at most (at the live rate of 100 Hz, plus slack for a faster source).
pub const MAX_FRAMES: usize = 24_000;

/// One instant: every joint's three angles in degrees, NaN where not measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub t_s: f64,
    pub deg: PerJoint<[f32; 3]>,
}

impl Frame {
    pub fn from_angles(t_s: f64, angles: &JointAngles) -> Frame {
        let deg = angles
            .rad
            .map(|a| a.map_or([f32::NAN; 3], |a| a.map(|r| r.to_degrees() as f32)));
        Frame { t_s, deg }
    }

    pub fn get(&self, joint: Joint, dof: JointDof) -> Option<f32> {
        let v = self.deg[joint][dof_index(dof)];
        v.is_finite().then_some(v)
    }
}

pub fn dof_index(dof: JointDof) -> usize {
    match dof {
        JointDof::Flexion => 0,
        JointDof::Adduction => 1,
        JointDof::Rotation => 2,
    }
}

/// The bounded ring of frames.
#[derive(Clone, Debug, Default)]
pub struct History {
    frames: VecDeque<Frame>,
}

impl History {
    pub fn new() -> History {
        History {
            frames: VecDeque::with_capacity(MAX_FRAMES),
        }
    }

    /// Adds a frame; a time that goes back (a new stream) starts the history afresh.
    pub fn push(&mut self, frame: Frame) {
        if let Some(last) = self.frames.back()
            && frame.t_s + 0.5 < last.t_s
        {
            self.frames.clear();
        }
        self.frames.push_back(frame);
        while self.frames.len() > MAX_FRAMES
            || self
                .frames
                .front()
                .is_some_and(|f| frame.t_s - f.t_s > HISTORY_S)
        {
            self.frames.pop_front();
        }
    }

    pub fn clear(&mut self) {
        self.frames.clear();
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    pub fn latest(&self) -> Option<&Frame> {
        self.frames.back()
    }

    pub fn frames(&self) -> impl DoubleEndedIterator<Item = &Frame> {
        self.frames.iter()
    }

    /// Bytes the ring holds on the heap (its capacity, which stops growing at [`MAX_FRAMES`]).
    pub fn heap_bytes(&self) -> usize {
        self.frames.capacity() * std::mem::size_of::<Frame>()
    }

    /// The frames of the last `window_s` seconds ending at `end_s`.
    pub fn window(&self, end_s: f64, window_s: f64) -> impl Iterator<Item = &Frame> {
        let start = end_s - window_s;
        // Frames are in time order: find the first one in the window by bisection.
        let first = self.frames.partition_point(|f| f.t_s < start);
        self.frames
            .range(first..)
            .take_while(move |f| f.t_s <= end_s)
    }
}

/// Min/max decimation of one angle: the points `(t, value)` of `frames` reduced to at most two per
/// bucket of width `(t1 − t0) / buckets` (the bucket's minimum and maximum, in time order). A stretch
/// without data (not measured) ends a line: the result is one point list per unbroken stretch.
pub fn decimate<'a>(
    frames: impl Iterator<Item = &'a Frame>,
    joint: Joint,
    dof: JointDof,
    t0: f64,
    t1: f64,
    buckets: usize,
) -> Vec<Vec<[f64; 2]>> {
    let buckets = buckets.max(1);
    let width = ((t1 - t0) / buckets as f64).max(1e-9);
    let mut lines: Vec<Vec<[f64; 2]>> = Vec::new();
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(2 * buckets + 2);
    // (bucket, min point, max point)
    let mut current: Option<(i64, [f64; 2], [f64; 2])> = None;
    let flush = |out: &mut Vec<[f64; 2]>, c: Option<(i64, [f64; 2], [f64; 2])>| {
        if let Some((_, lo, hi)) = c {
            let (a, b) = if lo[0] <= hi[0] { (lo, hi) } else { (hi, lo) };
            out.push(a);
            if b != a {
                out.push(b);
            }
        }
    };
    for f in frames {
        let Some(v) = f.get(joint, dof) else {
            flush(&mut out, current.take());
            if !out.is_empty() {
                lines.push(std::mem::take(&mut out));
            }
            continue;
        };
        let p = [f.t_s, f64::from(v)];
        let b = ((f.t_s - t0) / width).floor() as i64;
        match &mut current {
            Some((cb, lo, hi)) if *cb == b => {
                if p[1] < lo[1] {
                    *lo = p;
                }
                if p[1] > hi[1] {
                    *hi = p;
                }
            }
            _ => {
                flush(&mut out, current.take());
                current = Some((b, p, p));
            }
        }
    }
    flush(&mut out, current);
    if !out.is_empty() {
        lines.push(out);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t: f64, v: f32) -> Frame {
        let mut deg = PerJoint::splat([f32::NAN; 3]);
        deg[Joint::Wrist][0] = v;
        Frame { t_s: t, deg }
    }

    #[test]
    fn decimation_keeps_every_peak_and_at_most_two_points_per_bucket() {
        let frames: Vec<Frame> = (0..3000)
            .map(|k| {
                let t = k as f64 * 0.01;
                // A slow sine with one sharp one-sample spike.
                let v = (t * 0.7).sin() as f32 * 30.0 + if k == 1234 { 80.0 } else { 0.0 };
                frame(t, v)
            })
            .collect();
        let lines = decimate(
            frames.iter(),
            Joint::Wrist,
            JointDof::Flexion,
            0.0,
            30.0,
            300,
        );
        assert_eq!(lines.len(), 1);
        let pts = &lines[0];
        assert!(pts.len() <= 600, "{}", pts.len());
        assert!(pts.len() >= 300);
        let max = pts.iter().map(|p| p[1]).fold(f64::MIN, f64::max);
        let spike = f64::from(frames[1234].deg[Joint::Wrist][0]);
        assert!((max - spike).abs() < 1e-6, "{max} {spike}");
        // Points stay in time order.
        assert!(pts.windows(2).all(|w| w[0][0] <= w[1][0]));
        // An unmeasured stretch breaks the line.
        let mut gappy = frames.clone();
        for f in &mut gappy[1000..1100] {
            f.deg[Joint::Wrist][0] = f32::NAN;
        }
        let lines = decimate(
            gappy.iter(),
            Joint::Wrist,
            JointDof::Flexion,
            0.0,
            30.0,
            300,
        );
        assert_eq!(lines.len(), 2);
        assert!(lines[0].last().unwrap()[0] < 10.0 && lines[1][0][0] >= 11.0);
        assert!(lines.iter().flatten().all(|p| p[1].is_finite()));
    }

    #[test]
    fn history_is_bounded_by_time_and_restarts_when_time_goes_back() {
        let mut h = History::new();
        for k in 0..(200 * 100) {
            h.push(frame(k as f64 * 0.01, 0.0));
        }
        let span = h.latest().unwrap().t_s - h.frames().next().unwrap().t_s;
        assert!(
            span <= HISTORY_S + 1e-9 && span > HISTORY_S - 0.02,
            "{span}"
        );
        let cap = h.heap_bytes();
        for k in 0..(600 * 100) {
            h.push(frame(200.0 + k as f64 * 0.01, 0.0));
        }
        assert_eq!(h.heap_bytes(), cap, "the ring grew");
        // 30 s at 100 Hz (the window's first instant may fall either side by rounding).
        let n = h.window(800.0, 30.0).count();
        assert!((2999..=3001).contains(&n), "{n}");
        h.push(frame(1.0, 0.0));
        assert_eq!(h.len(), 1);
    }
}
