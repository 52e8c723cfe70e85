//! Which directions a set of readings covers: [`COVERAGE_CELLS`] nearly equal-area cells (Voronoi
//! cells of a Fibonacci sphere), counted as readings arrive. Never fits.

use glam::DVec3;

use super::COVERAGE_CELLS;

/// Incremental direction-coverage counter over [`COVERAGE_CELLS`] nearly equal-area cells
/// (Voronoi cells of a Fibonacci sphere). Usable live, e.g. with a previous calibration applied.
#[derive(Debug, Clone)]
pub struct DirectionCoverage {
    pub(super) centres: Vec<DVec3>,
    hit: Vec<bool>,
}

impl Default for DirectionCoverage {
    fn default() -> Self {
        Self::new()
    }
}

impl DirectionCoverage {
    /// An empty counter.
    pub fn new() -> Self {
        let golden_angle_rad = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
        let n = COVERAGE_CELLS as f64;
        let centres = (0..COVERAGE_CELLS)
            .map(|i| {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / n;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden_angle_rad * i as f64;
                DVec3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        Self {
            centres,
            hit: vec![false; COVERAGE_CELLS],
        }
    }

    /// Marks the cell of `direction` (any length > 0). Returns `false` for a zero or non-finite vector.
    pub fn add(&mut self, direction: DVec3) -> bool {
        let Some(unit) = direction.try_normalize() else {
            return false;
        };
        let mut best = (0, f64::NEG_INFINITY);
        for (i, c) in self.centres.iter().enumerate() {
            let dot = c.dot(unit);
            if dot > best.1 {
                best = (i, dot);
            }
        }
        if let Some(cell) = self.hit.get_mut(best.0) {
            *cell = true;
        }
        true
    }

    /// Number of cells with at least one direction.
    pub fn covered_cells(&self) -> usize {
        self.hit.iter().filter(|&&h| h).count()
    }

    /// Fraction of cells with at least one direction, 0…1.
    pub fn fraction(&self) -> f64 {
        self.covered_cells() as f64 / COVERAGE_CELLS as f64
    }

    /// Each cell's centre (a unit vector) and whether it holds a direction, for drawing the sphere.
    pub fn cells(&self) -> impl Iterator<Item = (DVec3, bool)> + '_ {
        self.centres.iter().copied().zip(self.hit.iter().copied())
    }
}
