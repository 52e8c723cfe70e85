//! Tracked points to segments: this project's own segment names map by themselves; any other
//! naming through a `--map` TSV (`tracked_point`, `segment`, optional `sensor_x` and `sensor_z`:
//! where the sensor's x and z axes point on the segment, in words). Each sensor's axes become the
//! rotation into this project's strip axes (x distal, z dorsal).

use std::path::Path;

use glam::{DMat3, DVec3};

use handmocap_core::anatomy::{Segment, Side};

use super::ImportError;

/// One line of a map.
#[derive(Clone, Debug, PartialEq)]
pub struct MapEntry {
    pub tracked_point: String,
    pub segment: Segment,
    pub sensor_x: String,
    pub sensor_z: String,
}

/// The words a sensor axis may point in.
pub const DIRECTIONS: [&str; 6] = ["distal", "proximal", "dorsal", "volar", "radial", "ulnar"];

/// A segment by this project's name (`hand`, `forearm`, `index_proximal`, …).
pub fn segment_named(name: &str) -> Option<Segment> {
    Segment::all().find(|s| s.name() == name.trim())
}

/// Reads a map TSV.
pub fn read_map(path: &Path) -> Result<Vec<MapEntry>, ImportError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|cause| ImportError::Read {
        path: file.clone(),
        cause,
    })?;
    let bad = |line: usize, column: &str, what: String| ImportError::Column {
        file: file.clone(),
        line,
        column: column.to_owned(),
        what,
    };
    let (header, rows) = crate::tsv::parse(&text);
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(tp), Some(seg)) = (col("tracked_point"), col("segment")) else {
        return Err(bad(
            1,
            "tracked_point",
            "a map needs the columns tracked_point and segment (and may have sensor_x, sensor_z)"
                .to_owned(),
        ));
    };
    let (sx, sz) = (col("sensor_x"), col("sensor_z"));
    let mut out: Vec<MapEntry> = Vec::new();
    for (k, cells) in rows.iter().enumerate() {
        let n = k + 2;
        if cells.len() != header.len() {
            return Err(bad(
                n,
                "",
                format!(
                    "{} fields where the header has {}",
                    cells.len(),
                    header.len()
                ),
            ));
        }
        let segment = segment_named(&cells[seg]).ok_or_else(|| {
            bad(
                n,
                "segment",
                format!(
                    "`{}` is not a segment of this project (e.g. hand, forearm, index_proximal, \
                     thumb_metacarpal; docs/IMPORT.md lists them)",
                    cells[seg]
                ),
            )
        })?;
        let word = |c: Option<usize>, default: &str| {
            c.map(|c| cells[c].as_str())
                .filter(|w| !w.is_empty() && *w != "n/a")
                .unwrap_or(default)
                .to_owned()
        };
        let entry = MapEntry {
            tracked_point: cells[tp].clone(),
            segment,
            sensor_x: word(sx, "distal"),
            sensor_z: word(sz, "dorsal"),
        };
        if out.iter().any(|e| e.tracked_point == entry.tracked_point) {
            return Err(bad(
                n,
                "tracked_point",
                format!("`{}` is mapped twice", entry.tracked_point),
            ));
        }
        out.push(entry);
    }
    Ok(out)
}

/// A direction word as a unit vector of the segment's ISB frame (x volar, y proximal, z = x × y:
/// radial on a right hand, ulnar on a left).
fn direction(word: &str, side: Side) -> Option<DVec3> {
    let radial = match side {
        Side::Right => DVec3::Z,
        Side::Left => DVec3::NEG_Z,
    };
    Some(match word {
        "distal" => DVec3::NEG_Y,
        "proximal" => DVec3::Y,
        "dorsal" => DVec3::NEG_X,
        "volar" | "palmar" => DVec3::X,
        "radial" => radial,
        "ulnar" => -radial,
        _ => return None,
    })
}

/// The rotation from a sensor worn with its x and z axes pointing as `x_word` and `z_word` say
/// into this project's strip axes on the same segment; an error naming the tracked point when the
/// words are unknown or not at right angles.
pub fn to_strip_axes(
    x_word: &str,
    z_word: &str,
    side: Side,
    tracked_point: &str,
    file: &str,
) -> Result<DMat3, ImportError> {
    let bad = |what: String| ImportError::Axes {
        file: file.to_owned(),
        tracked_point: tracked_point.to_owned(),
        what,
    };
    let unknown = |w: &str| {
        bad(format!(
            "`{w}` is not a direction; use one of {}",
            DIRECTIONS.join(", ")
        ))
    };
    let x = direction(x_word, side).ok_or_else(|| unknown(x_word))?;
    let z = direction(z_word, side).ok_or_else(|| unknown(z_word))?;
    if x.dot(z).abs() > 1e-9 {
        return Err(bad(format!(
            "its x ({x_word}) and z ({z_word}) axes must be at right angles"
        )));
    }
    // segment_from_sensor of the sensor as worn, and of a strip.
    let worn = DMat3::from_cols(x, z.cross(x), z);
    let (sx, sz) = (DVec3::NEG_Y, DVec3::NEG_X);
    let strip = DMat3::from_cols(sx, sz.cross(sx), sz);
    Ok(strip.transpose() * worn)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_strip_worn_as_designed_needs_no_turn_and_a_reversed_one_a_half_turn() {
        let same = to_strip_axes("distal", "dorsal", Side::Right, "p", "f").unwrap();
        assert!((same - DMat3::IDENTITY).abs_diff_eq(DMat3::ZERO, 1e-12));
        // x pointing proximally, z still dorsal: turned half a turn about z.
        let back = to_strip_axes("proximal", "dorsal", Side::Right, "p", "f").unwrap();
        let v = back * DVec3::new(1.0, 2.0, 3.0);
        assert!((v - DVec3::new(-1.0, -2.0, 3.0)).length() < 1e-12, "{v}");
        // A sensor whose x points radially on a right hand: its x is the strip's y there.
        let side = to_strip_axes("radial", "dorsal", Side::Right, "p", "f").unwrap();
        assert!(((side * DVec3::X) - DVec3::Y).length() < 1e-12);
        assert!(to_strip_axes("distal", "proximal", Side::Right, "p", "f").is_err());
        let e = to_strip_axes("up", "dorsal", Side::Right, "p", "f").unwrap_err();
        assert!(e.to_string().contains("`up` is not a direction"), "{e}");
    }
}
