//! The units a source may give its channels in, converted to the SI units inside (m/s², rad/s, µT):
//! those BIDS allows for ACCEL, GYRO and MAGN (with the SI prefixes people use), and g, °/s, gauss.

use super::ImportError;

/// What a channel measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    Acceleration,
    AngularRate,
    MagneticField,
}

impl Quantity {
    pub fn words(self) -> &'static str {
        match self {
            Quantity::Acceleration => "acceleration",
            Quantity::AngularRate => "angular rate",
            Quantity::MagneticField => "magnetic field",
        }
    }

    fn known(self) -> &'static str {
        match self {
            Quantity::Acceleration => "m/s^2, m/s2, m/s², g, mg",
            Quantity::AngularRate => "rad/s, deg/s, °/s, dps, mrad/s",
            Quantity::MagneticField => "T, mT, uT, µT, nT, G (gauss), mG",
        }
    }
}

/// The factor that turns a value in `unit` into the SI unit inside; an error naming `file` and
/// `channel` for an empty or unknown unit.
pub fn factor(q: Quantity, unit: &str, file: &str, channel: &str) -> Result<f64, ImportError> {
    let u = unit.trim();
    if u.is_empty() || u.eq_ignore_ascii_case("n/a") {
        return Err(ImportError::Unit {
            file: file.to_owned(),
            channel: channel.to_owned(),
            what: format!(
                "has no unit: give its {} in one of {}",
                q.words(),
                q.known()
            ),
        });
    }
    let f = match q {
        Quantity::Acceleration => match u {
            "m/s^2" | "m/s2" | "m/s²" | "m s-2" | "m*s^-2" => Some(1.0),
            "g" | "G" => Some(handmocap_core::imu::STANDARD_GRAVITY_M_S2),
            "mg" => Some(handmocap_core::imu::STANDARD_GRAVITY_M_S2 * 1e-3),
            _ => None,
        },
        Quantity::AngularRate => match u {
            "rad/s" | "rad s-1" | "rad*s^-1" => Some(1.0),
            "mrad/s" => Some(1e-3),
            "deg/s" | "°/s" | "dps" | "degree/s" | "degrees/s" => {
                Some(std::f64::consts::PI / 180.0)
            }
            _ => None,
        },
        Quantity::MagneticField => match u {
            "T" => Some(1e6),
            "mT" => Some(1e3),
            "uT" | "µT" | "μT" => Some(1.0),
            "nT" => Some(1e-3),
            "G" | "gauss" | "Gs" => Some(100.0),
            "mG" => Some(0.1),
            _ => None,
        },
    };
    f.ok_or_else(|| ImportError::Unit {
        file: file.to_owned(),
        channel: channel.to_owned(),
        what: format!(
            "has the unit `{u}`, which is not a unit of {} handmocap knows ({})",
            q.words(),
            q.known()
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_units_convert_and_unknown_ones_are_named() {
        let f = |q, u| factor(q, u, "f.tsv", "c").unwrap();
        assert_eq!(f(Quantity::Acceleration, "m/s^2"), 1.0);
        assert!((f(Quantity::Acceleration, "g") - 9.80665).abs() < 1e-12);
        assert!((f(Quantity::AngularRate, "deg/s") - 0.017453292519943295).abs() < 1e-15);
        assert!((f(Quantity::MagneticField, "nT") - 1e-3).abs() < 1e-15);
        assert_eq!(f(Quantity::MagneticField, "T"), 1e6);
        let e = factor(Quantity::AngularRate, "furlong/s", "f.tsv", "hand_gyr_x").unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("f.tsv") && text.contains("hand_gyr_x") && text.contains("furlong/s")
        );
        let e = factor(Quantity::MagneticField, "", "f.tsv", "m").unwrap_err();
        assert!(e.to_string().contains("has no unit"));
    }
}
