//! A magnetometer calibration taken live, one IMU: a window of the latest readings refitted as they
//! arrive, with the directions covered so far and what to tell the clinician. Never reads a device
//! or stores a calibration.

use glam::DVec3;

use super::{
    DirectionCoverage, MIN_VALID_SAMPLES, MagCalibration, MagCalibrationError, MagCalibrationFit,
    MagCalibrationVerdict, fit_mag_calibration, is_valid_sample,
};

/// The most recent samples a live calibration fits (two minutes at the magnetometer's 100 Hz): a
/// clinician who turned the hand badly at first can go on turning instead of starting again.
pub const LIVE_WINDOW_SAMPLES: usize = 12_000;
/// New samples between two fits of a live calibration (two seconds at 100 Hz).
pub const LIVE_REFIT_EVERY: usize = 200;

/// A magnetometer calibration taken live, one IMU: samples as they arrive (already corrected by
/// the calibration in use), refitted every [`LIVE_REFIT_EVERY`] samples over the latest
/// [`LIVE_WINDOW_SAMPLES`], with the directions covered so far.
#[derive(Debug, Clone, Default)]
pub struct LiveMagCalibration {
    samples: std::collections::VecDeque<DVec3>,
    since_fit: usize,
    fit: Option<Result<MagCalibrationFit, MagCalibrationError>>,
    /// The latest fit that succeeded: the directions covered are the window's readings corrected
    /// by it (by nothing before the first).
    good: Option<MagCalibration>,
    coverage: DirectionCoverage,
}

/// What a live calibration has come to so far, in the clinician's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveMagProgress {
    /// Samples in the window.
    pub samples: usize,
    /// Fraction of directions covered (by the latest fit's corrected field, before a fit by the
    /// readings as they come), 0…1.
    pub coverage_fraction: f64,
    /// The sphere's cells: centre (unit vector, sensor axes) and whether covered.
    pub cells: Vec<(DVec3, bool)>,
    /// The latest fit, when one succeeded.
    pub fit: Option<MagCalibrationFit>,
    /// The verdict ([`MagCalibrationVerdict::Good`] only with a fit).
    pub verdict: MagCalibrationVerdict,
    /// What to do, in words.
    pub message: String,
}

impl LiveMagProgress {
    /// Whether the calibration is good enough to keep.
    pub fn is_good(&self) -> bool {
        self.fit.is_some() && self.verdict == MagCalibrationVerdict::Good
    }
}

impl LiveMagCalibration {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one magnetometer sample (µT, sensor axes); invalid ones are skipped.
    pub fn push(&mut self, mag_ut: DVec3) {
        if !is_valid_sample(&mag_ut) {
            return;
        }
        if self.samples.len() == LIVE_WINDOW_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(mag_ut);
        self.coverage.add(self.corrected(mag_ut));
        self.since_fit += 1;
        if self.since_fit >= LIVE_REFIT_EVERY {
            self.refit();
        }
    }

    /// Fits the window now (also done by [`push`](Self::push) every [`LIVE_REFIT_EVERY`] samples).
    pub fn refit(&mut self) {
        self.since_fit = 0;
        if self.samples.len() < MIN_VALID_SAMPLES {
            return;
        }
        let fit = fit_mag_calibration(self.samples.make_contiguous());
        if let Ok(f) = &fit {
            self.good = Some(f.calibration);
        }
        self.fit = Some(fit);
        // The window's directions only: samples that left it no longer count.
        let mut coverage = DirectionCoverage::new();
        for &s in &self.samples {
            coverage.add(self.corrected(s));
        }
        self.coverage = coverage;
    }

    /// A reading as the latest good fit corrects it.
    fn corrected(&self, mag_ut: DVec3) -> DVec3 {
        self.good.map_or(mag_ut, |c| c.apply(mag_ut))
    }

    /// Where the calibration stands.
    pub fn progress(&self) -> LiveMagProgress {
        let coverage_fraction = self.coverage.fraction();
        let rotate = MagCalibrationVerdict::NeedMoreRotation {
            coverage_pct: 100.0 * coverage_fraction,
        };
        // Until a fit succeeds, every reason (too few samples, one plane, too few directions)
        // asks for the same thing: more turning.
        let (fit, verdict, message) = match &self.fit {
            Some(Ok(f)) => (Some(*f), f.verdict(), f.verdict().message()),
            Some(Err(_)) | None => (None, rotate, rotate.message()),
        };
        LiveMagProgress {
            samples: self.samples.len(),
            coverage_fraction,
            cells: self.coverage.cells().collect(),
            fit,
            verdict,
            message,
        }
    }
}
