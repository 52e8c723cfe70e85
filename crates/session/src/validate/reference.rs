//! A reference's joint angles read from CSV in the layout of `handmocap export --format csv` and the
//! simulator's `truth.csv`: a `t_s` column (s, strictly increasing), then any of the
//! `<joint>_<flexion|adduction|rotation>_deg` columns; an empty cell is an instant the reference did
//! not measure. Other columns (e.g. truth.csv's quaternions) are named and left out.

use std::path::Path;

use handmocap_core::anatomy::{Joint, JointDof};

use super::ValidateError;

/// One joint angle of the reference over its instants, degrees (`None`: not measured).
#[derive(Clone, Debug, PartialEq)]
pub struct RefColumn {
    pub joint: Joint,
    pub dof: JointDof,
    pub values_deg: Vec<Option<f64>>,
}

/// A reference: its instants and the joint angles it has.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// The file it was read from, as given.
    pub source: String,
    pub t_s: Vec<f64>,
    pub columns: Vec<RefColumn>,
    /// Columns that are not joint angles, left out (quaternions and the export's heading confidence not listed).
    pub ignored: Vec<String>,
}

impl Reference {
    /// The column of one joint angle, if the reference has it.
    pub fn column(&self, joint: Joint, dof: JointDof) -> Option<&RefColumn> {
        self.columns
            .iter()
            .find(|c| c.joint == joint && c.dof == dof)
    }

    /// The angle at time `t` (reference time), linearly interpolated between the two instants
    /// around it; `None` outside the reference, where either neighbour is unmeasured, or across a
    /// gap longer than `max_gap_s`.
    pub fn at(&self, column: &RefColumn, t: f64, max_gap_s: f64) -> Option<f64> {
        let k = self.t_s.partition_point(|&x| x <= t);
        if k == 0 {
            return None;
        }
        let (t0, v0) = (self.t_s[k - 1], column.values_deg[k - 1]?);
        if t == t0 {
            return Some(v0);
        }
        let (t1, v1) = (*self.t_s.get(k)?, column.values_deg[k]?);
        if t1 - t0 > max_gap_s {
            return None;
        }
        Some(v0 + (v1 - v0) * (t - t0) / (t1 - t0))
    }

    /// The median interval between instants, s (the reference's sampling period).
    pub fn median_period_s(&self) -> f64 {
        let mut d: Vec<f64> = self.t_s.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return f64::INFINITY;
        }
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }
}

/// Reads a reference CSV (see the module doc).
pub fn read_csv(path: &Path) -> Result<Reference, ValidateError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|cause| ValidateError::Read {
        path: file.clone(),
        cause,
    })?;
    let at = Place { file: &file };
    let mut reader = csv::ReaderBuilder::new()
        .flexible(false)
        .from_reader(bytes.as_slice());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| at.bad(1, "", format!("the header cannot be read: {e}")))?
        .iter()
        .map(|h| h.trim().to_owned())
        .collect();
    let layout = Layout::of(&header, &at)?;
    let mut t_s = Vec::new();
    let mut values: Vec<Vec<Option<f64>>> = vec![Vec::new(); layout.angles.len()];
    for (row, record) in reader.records().enumerate() {
        let line = row as u64 + 2;
        let record = record.map_err(|e| match e.kind() {
            csv::ErrorKind::UnequalLengths {
                expected_len, len, ..
            } => at.bad(
                line,
                "",
                format!("{len} fields where the header has {expected_len}"),
            ),
            _ => at.bad(line, "", e.to_string()),
        })?;
        let t = layout.time(&record, line, t_s.last().copied(), &at)?;
        t_s.push(t);
        for (slot, &(k, j, d)) in values.iter_mut().zip(&layout.angles) {
            slot.push(angle_cell(
                record.get(k).map(str::trim).unwrap_or(""),
                line,
                &d.column(j),
                &at,
            )?);
        }
    }
    if t_s.len() < 2 {
        return Err(at.bad(1, "", "fewer than two rows of data".to_owned()));
    }
    let columns = layout
        .angles
        .into_iter()
        .zip(values)
        .map(|((_, joint, dof), values_deg)| RefColumn {
            joint,
            dof,
            values_deg,
        })
        .collect();
    Ok(Reference {
        source: file,
        t_s,
        columns,
        ignored: layout.ignored,
    })
}

/// The file errors are reported in.
struct Place<'a> {
    file: &'a str,
}

impl Place<'_> {
    fn bad(&self, line: u64, column: &str, what: String) -> ValidateError {
        ValidateError::Reference {
            path: self.file.to_owned(),
            line,
            column: column.to_owned(),
            what,
        }
    }
}

/// Which column holds what.
struct Layout {
    time: usize,
    angles: Vec<(usize, Joint, JointDof)>,
    ignored: Vec<String>,
}

impl Layout {
    fn of(header: &[String], at: &Place) -> Result<Layout, ValidateError> {
        let time = header.iter().position(|h| h == "t_s").ok_or_else(|| {
            at.bad(
                1,
                "t_s",
                "no `t_s` column: the reference needs its time in seconds in a column named t_s \
                 (the layout of `handmocap export --format csv`, docs/IMPORT.md)"
                    .to_owned(),
            )
        })?;
        let mut angles: Vec<(usize, Joint, JointDof)> = Vec::new();
        let mut ignored = Vec::new();
        for (k, name) in header.iter().enumerate() {
            if k == time {
                continue;
            }
            let found = Joint::all()
                .flat_map(|j| JointDof::ALL.map(|d| (j, d)))
                .find(|&(j, d)| d.column(j) == *name);
            match found {
                Some((j, d)) if angles.iter().any(|c| c.1 == j && c.2 == d) => {
                    return Err(at.bad(1, name, "the column appears twice".to_owned()));
                }
                Some((j, d)) => angles.push((k, j, d)),
                None if SILENTLY_LEFT_OUT.iter().any(|s| name.ends_with(s)) => {}
                None => ignored.push(name.clone()),
            }
        }
        if angles.is_empty() {
            return Err(at.bad(
                1,
                "",
                "no joint-angle column: expected columns such as index_pip_flexion_deg \
                 (<joint>_<flexion|adduction|rotation>_deg, docs/EXPORTS.md)"
                    .to_owned(),
            ));
        }
        Ok(Layout {
            time,
            angles,
            ignored,
        })
    }

    /// The row's time, which must follow `last`.
    fn time(
        &self,
        record: &csv::StringRecord,
        line: u64,
        last: Option<f64>,
        at: &Place,
    ) -> Result<f64, ValidateError> {
        let text = record.get(self.time).map(str::trim).unwrap_or("");
        let t: f64 = text
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| at.bad(line, "t_s", format!("`{text}` is not a time in seconds")))?;
        match last {
            Some(last) if t <= last => Err(at.bad(
                line,
                "t_s",
                format!(
                    "time {t} s does not follow {last} s: the times must increase from row to row"
                ),
            )),
            _ => Ok(t),
        }
    }
}

/// Column endings that are not angles and need no mention: quaternions (truth.csv) and the
/// export's heading confidence.
const SILENTLY_LEFT_OUT: [&str; 5] = ["_qw", "_qx", "_qy", "_qz", "_heading_sd_deg"];

/// One angle cell: empty, `n/a` or `nan` is not measured.
fn angle_cell(
    text: &str,
    line: u64,
    column: &str,
    at: &Place,
) -> Result<Option<f64>, ValidateError> {
    if text.is_empty() || text.eq_ignore_ascii_case("n/a") || text == "nan" {
        return Ok(None);
    }
    text.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .map(Some)
        .ok_or_else(|| at.bad(line, column, format!("`{text}` is not an angle in degrees")))
}

/// Reads a reference: a BIDS `_motion.tsv` with JNTANG channels, else a CSV.
pub fn read(path: &Path) -> Result<Reference, ValidateError> {
    if path.to_string_lossy().ends_with("_motion.tsv") {
        read_bids_jntang(path)
    } else {
        read_csv(path)
    }
}

/// A BIDS motion file's JNTANG channels as a reference: each channel's `tracked_point` a joint of
/// this project (`index_pip`), its `component` the angle (`z` flexion, `x` adduction, `y` rotation:
/// the axes of the z-x'-y'' decomposition, as `export-bids` writes them), its units `deg` or `rad`;
/// times from its LATENCY channel, else from the sidecar's `SamplingFrequency`.
pub fn read_bids_jntang(path: &Path) -> Result<Reference, ValidateError> {
    let file = path.display().to_string();
    let at = Place { file: &file };
    let stem = file.trim_end_matches("_motion.tsv");
    let channels_path = format!("{stem}_channels.tsv");
    let layout = JntangLayout::read(&channels_path, &at)?;
    let rate = std::fs::read_to_string(format!("{stem}_motion.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|j| {
            j.get("SamplingFrequency")
                .and_then(serde_json::Value::as_f64)
        })
        .filter(|r| r.is_finite() && *r > 0.0);
    if layout.latency.is_none() && rate.is_none() {
        return Err(at.bad(
            1,
            "",
            "neither a LATENCY channel nor a SamplingFrequency in its _motion.json says when each \
             row was sampled"
                .to_owned(),
        ));
    }
    let text = std::fs::read_to_string(path).map_err(|cause| ValidateError::Read {
        path: file.clone(),
        cause,
    })?;
    let mut t_s: Vec<f64> = Vec::new();
    let mut values: Vec<Vec<Option<f64>>> = vec![Vec::new(); layout.angles.len()];
    for (k, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let cells: Vec<&str> = line.split('\t').map(str::trim).collect();
        let n = k as u64 + 1;
        if cells.len() != layout.channels {
            return Err(at.bad(
                n,
                "",
                format!(
                    "{} values where {channels_path} names {} channels",
                    cells.len(),
                    layout.channels
                ),
            ));
        }
        let t = match layout.latency {
            Some(c) => cells[c]
                .parse::<f64>()
                .ok()
                .filter(|t| t.is_finite())
                .ok_or_else(|| {
                    at.bad(
                        n,
                        "latency",
                        format!("`{}` is not a time in seconds", cells[c]),
                    )
                })?,
            None => k as f64 / rate.unwrap_or(1.0),
        };
        if let Some(&last) = t_s.last()
            && t <= last
        {
            return Err(at.bad(n, "latency", format!("time {t} s does not follow {last} s")));
        }
        t_s.push(t);
        for (slot, &(c, j, d, s)) in values.iter_mut().zip(&layout.angles) {
            slot.push(angle_cell(cells[c], n, &d.column(j), &at)?.map(|v| v * s));
        }
    }
    if t_s.len() < 2 {
        return Err(at.bad(1, "", "fewer than two rows of data".to_owned()));
    }
    Ok(Reference {
        source: file.clone(),
        t_s,
        columns: layout
            .angles
            .into_iter()
            .zip(values)
            .map(|((_, joint, dof, _), values_deg)| RefColumn {
                joint,
                dof,
                values_deg,
            })
            .collect(),
        ignored: layout.ignored,
    })
}

/// Which channels of a BIDS motion file are joint angles: (column, joint, angle, factor to °).
struct JntangLayout {
    channels: usize,
    latency: Option<usize>,
    angles: Vec<(usize, Joint, JointDof, f64)>,
    ignored: Vec<String>,
}

impl JntangLayout {
    fn read(channels_path: &str, at: &Place) -> Result<JntangLayout, ValidateError> {
        let text = std::fs::read_to_string(channels_path).map_err(|cause| ValidateError::Read {
            path: channels_path.to_owned(),
            cause,
        })?;
        let (header, channels) = crate::tsv::parse(&text);
        let col = |name: &str| header.iter().position(|h| h == name);
        let (Some(kind), Some(comp), Some(point), Some(units)) = (
            col("type"),
            col("component"),
            col("tracked_point"),
            col("units"),
        ) else {
            return Err(ValidateError::Reference {
                path: channels_path.to_owned(),
                line: 1,
                column: String::new(),
                what: "needs the columns type, component, tracked_point and units".to_owned(),
            });
        };
        let cell = |row: &Vec<String>, k: usize| row.get(k).cloned().unwrap_or_default();
        let mut angles = Vec::new();
        let mut ignored = Vec::new();
        for (k, row) in channels.iter().enumerate() {
            if cell(row, kind) != "JNTANG" {
                continue;
            }
            let joint = Joint::all().find(|j| j.name() == cell(row, point));
            let dof = match cell(row, comp).as_str() {
                "z" => Some(JointDof::Flexion),
                "x" => Some(JointDof::Adduction),
                "y" => Some(JointDof::Rotation),
                _ => None,
            };
            let scale = match cell(row, units).as_str() {
                "deg" | "degree" | "degrees" => Some(1.0),
                "rad" => Some(180.0 / std::f64::consts::PI),
                _ => None,
            };
            match (joint, dof, scale) {
                (Some(j), Some(d), Some(s)) => angles.push((k, j, d, s)),
                _ => ignored.push(format!("{} {}", cell(row, point), cell(row, comp))),
            }
        }
        if angles.is_empty() {
            return Err(at.bad(
                1,
                "",
                format!(
                    "{channels_path} names no JNTANG channel of a joint of this project \
                     (tracked_point such as index_pip, component z, x or y, units deg or rad)"
                ),
            ));
        }
        Ok(JntangLayout {
            channels: channels.len(),
            latency: channels.iter().position(|r| cell(r, kind) == "LATENCY"),
            angles,
            ignored,
        })
    }
}
