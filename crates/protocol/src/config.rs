//! Per-IMU sensor configuration as the MPU9250 supports it: sample-rate divider, low-pass, full-scale ranges.

use serde::{Deserialize, Serialize};

/// MPU9250 internal sample clock with the digital low-pass filter enabled (DLPF_CFG 1..=6).
pub const INTERNAL_RATE_HZ: f64 = 1000.0;
/// AK8963 continuous measurement mode 2.
pub const MAG_RATE_HZ: f64 = 100.0;

/// Accelerometer full scale (ACCEL_FS_SEL).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum AccRange {
    G2,
    G4,
    G8,
    G16,
}

impl AccRange {
    pub const ALL: [AccRange; 4] = [AccRange::G2, AccRange::G4, AccRange::G8, AccRange::G16];

    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(code: u8) -> Option<AccRange> {
        Self::ALL.get(usize::from(code)).copied()
    }

    pub fn full_scale_g(self) -> f64 {
        [2.0, 4.0, 8.0, 16.0][self as usize]
    }

    /// Sensitivity from the MPU9250 datasheet, LSB per g.
    pub fn lsb_per_g(self) -> f64 {
        [16384.0, 8192.0, 4096.0, 2048.0][self as usize]
    }

    pub fn from_g(g: f64) -> Option<AccRange> {
        Self::ALL.into_iter().find(|r| r.full_scale_g() == g)
    }
}

/// Gyroscope full scale (GYRO_FS_SEL).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GyrRange {
    Dps250,
    Dps500,
    Dps1000,
    Dps2000,
}

impl GyrRange {
    pub const ALL: [GyrRange; 4] = [
        GyrRange::Dps250,
        GyrRange::Dps500,
        GyrRange::Dps1000,
        GyrRange::Dps2000,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(code: u8) -> Option<GyrRange> {
        Self::ALL.get(usize::from(code)).copied()
    }

    pub fn full_scale_dps(self) -> f64 {
        [250.0, 500.0, 1000.0, 2000.0][self as usize]
    }

    /// Sensitivity from the MPU9250 datasheet, LSB per °/s.
    pub fn lsb_per_dps(self) -> f64 {
        [131.0, 65.5, 32.8, 16.4][self as usize]
    }

    pub fn from_dps(dps: f64) -> Option<GyrRange> {
        Self::ALL.into_iter().find(|r| r.full_scale_dps() == dps)
    }
}

/// Digital low-pass setting (DLPF_CFG and A_DLPF_CFG, both 1..=6, which keep the 1 kHz internal rate).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Dlpf {
    Hz184,
    Hz92,
    Hz41,
    Hz20,
    Hz10,
    Hz5,
}

impl Dlpf {
    pub const ALL: [Dlpf; 6] = [
        Dlpf::Hz184,
        Dlpf::Hz92,
        Dlpf::Hz41,
        Dlpf::Hz20,
        Dlpf::Hz10,
        Dlpf::Hz5,
    ];

    /// Register value 1..=6.
    pub fn code(self) -> u8 {
        self as u8 + 1
    }

    pub fn from_code(code: u8) -> Option<Dlpf> {
        code.checked_sub(1)
            .and_then(|i| Self::ALL.get(usize::from(i)).copied())
    }

    /// Gyroscope 3 dB bandwidth from the datasheet.
    pub fn gyr_bandwidth_hz(self) -> f64 {
        [184.0, 92.0, 41.0, 20.0, 10.0, 5.0][self as usize]
    }

    /// Accelerometer 3 dB bandwidth from the datasheet.
    pub fn acc_bandwidth_hz(self) -> f64 {
        [218.1, 99.0, 44.8, 21.2, 10.2, 5.05][self as usize]
    }
}

/// Configuration of one IMU. ACC and GYR share the output rate `1000 / (1 + rate_divider)` Hz.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImuConfig {
    pub enabled: bool,
    /// SMPLRT_DIV register.
    pub rate_divider: u8,
    pub dlpf: Dlpf,
    pub acc_range: AccRange,
    pub gyr_range: GyrRange,
}

impl Default for ImuConfig {
    fn default() -> Self {
        ImuConfig {
            enabled: true,
            rate_divider: 0,
            dlpf: Dlpf::Hz184,
            acc_range: AccRange::G8,
            gyr_range: GyrRange::Dps2000,
        }
    }
}

/// A requested ACC/GYR rate that the 1 kHz clock cannot produce.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error(
    "{requested_hz} Hz is not 1000/(1+n) for n in 0..=255; nearest supported rates: {below_hz:.3} Hz and {above_hz:.3} Hz"
)]
pub struct UnsupportedRate {
    pub requested_hz: f64,
    pub below_hz: f64,
    pub above_hz: f64,
}

impl ImuConfig {
    pub fn rate_hz(&self) -> f64 {
        INTERNAL_RATE_HZ / (1.0 + f64::from(self.rate_divider))
    }

    /// Sample period in ticks of the 1 kHz internal clock.
    pub fn period_ticks(&self) -> u64 {
        1 + u64::from(self.rate_divider)
    }

    pub fn period_s(&self) -> f64 {
        (1.0 + f64::from(self.rate_divider)) / INTERNAL_RATE_HZ
    }

    /// The divider for an exactly supported rate.
    pub fn divider_for_rate(rate_hz: f64) -> Result<u8, UnsupportedRate> {
        let n = INTERNAL_RATE_HZ / rate_hz - 1.0;
        let rounded = nearest_integer(n);
        if rate_hz.is_finite()
            && rate_hz > 0.0
            && (n - rounded).abs() < 1e-6
            && (0.0..=255.0).contains(&rounded)
        {
            return Ok(rounded as u8);
        }
        let (lo, hi) = divider_bounds(n);
        Err(UnsupportedRate {
            requested_hz: rate_hz,
            below_hz: INTERNAL_RATE_HZ / (1.0 + hi),
            above_hz: INTERNAL_RATE_HZ / (1.0 + lo),
        })
    }

    /// Every supported ACC/GYR rate, fastest first (for pickers).
    pub fn supported_rates_hz() -> impl Iterator<Item = f64> {
        (0..=255u16).map(|d| INTERNAL_RATE_HZ / (1.0 + f64::from(d)))
    }
}

/// `n` rounded half away from zero; `core` has no `f64::round` without `std`.
fn nearest_integer(n: f64) -> f64 {
    // Beyond 2^52 every f64 is an integer already (and NaN/inf stay as they are).
    if !n.is_finite() || n.abs() >= 4_503_599_627_370_496.0 {
        return n;
    }
    let t = n as i64;
    let frac = n - t as f64;
    let r = if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    };
    r as f64
}

/// `(floor(n), ceil(n))`, each clamped to the divider range 0..=255 (NaN gives 0).
fn divider_bounds(n: f64) -> (f64, f64) {
    if n.is_nan() || n <= 0.0 {
        return (0.0, 0.0);
    }
    if n >= 255.0 {
        return (255.0, 255.0);
    }
    let floor = f64::from(n as u32);
    let ceil = if floor < n { floor + 1.0 } else { floor };
    (floor, ceil)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_core_only_rounding_matches_std() {
        for n in [
            -300.5, -2.5, -0.5, -0.49, 0.0, 0.2, 0.5, 1.0, 1.49999, 2.5, 254.2, 254.7, 255.0, 300.0,
        ] {
            assert_eq!(nearest_integer(n), n.round(), "{n}");
            let (lo, hi) = divider_bounds(n);
            assert_eq!(lo, n.floor().clamp(0.0, 255.0), "{n}");
            assert_eq!(hi, n.ceil().clamp(0.0, 255.0), "{n}");
        }
        assert!(nearest_integer(f64::NAN).is_nan());
        assert_eq!(divider_bounds(f64::NAN), (0.0, 0.0));
    }

    #[test]
    fn rate_divider_round_trips_for_supported_rates_and_explains_others() {
        assert_eq!(ImuConfig::divider_for_rate(1000.0), Ok(0));
        assert_eq!(ImuConfig::divider_for_rate(100.0), Ok(9));
        assert_eq!(ImuConfig::divider_for_rate(1000.0 / 3.0), Ok(2));
        let err = ImuConfig::divider_for_rate(300.0).unwrap_err();
        assert!((err.below_hz - 250.0).abs() < 1e-9 && (err.above_hz - 1000.0 / 3.0).abs() < 1e-9);
        assert!(ImuConfig::divider_for_rate(0.0).is_err());
        assert!(ImuConfig::divider_for_rate(f64::NAN).is_err());
        assert!(ImuConfig::divider_for_rate(2000.0).is_err());
    }

    #[test]
    fn register_codes_round_trip() {
        for r in AccRange::ALL {
            assert_eq!(AccRange::from_code(r.code()), Some(r));
        }
        for r in GyrRange::ALL {
            assert_eq!(GyrRange::from_code(r.code()), Some(r));
        }
        for d in Dlpf::ALL {
            assert_eq!(Dlpf::from_code(d.code()), Some(d));
        }
        assert_eq!(Dlpf::from_code(0), None);
        assert_eq!(Dlpf::from_code(7), None);
    }
}
