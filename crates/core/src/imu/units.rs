//! Raw MPU9250/AK8963 counts to SI units in the MPU's axes: sensitivities per configured range, the
//! AK8963 axis order and fuse-ROM sensitivity adjustment, temperature, and saturation flags.

use glam::DVec3;

use handmocap_protocol::{ImuConfig, RawAccGyr, RawMag};

/// Standard gravity used to convert g to m/s² (the accelerometer is specified in g).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;
/// AK8963 sensitivity in 16-bit output mode.
pub const MAG_UT_PER_LSB_16BIT: f64 = 0.15;
/// AK8963 sensitivity in 14-bit output mode.
pub const MAG_UT_PER_LSB_14BIT: f64 = 0.6;
/// MPU9250 temperature sensor: 333.87 LSB/°C, 0 LSB at 21 °C.
pub const TEMP_LSB_PER_C: f64 = 333.87;
pub const TEMP_OFFSET_C: f64 = 21.0;

/// One ACC/GYR sample in SI units, MPU axes, before calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccGyrSi {
    pub acc_m_s2: DVec3,
    pub gyr_rad_s: DVec3,
    pub temp_c: f64,
    /// Some axis sits at the int16 limit: the true value may be larger.
    pub acc_saturated: bool,
    pub gyr_saturated: bool,
}

fn saturated(v: &[i16; 3]) -> bool {
    v.iter().any(|&c| c == i16::MAX || c == i16::MIN)
}

fn vec(v: &[i16; 3]) -> DVec3 {
    DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

/// Scales one FIFO record with the IMU's configured ranges.
pub fn acc_gyr_to_si(raw: &RawAccGyr, config: &ImuConfig) -> AccGyrSi {
    let acc_scale = STANDARD_GRAVITY_M_S2 / config.acc_range.lsb_per_g();
    let gyr_scale = (1.0 / config.gyr_range.lsb_per_dps()).to_radians();
    AccGyrSi {
        acc_m_s2: vec(&raw.acc) * acc_scale,
        gyr_rad_s: vec(&raw.gyr) * gyr_scale,
        temp_c: f64::from(raw.temp) / TEMP_LSB_PER_C + TEMP_OFFSET_C,
        acc_saturated: saturated(&raw.acc),
        gyr_saturated: saturated(&raw.gyr),
    }
}

/// A magnetometer sample in µT in the MPU's axes, before calibration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagSi {
    pub mag_ut: DVec3,
    /// ST2.HOFL: the field exceeded the measurement range; the value is not valid.
    pub overflow: bool,
}

/// Sensitivity adjustment factor from one fuse-ROM ASA byte: `(ASA − 128) / 256 + 1`.
pub fn asa_factor(asa: u8) -> f64 {
    (f64::from(asa) - 128.0) / 256.0 + 1.0
}

/// Scales one AK8963 record, applies the sensitivity adjustment and maps it into the MPU's axes
/// (AK8963 x = MPU y, y = MPU x, z = −MPU z).
pub fn mag_to_si(raw: &RawMag, asa: [u8; 3]) -> MagSi {
    let lsb = if raw.st2 & RawMag::ST2_BITM != 0 {
        MAG_UT_PER_LSB_16BIT
    } else {
        MAG_UT_PER_LSB_14BIT
    };
    let h = [0, 1, 2].map(|i| f64::from(raw.raw[i]) * lsb * asa_factor(asa[i]));
    MagSi {
        mag_ut: DVec3::new(h[1], h[0], -h[2]),
        overflow: raw.overflowed(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_protocol::{AccRange, GyrRange};

    #[test]
    fn one_g_and_full_scale_rates_convert_per_datasheet_sensitivity() {
        let config = ImuConfig {
            acc_range: AccRange::G4,
            gyr_range: GyrRange::Dps500,
            ..ImuConfig::default()
        };
        let raw = RawAccGyr {
            acc: [8192, 0, -8192],
            temp: 0,
            gyr: [655, 32767, 0],
        };
        let si = acc_gyr_to_si(&raw, &config);
        assert!((si.acc_m_s2.x - STANDARD_GRAVITY_M_S2).abs() < 1e-12);
        assert!((si.acc_m_s2.z + STANDARD_GRAVITY_M_S2).abs() < 1e-12);
        assert!((si.gyr_rad_s.x.to_degrees() - 10.0).abs() < 1e-9);
        assert!((si.temp_c - 21.0).abs() < 1e-12);
        assert!(si.gyr_saturated && !si.acc_saturated);
    }

    #[test]
    fn ak8963_axes_are_swapped_and_z_inverted_into_mpu_axes() {
        let raw = RawMag {
            st1: 1,
            raw: [100, 200, 300],
            st2: RawMag::ST2_BITM,
        };
        let si = mag_to_si(&raw, [128, 128, 128 + 64]);
        assert!((si.mag_ut - DVec3::new(30.0, 15.0, -45.0 * 1.25)).length() < 1e-9);
        assert!(!si.overflow);
    }
}
