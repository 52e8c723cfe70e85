//! Agreement of the session's joint angles with the reference's, per joint and degree of freedom,
//! at the session's instants within the window: RMSE, mean difference (bias, session − reference),
//! Bland–Altman 95 % limits of agreement (bias ± 1.96 SD of the differences), the largest error and
//! when, and Pearson's correlation. An instant counts where both measured the angle.

use serde::Serialize;

use handmocap_core::anatomy::{Joint, JointDof};

use super::align::{Alignment, MAX_GAP_PERIODS, Moments};
use super::reference::Reference;
use crate::derive::angles::AngleSeries;

/// One joint angle's agreement, degrees.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Agreement {
    pub joint: String,
    pub dof: JointDof,
    /// Instants where both measured the angle.
    pub n: usize,
    pub rmse_deg: f64,
    pub bias_deg: f64,
    pub sd_deg: f64,
    pub loa_low_deg: f64,
    pub loa_high_deg: f64,
    pub max_abs_deg: f64,
    /// Session time of the largest error, s.
    pub max_at_s: f64,
    /// Pearson's r; `None` where either signal is constant.
    pub correlation: Option<f64>,
}

/// The two signals of one joint angle on the session's instants within the window, degrees.
#[derive(Clone, Debug, PartialEq)]
pub struct Paired {
    pub joint: Joint,
    pub dof: JointDof,
    pub session_deg: Vec<Option<f64>>,
    pub reference_deg: Vec<Option<f64>>,
}

/// Every joint angle both have: the statistics and the paired signals, with the instants.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub t_s: Vec<f64>,
    pub agreements: Vec<(Agreement, Paired)>,
    /// Reference columns of joints the session never measured.
    pub unmeasured: Vec<String>,
}

/// Compares `series` with `reference` placed by `alignment`, from `window.0` to `window.1`
/// (session time, s).
pub fn compare(
    series: &AngleSeries,
    reference: &Reference,
    alignment: &Alignment,
    window: (f64, f64),
) -> Comparison {
    let max_gap = MAX_GAP_PERIODS * reference.median_period_s();
    let ks: Vec<usize> = (0..series.t_s.len())
        .filter(|&k| series.t_s[k] >= window.0 && series.t_s[k] <= window.1)
        .collect();
    let t_s: Vec<f64> = ks.iter().map(|&k| series.t_s[k]).collect();
    let mut agreements = Vec::new();
    let mut unmeasured = Vec::new();
    for col in &reference.columns {
        let d = match col.dof {
            JointDof::Flexion => 0,
            JointDof::Adduction => 1,
            JointDof::Rotation => 2,
        };
        let session_deg: Vec<Option<f64>> = ks
            .iter()
            .map(|&k| series.angles[k].get(col.joint).map(|a| a[d].to_degrees()))
            .collect();
        let reference_deg: Vec<Option<f64>> = t_s
            .iter()
            .map(|&t| reference.at(col, t - alignment.offset_s, max_gap))
            .collect();
        let paired = Paired {
            joint: col.joint,
            dof: col.dof,
            session_deg,
            reference_deg,
        };
        match statistics(&paired, &t_s) {
            Some(a) => agreements.push((a, paired)),
            None => unmeasured.push(col.dof.column(col.joint)),
        }
    }
    Comparison {
        t_s,
        agreements,
        unmeasured,
    }
}

/// The statistics of one pair of signals; `None` where no instant has both.
fn statistics(p: &Paired, t_s: &[f64]) -> Option<Agreement> {
    let mut moments = Moments::default();
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    let (mut max_abs, mut max_at) = (0.0f64, f64::NAN);
    for ((s, r), &t) in p.session_deg.iter().zip(&p.reference_deg).zip(t_s) {
        let (Some(s), Some(r)) = (s, r) else { continue };
        let e = s - r;
        moments.add(*s, *r);
        sum += e;
        sum_sq += e * e;
        if e.abs() > max_abs || max_at.is_nan() {
            max_abs = e.abs();
            max_at = t;
        }
    }
    let n = moments.n;
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let bias = sum / nf;
    // Sample SD of the differences (n − 1), as Bland and Altman (1986) use it.
    let sd = if n > 1 {
        ((sum_sq - nf * bias * bias).max(0.0) / (nf - 1.0)).sqrt()
    } else {
        0.0
    };
    Some(Agreement {
        joint: p.joint.name(),
        dof: p.dof,
        n,
        rmse_deg: (sum_sq / nf).sqrt(),
        bias_deg: bias,
        sd_deg: sd,
        loa_low_deg: bias - 1.96 * sd,
        loa_high_deg: bias + 1.96 * sd,
        max_abs_deg: max_abs,
        max_at_s: max_at,
        correlation: moments.correlation(),
    })
}
