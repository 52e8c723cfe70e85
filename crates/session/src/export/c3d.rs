//! `--format c3d`: the reconstructed hand (`kinematics::reconstruct`) as C3D marker trajectories, one
//! marker per joint centre and fingertip plus wrist and elbow, in mm in the ENU world with the wrist
//! joint centre at the origin; points that depend on an unmeasured segment are invalid (negative
//! residual word, coordinates 0). Written with the `c3dio` crate (docs/EXPORTS.md).

use std::path::Path;

use c3dio::{C3d, C3dWriteError, DataFormat, MarkerPoint, Parameter};
use glam::DVec3;

use super::{ExportError, check_series, reconstruction};
use crate::derive::DerivedSession;
use crate::derive::angles::AngleSeries;
use handmocap_core::anatomy::{Finger, HandPositions, PerSegment, Segment, StripPosition};

/// The C3D integer format stores a coordinate as `round(value / POINT:SCALE)` in an i16; the scale
/// is chosen so that the largest coordinate maps to this many units (the C3D documentation's rule).
const INTEGER_RANGE: f64 = 32000.0;
/// Frames beyond this do not fit the header's 16-bit last-frame word.
const HEADER_MAX_FRAMES: usize = u16::MAX as usize;

/// A point of the hand written as a marker.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Site {
    Wrist,
    Elbow,
    /// `k` = 0 the digit's proximal joint (MCP, thumb CMC), 1 and 2 the next joints, 3 the tip.
    Digit(Finger, usize),
}

impl Site {
    /// All markers in file order: wrist, elbow, then each digit proximal to distal.
    pub fn all() -> Vec<Site> {
        let mut out = vec![Site::Wrist, Site::Elbow];
        for f in Finger::ALL {
            out.extend((0..4).map(|k| Site::Digit(f, k)));
        }
        out
    }

    /// Marker label: the joint's name (`index_pip`, `thumb_cmc`), `<finger>_tip`, `wrist`, `elbow`.
    pub fn label(self) -> String {
        match self {
            Site::Wrist => "wrist".to_owned(),
            Site::Elbow => "elbow".to_owned(),
            Site::Digit(f, k) => match f.joints().get(k) {
                Some(j) => j.name(),
                None => format!("{}_tip", f.name()),
            },
        }
    }

    fn description(self) -> String {
        match self {
            Site::Wrist => "wrist joint centre (origin)".to_owned(),
            Site::Elbow => "elbow, end of the forearm segment".to_owned(),
            Site::Digit(f, 3) => format!("{} fingertip", f.name()),
            Site::Digit(..) => "joint centre".to_owned(),
        }
    }

    /// World position in a posed hand, m.
    pub fn position_m(self, p: &HandPositions) -> DVec3 {
        match self {
            Site::Wrist => p.wrist_m,
            Site::Elbow => p.elbow_m,
            Site::Digit(f, k) => p.digit_points_m[f.index()][k.min(3)],
        }
    }

    /// Whether the point's position follows from measured segments only, given which segments are
    /// measured (`HandReconstruction::measured`; the hand itself is measured whenever it is posed).
    pub fn is_measured(self, measured: &PerSegment<bool>) -> bool {
        match self {
            Site::Wrist => true,
            Site::Elbow => measured[Segment::Forearm],
            Site::Digit(f, k) => StripPosition::ALL
                .iter()
                .take(k)
                .all(|p| measured[Segment::Digit(f, *p)]),
        }
    }
}

/// A group description as c3dio 0.8 must be given it to write a standard group record: its writer
/// omits the record's description-length byte (it writes the offset word, then the description), so
/// the description's first character has to be that length.
fn group_description(text: &str) -> String {
    let text: String = text.chars().filter(char::is_ascii).take(127).collect();
    let mut out = String::with_capacity(text.len() + 1);
    // At most 127 ASCII characters: the length is one ASCII (single-byte) character.
    out.push(char::from(text.len() as u8));
    out.push_str(&text);
    out
}

fn write_error(path: &Path, e: C3dWriteError) -> ExportError {
    match e {
        C3dWriteError::WriteError(_, e)
        | C3dWriteError::WriteHeaderError(e)
        | C3dWriteError::WriteParametersError(e)
        | C3dWriteError::WriteDataError(e) => ExportError::io(path, e),
        other => ExportError::format(path, format!("C3D writer refused the data: {other:?}")),
    }
}

pub fn write_c3d(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let s = &input.series;
    let n = checked_frames(s, path)?;
    let sites = Site::all();
    let scale = point_scale(s, &sites, path)?;
    let mut c3d = c3d_with_groups();
    let rate = s.rate_hz as f32;
    fill_points(&mut c3d, s, &sites, scale);
    let params = &mut c3d.parameters;
    params.insert("POINT", "RATE", Parameter::float(rate));
    params.insert("POINT", "SCALE", Parameter::float(scale));
    // Written by `standard_parameter_section` once the data's first block is known.
    params.insert("POINT", "DATA_START", Parameter::integer(0));
    if n > HEADER_MAX_FRAMES {
        long_trial_parameters(params, n, path)?;
    }
    super::create_parent_dir(path)?;
    c3d.write_path(path.to_owned())
        .map_err(|e| write_error(path, e))?;
    drop(c3d);
    let bytes = std::fs::read(path).map_err(|e| ExportError::io(path, e))?;
    let fixed = standard_parameter_section(&bytes).map_err(|m| ExportError::format(path, m))?;
    std::fs::write(path, fixed).map_err(|e| ExportError::io(path, e))
}

/// The series' frame count, once the series, the file name and the count suit a C3D file.
fn checked_frames(s: &AngleSeries, path: &Path) -> Result<usize, ExportError> {
    check_series(s, path)?;
    // The writer insists on the extension (and would panic without one).
    if !path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("c3d"))
    {
        return Err(ExportError::format(
            path,
            "a C3D file name must end in .c3d",
        ));
    }
    let n = s.t_s.len();
    if (n as f32) as usize != n {
        return Err(ExportError::format(
            path,
            format!("{n} frames are more than a C3D file can count"),
        ));
    }
    Ok(n)
}

/// The sites' positions in frame `k` in mm, `None` where invalid. Reconstructed when needed: once
/// for the scale, once for the rows (a whole session's points would double the memory the
/// writer's grid needs).
fn frame_points(s: &AngleSeries, sites: &[Site], k: usize) -> Vec<Option<[f64; 3]>> {
    let pose = reconstruction(s, k);
    sites
        .iter()
        .map(|site| {
            pose.as_ref().and_then(|pose| {
                site.is_measured(&pose.measured).then(|| {
                    let p = site.position_m(&pose.positions) * 1000.0;
                    [p.x, p.y, p.z]
                })
            })
        })
        .collect()
}

/// POINT:SCALE: the largest coordinate (1 mm at least) spread over the integer range.
fn point_scale(s: &AngleSeries, sites: &[Site], path: &Path) -> Result<f32, ExportError> {
    let mut max_abs_mm = 0.0f64;
    for k in 0..s.t_s.len() {
        for p in frame_points(s, sites, k).into_iter().flatten() {
            max_abs_mm = p.iter().fold(max_abs_mm, |m, v| m.max(v.abs()));
        }
    }
    if !max_abs_mm.is_finite() {
        return Err(ExportError::format(
            path,
            "a reconstructed point is not finite",
        ));
    }
    Ok((max_abs_mm.max(1.0) / INTEGER_RANGE) as f32)
}

/// An empty C3D with the groups c3dio writes and expects, and this software as its manufacturer.
fn c3d_with_groups() -> C3d {
    let mut c3d = C3d::new();
    for (group, description) in [
        ("POINT", "3D point data"),
        ("ANALOG", "analog data (none)"),
        ("EVENT", "events (none)"),
        ("FORCE_PLATFORM", "force platforms (none)"),
        ("MANUFACTURER", "software that wrote the file"),
        ("TRIAL", "trial frame range"),
    ] {
        c3d.parameters
            .insert_group(group, group_description(description));
    }
    c3d.manufacturer.company = Some("handmocap".to_owned());
    c3d.manufacturer.software = Some(format!("handmocap {}", env!("CARGO_PKG_VERSION")));
    c3d
}

/// The POINT group's settings and one row of points per frame.
fn fill_points(c3d: &mut C3d, s: &AngleSeries, sites: &[Site], scale: f32) {
    let n = s.t_s.len();
    let p = &mut c3d.points;
    p.format = DataFormat::Integer;
    p.scale_factor = scale;
    p.frame_rate = s.rate_hz as f32;
    p.units = ['m', 'm', ' ', ' '];
    p.x_screen = Some(['+', 'X']);
    p.y_screen = Some(['+', 'Z']);
    p.labels = sites.iter().map(|s| s.label()).collect();
    p.descriptions = sites.iter().map(|s| s.description()).collect();
    p.first_frame = 1;
    p.last_frame = u16::try_from(n.min(HEADER_MAX_FRAMES)).unwrap_or(u16::MAX);
    for k in 0..n {
        // c3dio's integer writer sets the sign bit of the residual word for residuals <= 0, so a
        // valid point gets the smallest positive residual (one POINT:SCALE unit).
        let row: Vec<MarkerPoint> = frame_points(s, sites, k)
            .iter()
            .map(|point| match point {
                Some(xyz) => MarkerPoint {
                    point: xyz.map(|v| v as f32),
                    residual: scale,
                    cameras: [false; 7],
                },
                None => MarkerPoint {
                    point: [0.0; 3],
                    residual: -scale,
                    cameras: [false; 7],
                },
            })
            .collect();
        // Every row has one point per site (never empty), as the grid requires.
        p.push_row(row);
    }
}

/// Longer trials than the header counts: the frame count as a float and the 32-bit trial range
/// (low word first).
fn long_trial_parameters(
    params: &mut c3dio::Parameters,
    n: usize,
    path: &Path,
) -> Result<(), ExportError> {
    params.insert("POINT", "LONG_FRAMES", Parameter::float(n as f32));
    let words = |v: u32| [(v & 0xFFFF) as u16 as i16, (v >> 16) as u16 as i16];
    let last = u32::try_from(n).unwrap_or(u32::MAX);
    for (name, v) in [("ACTUAL_START_FIELD", 1), ("ACTUAL_END_FIELD", last)] {
        let param = Parameter::integers(words(v).to_vec()).map_err(|e| write_error(path, e))?;
        params.insert("TRIAL", name, param);
    }
    Ok(())
}

/// One record of a C3D parameter section (Intel byte order, as c3dio writes): a group when
/// `group_id < 0`, else a parameter of group `group_id`.
struct Record {
    /// Name length byte as written (negative = locked).
    name_len: u8,
    group_id: i8,
    name: Vec<u8>,
    /// Everything after the offset word: a group's description (length byte and text), or a
    /// parameter's type, dimensions, data and description.
    body: Vec<u8>,
}

/// Length of a record body starting at `at`, parsed as the C3D documentation defines it.
fn body_len(bytes: &[u8], at: usize, is_group: bool) -> Option<usize> {
    let byte = |i: usize| bytes.get(at + i).copied().map(usize::from);
    let len = if is_group {
        1 + byte(0)?
    } else {
        let element = usize::from(bytes.get(at)?.cast_signed().unsigned_abs());
        let dims = byte(1)?;
        let mut count = 1usize;
        for d in 0..dims {
            count = count.checked_mul(byte(2 + d)?)?;
        }
        let desc_at = 2 + dims + element.checked_mul(count)?;
        desc_at + 1 + byte(desc_at)?
    };
    (at + len <= bytes.len()).then_some(len)
}

/// Every record of the parameter section in `bytes[start..end]`, read record by record (a zero name
/// length or a zero offset ends the section).
fn records(bytes: &[u8], start: usize, end: usize) -> Result<Vec<Record>, String> {
    let section = bytes
        .get(..end)
        .ok_or("parameter section runs past the file")?;
    let mut out = Vec::new();
    let mut at = start;
    while at + 2 <= end {
        let name_len = section[at];
        let n = usize::from(name_len.cast_signed().unsigned_abs());
        if n == 0 {
            break;
        }
        let group_id = section[at + 1].cast_signed();
        let offset_at = at + 2 + n;
        let bad = || format!("parameter record at byte {at} is malformed");
        let word = section.get(offset_at..offset_at + 2).ok_or_else(bad)?;
        let offset = usize::from(u16::from_le_bytes([word[0], word[1]]));
        let len = body_len(section, offset_at + 2, group_id < 0).ok_or_else(bad)?;
        out.push(Record {
            name_len,
            group_id,
            name: section[at + 2..offset_at].to_ascii_uppercase(),
            body: section[offset_at + 2..offset_at + 2 + len].to_vec(),
        });
        if offset == 0 {
            break;
        }
        if offset != 2 + len {
            return Err(bad());
        }
        at = offset_at + offset;
    }
    Ok(out)
}

/// Appends one record pointing at the next (the offset word counts from its own first byte); returns
/// the position of its offset word.
fn push_record(
    section: &mut Vec<u8>,
    name_len: u8,
    id: i8,
    name: &[u8],
    body: &[u8],
) -> Result<usize, String> {
    section.push(name_len);
    section.push(id.to_le_bytes()[0]);
    section.extend_from_slice(name);
    let at = section.len();
    let offset =
        u16::try_from(2 + body.len()).map_err(|_| "parameter record too long".to_owned())?;
    section.extend_from_slice(&offset.to_le_bytes());
    section.extend_from_slice(body);
    Ok(at)
}

/// The order groups are written in; any others follow by name.
const GROUP_ORDER: [&[u8]; 6] = [
    b"POINT",
    b"ANALOG",
    b"TRIAL",
    b"EVENT",
    b"FORCE_PLATFORM",
    b"MANUFACTURER",
];

/// Rewrites the parameter section c3dio wrote into a standard and reproducible one:
/// - groups and parameters in a fixed order (c3dio writes them in `HashMap` order, so two exports of
///   one session would differ byte for byte), group numbers following that order;
/// - POINT:FRAMES as the 16-bit integer the C3D documentation defines (c3dio writes a float, which
///   strict readers such as ezc3d, and OpenSim through it, refuse; a frame count above 65535 is
///   carried by POINT:LONG_FRAMES and the TRIAL fields), its value clamped to 65535;
/// - POINT:DATA_START set to the data's first block.
///
/// The section keeps its size (the records shrink by two bytes, the zero padding grows).
fn standard_parameter_section(bytes: &[u8]) -> Result<Vec<u8>, String> {
    let short = || "file is shorter than its header says".to_owned();
    let param_block = *bytes.first().ok_or_else(short)?;
    let param_start = 512 * usize::from(param_block.saturating_sub(1));
    let data_block = u16::from_le_bytes([
        *bytes.get(16).ok_or_else(short)?,
        *bytes.get(17).ok_or_else(short)?,
    ]);
    let data_start = 512 * usize::from(data_block.saturating_sub(1));
    if data_start > bytes.len() || param_start + 4 > data_start {
        return Err(short());
    }
    let recs = records(bytes, param_start + 4, data_start)?;
    let mut groups: Vec<&Record> = recs.iter().filter(|r| r.group_id < 0).collect();
    let rank = |name: &[u8]| {
        GROUP_ORDER
            .iter()
            .position(|g| *g == name)
            .unwrap_or(usize::MAX)
    };
    groups.sort_by(|a, b| (rank(&a.name), &a.name).cmp(&(rank(&b.name), &b.name)));
    let point_old_id = groups
        .iter()
        .find(|g| g.name == b"POINT")
        .map(|g| -g.group_id)
        .ok_or("no POINT group in the parameter section")?;

    let mut section: Vec<u8> = Vec::with_capacity(data_start - param_start);
    section.extend_from_slice(&bytes[param_start..param_start + 4]);
    // The section header: 1 and 0x50 as the C3D documentation gives them (c3dio writes zeros), the
    // number of parameter blocks, the processor type.
    section[0] = 1;
    section[1] = 0x50;
    section[2] = u8::try_from(data_block.saturating_sub(u16::from(param_block)))
        .map_err(|_| "parameter section is longer than 255 blocks".to_owned())?;
    let mut last_offset_at = None;
    for (new_id, g) in (1i8..).zip(&groups) {
        last_offset_at = Some(push_record(
            &mut section,
            g.name_len,
            -new_id,
            &g.name,
            &g.body,
        )?);
        let mut params: Vec<&Record> = recs.iter().filter(|r| r.group_id == -g.group_id).collect();
        params.sort_by(|a, b| a.name.cmp(&b.name));
        for p in params {
            let mut body = p.body.clone();
            if -g.group_id == point_old_id {
                match (p.name.as_slice(), &body[..]) {
                    (b"FRAMES", &[4, 1, 1, a, b, c, d, ..]) => {
                        let count = f32::from_le_bytes([a, b, c, d]);
                        let word = if count.is_finite() && (0.0..65535.0).contains(&count) {
                            count as u16
                        } else {
                            u16::MAX
                        };
                        let mut new = vec![2, 1, 1];
                        new.extend_from_slice(&word.to_le_bytes());
                        new.extend_from_slice(&body[7..]);
                        body = new;
                    }
                    (b"DATA_START", &[2, 1, 1, _, _, ..]) => {
                        body.splice(3..5, data_block.to_le_bytes());
                    }
                    _ => {}
                }
            }
            last_offset_at = Some(push_record(
                &mut section,
                p.name_len,
                new_id,
                &p.name,
                &body,
            )?);
        }
    }
    // The last record's zero offset ends the section.
    if let Some(at) = last_offset_at {
        section[at..at + 2].copy_from_slice(&[0, 0]);
    }
    if param_start + section.len() > data_start {
        return Err("rewritten parameter section does not fit its blocks".to_owned());
    }
    section.resize(data_start - param_start, 0);
    let mut out = Vec::with_capacity(bytes.len());
    out.extend_from_slice(&bytes[..param_start]);
    out.extend_from_slice(&section);
    out.extend_from_slice(&bytes[data_start..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::test_support::input;

    #[test]
    fn markers_read_back_at_their_reconstructed_positions_and_unmeasured_ones_are_invalid() {
        let mut inp = input(40, 100.0);
        let ring_mid = Segment::Digit(Finger::Ring, StripPosition::Middle);
        for (row, a) in inp
            .series
            .world_from_segment
            .iter_mut()
            .zip(&mut inp.series.angles)
        {
            row[ring_mid] = None;
            a.rad[handmocap_core::anatomy::Joint::Pip(Finger::Ring)] = None;
            a.rad[handmocap_core::anatomy::Joint::Dip(Finger::Ring)] = None;
        }
        // At instant 7 the base unit has no orientation: nothing can be placed.
        inp.series.world_from_segment[7][Segment::Hand] = None;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.c3d");
        write_c3d(&inp, &path).unwrap();
        let c = C3d::load_path(path.clone()).unwrap();
        assert_eq!(c.points.labels.len(), 22);
        assert_eq!(c.points.rows(), 40);
        assert_eq!(c.points.frame_rate, 100.0);
        let mut worst = 0.0f64;
        for k in 0..40 {
            let Some(pose) = reconstruction(&inp.series, k) else {
                assert_eq!(k, 7);
                assert!((0..22).all(|m| c.points[k][m].residual < 0.0));
                continue;
            };
            for (m, site) in Site::all().into_iter().enumerate() {
                let got = c.points[k][m];
                let invalid = matches!(site, Site::Digit(Finger::Ring, 2 | 3));
                assert_eq!(got.residual < 0.0, invalid, "{} frame {k}", site.label());
                if !invalid {
                    let want = site.position_m(&pose.positions) * 1000.0;
                    let d = DVec3::new(got[0].into(), got[1].into(), got[2].into()) - want;
                    worst = worst.max(d.length());
                }
            }
        }
        assert!(worst < 0.02, "worst marker error {worst} mm");
        assert!(C3d::load_path(path).is_ok());
        let err = write_c3d(&inp, &dir.path().join("m"))
            .unwrap_err()
            .to_string();
        assert!(err.contains(".c3d"), "{err}");
    }

    /// A parsed parameter: group id, name, type, dimensions, data bytes.
    type StrictParameter = (i8, String, i8, Vec<u8>, Vec<u8>);

    /// Parses the parameter section as the C3D documentation defines it, the way strict readers do:
    /// every record must end exactly where its offset word says the next one starts. Returns
    /// (group id, name, type, dimensions, data bytes) of every parameter.
    fn strict_parameters(bytes: &[u8]) -> Vec<StrictParameter> {
        let mut at = 512 * (usize::from(bytes[0]) - 1) + 4;
        let mut params = Vec::new();
        loop {
            let name_len = usize::from(bytes[at].cast_signed().unsigned_abs());
            if name_len == 0 {
                break;
            }
            let id = bytes[at + 1].cast_signed();
            let name = String::from_utf8(bytes[at + 2..at + 2 + name_len].to_vec()).unwrap();
            let offset_at = at + 2 + name_len;
            let offset = usize::from(u16::from_le_bytes([bytes[offset_at], bytes[offset_at + 1]]));
            let mut pos = offset_at + 2;
            if id > 0 {
                let ty = bytes[pos].cast_signed();
                let nd = usize::from(bytes[pos + 1]);
                let dims = bytes[pos + 2..pos + 2 + nd].to_vec();
                pos += 2 + nd;
                let len = usize::from(ty.unsigned_abs())
                    * dims.iter().map(|d| usize::from(*d)).product::<usize>();
                params.push((id, name.clone(), ty, dims, bytes[pos..pos + len].to_vec()));
                pos += len;
            }
            pos += 1 + usize::from(bytes[pos]);
            if offset == 0 {
                break;
            }
            assert_eq!(
                pos,
                offset_at + offset,
                "record {name} (group {id}) is malformed"
            );
            at = pos;
        }
        params
    }

    #[test]
    fn the_parameter_section_is_standard_with_an_integer_frame_count() {
        let inp = input(321, 60.0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.c3d");
        write_c3d(&inp, &path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let params = strict_parameters(&bytes);
        let get = |name: &str| {
            let found: Vec<_> = params.iter().filter(|p| p.1 == name).collect();
            found
        };
        let frames = get("FRAMES");
        assert_eq!(frames.len(), 1);
        assert_eq!(
            (frames[0].2, frames[0].4.as_slice()),
            (2, &321u16.to_le_bytes()[..])
        );
        let rates: Vec<f32> = get("RATE")
            .iter()
            .filter(|p| p.2 == 4)
            .map(|p| f32::from_le_bytes([p.4[0], p.4[1], p.4[2], p.4[3]]))
            .collect();
        assert!(rates.contains(&60.0), "{rates:?}");
        let units = get("UNITS");
        assert!(units.iter().any(|p| p.4.starts_with(b"mm")));
        let data_start = get("DATA_START");
        assert_eq!(data_start.len(), 1);
        assert_eq!(&data_start[0].4[..], &bytes[16..18]);
        // c3dio still reads it, with the frame count from the integer.
        let c = C3d::load_path(path.clone()).unwrap();
        assert_eq!(c.points.rows(), 321);
        // The same input gives the same bytes (c3dio alone orders groups by hash).
        for k in 0..4 {
            let again = dir.path().join(format!("p{k}.c3d"));
            write_c3d(&inp, &again).unwrap();
            assert!(
                std::fs::read(&again).unwrap() == bytes,
                "export {k} differs"
            );
        }
    }

    #[test]
    fn a_trial_longer_than_the_header_can_count_keeps_every_frame() {
        let n = HEADER_MAX_FRAMES + 300;
        let inp = input(n, 100.0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("long.c3d");
        write_c3d(&inp, &path).unwrap();
        let c = C3d::load_path(path).unwrap();
        assert_eq!(c.points.rows(), n);
        let last = reconstruction(&inp.series, n - 1).unwrap();
        let want = Site::Digit(Finger::Index, 3).position_m(&last.positions) * 1000.0;
        let got = c.points[n - 1][2 + 4 * Finger::Index.index() + 3];
        let d = DVec3::new(got[0].into(), got[1].into(), got[2].into()) - want;
        assert!(d.length() < 0.02, "{d}");
    }
}
