//! Rotations estimated from data: the TRIAD rotation between two vector pairs and the mean of unit
//! quaternions. Pure geometry: never reads a series.

use glam::{DQuat, DVec3};

/// The mean of unit quaternions (signs aligned to the first), normalised.
pub(crate) fn mean_rotation(qs: impl Iterator<Item = DQuat>) -> Option<DQuat> {
    let sum = qs.fold(None::<glam::DVec4>, |acc, q| {
        let v = glam::DVec4::from(q);
        Some(match acc {
            None => v,
            Some(a) => a + if a.dot(v) < 0.0 { -v } else { v },
        })
    });
    sum.and_then(|v| v.try_normalize()).map(DQuat::from_vec4)
}

/// The rotation `R` with `R·a1 = b1` and `R·a2` as close to `b2` as orthogonality allows (TRIAD).
/// `None` if either pair is (nearly) parallel.
pub(crate) fn triad(a1: DVec3, a2: DVec3, b1: DVec3, b2: DVec3) -> Option<DQuat> {
    let frame = |p: DVec3, s: DVec3| -> Option<glam::DMat3> {
        let p = p.try_normalize()?;
        let n = p.cross(s);
        if n.length() < 0.2 * s.length() {
            return None;
        }
        let n = n.normalize();
        Some(glam::DMat3::from_cols(p, n, p.cross(n)))
    };
    let (ta, tb) = (frame(a1, a2)?, frame(b1, b2)?);
    Some(DQuat::from_mat3(&(tb * ta.transpose())).normalize())
}
