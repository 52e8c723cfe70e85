//! Movement quality from an angular speed profile: SPARC, the spectral arc length (Balasubramanian,
//! Melendez-Calderon, Roby-Brami & Burdet, J NeuroEng Rehabil 12:112, 2015), peak speed, movement
//! time, and the share of the speed's power in the tremor band (4–12 Hz).

use serde::Serialize;

/// SPARC's parameters (the paper's): amplitude threshold of the adaptive cut-off, the highest cut-off
/// frequency, and the zero padding (the spectrum's length is 2^(⌈log2 N⌉ + 4)).
pub const SPARC_AMPLITUDE_THRESHOLD: f64 = 0.05;
pub const SPARC_MAX_CUTOFF_HZ: f64 = 10.0;
pub const SPARC_PAD_LEVEL: u32 = 4;

/// The tremor band, Hz.
pub const TREMOR_BAND_HZ: (f64, f64) = (4.0, 12.0);

/// |DFT| of `x` zero-padded to `nfft` points at bins `0..=k_max`.
fn magnitudes(x: &[f64], nfft: usize, k_max: usize) -> Vec<f64> {
    (0..=k_max)
        .map(|k| {
            let w = -std::f64::consts::TAU * k as f64 / nfft as f64;
            let (mut re, mut im) = (0.0, 0.0);
            for (n, v) in x.iter().enumerate() {
                let (s, c) = (w * n as f64).sin_cos();
                re += v * c;
                im += v * s;
            }
            re.hypot(im)
        })
        .collect()
}

/// SPARC of a speed profile sampled at `fs` Hz: the negative arc length of its normalised Fourier
/// magnitude spectrum from 0 Hz to the adaptive cut-off (the highest frequency up to 10 Hz where the
/// magnitude is still ≥ 5 % of its peak), with frequency normalised to that cut-off. Closer to 0 is
/// smoother. `None` for fewer than 4 samples or a profile without motion.
pub fn sparc(speed: &[f64], fs: f64) -> Option<f64> {
    if speed.len() < 4 || !(fs.is_finite() && fs > 0.0) || speed.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let bits = (speed.len() as f64).log2().ceil() as u32 + SPARC_PAD_LEVEL;
    let nfft = 1usize << bits.min(24);
    let df = fs / nfft as f64;
    let k_max = ((SPARC_MAX_CUTOFF_HZ / df).floor() as usize).min(nfft / 2);
    let mag = magnitudes(speed, nfft, k_max);
    let peak = mag.iter().copied().fold(0.0, f64::max);
    if peak <= 0.0 {
        return None;
    }
    let m: Vec<f64> = mag.iter().map(|v| v / peak).collect();
    let first = m.iter().position(|v| *v >= SPARC_AMPLITUDE_THRESHOLD)?;
    let last = m.iter().rposition(|v| *v >= SPARC_AMPLITUDE_THRESHOLD)?;
    if last <= first {
        return Some(0.0);
    }
    let span = (last - first) as f64;
    let arc: f64 = m[first..=last]
        .windows(2)
        .map(|w| (1.0 / span).hypot(w[1] - w[0]))
        .sum();
    Some(-arc)
}

/// The share (0–1) of a speed profile's power in the tremor band, from its periodogram (the mean
/// removed); `None` for a profile without variation.
pub fn tremor_ratio(speed: &[f64], fs: f64) -> Option<f64> {
    if speed.len() < 16 || !(fs.is_finite() && fs > 0.0) {
        return None;
    }
    let mean = speed.iter().sum::<f64>() / speed.len() as f64;
    let x: Vec<f64> = speed.iter().map(|v| v - mean).collect();
    let n = x.len();
    let k_max = n / 2;
    let mag = magnitudes(&x, n, k_max);
    let df = fs / n as f64;
    let (mut band, mut total) = (0.0, 0.0);
    for (k, m) in mag.iter().enumerate().skip(1) {
        let p = m * m;
        total += p;
        let f = k as f64 * df;
        if f >= TREMOR_BAND_HZ.0 && f <= TREMOR_BAND_HZ.1 {
            band += p;
        }
    }
    (total > 0.0).then(|| band / total)
}

/// Speed below this share of a task's peak is rest between movements.
pub const MOVEMENT_THRESHOLD: f64 = 0.1;

/// The quality of the movements of a speed profile.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MovementQuality {
    /// Movements found (speed above 10 % of the peak for at least 0.2 s).
    pub movements: usize,
    /// Median SPARC of the movements.
    pub sparc: Option<f64>,
    pub peak_speed_deg_s: f64,
    /// Mean duration of a movement, s.
    pub movement_time_s: Option<f64>,
    /// Share of the speed's power in 4–12 Hz over the whole profile.
    pub tremor_ratio: Option<f64>,
}

/// Splits a task into movements and scores each. `voluntary` is the speed (deg/s at `fs` Hz) of the
/// low-passed angles, without tremor: it finds the movements (above 10 % of its peak for at least
/// 0.2 s) and gives the peak speed. `speed` is the speed of the angles as measured: each movement's
/// SPARC and the tremor share come from it, so a tremor lowers the smoothness it belongs to.
pub fn movement_quality(speed: &[f64], voluntary: &[f64], fs: f64) -> MovementQuality {
    let peak = voluntary.iter().copied().fold(0.0, f64::max);
    let threshold = MOVEMENT_THRESHOLD * peak;
    let min_len = (0.2 * fs).ceil() as usize;
    let mut movements: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    let speed = &speed[..speed.len().min(voluntary.len())];
    for (k, v) in voluntary.iter().take(speed.len()).enumerate() {
        match (start, *v > threshold) {
            (None, true) => start = Some(k),
            (Some(s), false) => {
                if k - s >= min_len {
                    movements.push((s, k));
                }
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start
        && speed.len() - s >= min_len
    {
        movements.push((s, speed.len()));
    }
    let mut sparcs: Vec<f64> = movements
        .iter()
        .filter_map(|&(a, b)| sparc(&speed[a..b], fs))
        .collect();
    sparcs.sort_by(f64::total_cmp);
    let median = (!sparcs.is_empty()).then(|| {
        let n = sparcs.len();
        if n % 2 == 1 {
            sparcs[n / 2]
        } else {
            0.5 * (sparcs[n / 2 - 1] + sparcs[n / 2])
        }
    });
    let time = (!movements.is_empty()).then(|| {
        movements
            .iter()
            .map(|(a, b)| (b - a) as f64 / fs)
            .sum::<f64>()
            / movements.len() as f64
    });
    MovementQuality {
        movements: movements.len(),
        sparc: median,
        peak_speed_deg_s: peak,
        movement_time_s: time,
        tremor_ratio: tremor_ratio(speed, fs),
    }
}

/// The speed profile of a minimum-jerk movement (Flash & Hogan 1985) of unit amplitude lasting `d` s,
/// sampled at `fs` Hz, with `rest_s` of rest before and after: the smoothest movement, SPARC's
/// reference shape.
pub fn min_jerk_speed(d: f64, fs: f64, rest_s: f64) -> Vec<f64> {
    let n = ((d + 2.0 * rest_s) * fs) as usize;
    (0..n)
        .map(|k| {
            let u = (k as f64 / fs - rest_s) / d;
            if (0.0..=1.0).contains(&u) {
                30.0 * u * u * (1.0 - u) * (1.0 - u) / d
            } else {
                0.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparc_is_dimensionless_and_falls_with_tremor_and_submovements() {
        let one = sparc(&min_jerk_speed(1.0, 100.0, 0.5), 100.0).unwrap();
        println!("SPARC of a minimum-jerk movement: {one:.4}");
        // Independent of the movement's duration and amplitude (the measure is dimensionless).
        let long: Vec<f64> = min_jerk_speed(2.0, 100.0, 1.0)
            .iter()
            .map(|v| 3.0 * v)
            .collect();
        let two_s = sparc(&long, 100.0).unwrap();
        assert!((one - two_s).abs() < 0.02, "{one} vs {two_s}");
        // A 6 Hz tremor on the angle (its speed a third of the movement's peak) is less smooth, and
        // so are two submovements.
        let tremor: Vec<f64> = min_jerk_speed(1.0, 100.0, 0.5)
            .iter()
            .enumerate()
            .map(|(k, v)| (v + 0.6 * (std::f64::consts::TAU * 6.0 * k as f64 / 100.0).cos()).abs())
            .collect();
        let shaky = sparc(&tremor, 100.0).unwrap();
        assert!(shaky < one - 0.3, "{shaky} vs {one}");
        let mut twice = min_jerk_speed(0.5, 100.0, 0.25);
        twice.extend(min_jerk_speed(0.5, 100.0, 0.25));
        assert!(sparc(&twice, 100.0).unwrap() < one - 0.3);
    }

    #[test]
    fn movements_are_found_and_tremor_shows_in_its_band() {
        let mut speed = min_jerk_speed(1.0, 100.0, 0.5);
        speed.extend(min_jerk_speed(1.0, 100.0, 0.5));
        let q = movement_quality(&speed, &speed, 100.0);
        assert_eq!(q.movements, 2);
        assert!((q.peak_speed_deg_s - 1.875).abs() < 0.01);
        assert!(q.tremor_ratio.unwrap() < 0.05);
        let shaky: Vec<f64> = speed
            .iter()
            .enumerate()
            .map(|(k, v)| (v + 0.6 * (std::f64::consts::TAU * 6.0 * k as f64 / 100.0).cos()).abs())
            .collect();
        let r = tremor_ratio(&shaky, 100.0).unwrap();
        assert!(r > 0.15, "{r}");
    }
}
