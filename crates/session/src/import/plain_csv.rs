//! The plain CSV layout (docs/IMPORT.md), for IMUs that write neither BIDS nor our format: one
//! file per recording, its first column the time (`time [s]` or `time [ms]`), then per sensor its
//! columns `<sensor>_<acc|gyr|mag>_<x|y|z> [unit]`; an empty cell is no sample of that sensor at
//! that row (sensors may run at different rates and start at different times). A JSON sidecar
//! beside it (same name, `.json`) may give `side`, `hand_length_mm`, `hand_breadth_mm`,
//! `pseudonym`, `task`, `recorded_utc`, `events` (`[{"t_s", "label"}]`) and per sensor its
//! `segment`, `sensor_x` and `sensor_z`; `--map` does the same for the sensors.

use std::collections::BTreeMap;
use std::path::Path;

use super::map::{MapEntry, segment_named, to_strip_axes};
use super::recording::{Recording, Samples, SensorTrack, push_sensor};
use super::units::{Quantity, factor};
use super::{ImportError, ImportOptions};
use handmocap_core::anatomy::Side;

/// The sidecar.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Sidecar {
    side: Option<Side>,
    hand_length_mm: Option<f64>,
    hand_breadth_mm: Option<f64>,
    pseudonym: Option<String>,
    task: Option<String>,
    recorded_utc: Option<String>,
    #[serde(default)]
    events: Vec<SidecarEvent>,
    #[serde(default)]
    sensors: BTreeMap<String, SidecarSensor>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SidecarEvent {
    t_s: f64,
    label: String,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SidecarSensor {
    segment: Option<String>,
    sensor_x: Option<String>,
    sensor_z: Option<String>,
}

/// What a header column holds.
struct Column {
    sensor: String,
    kind: usize,
    axis: usize,
    factor: f64,
}

/// Reads one CSV recording (and its sidecar, if any).
pub fn read(
    path: &Path,
    map: &[MapEntry],
    options: &ImportOptions,
) -> Result<Recording, ImportError> {
    let file = path.display().to_string();
    let sidecar_path = path.with_extension("json");
    let sidecar = read_sidecar(&sidecar_path)?;
    let parts = read_rows(path)?;
    let side = options.side.or(sidecar.side).unwrap_or(Side::Right);
    let mut sensors: Vec<SensorTrack> = Vec::new();
    for (name, p) in parts {
        let track = track(name, p, map, &sidecar, &sidecar_path, side, &file)?;
        push_sensor(&mut sensors, track, &file)?;
    }
    let mut files = vec![path.to_owned()];
    if sidecar_path.is_file() {
        files.push(sidecar_path);
    }
    Ok(Recording {
        format: "csv",
        name: path
            .file_stem()
            .map_or_else(|| file.clone(), |s| s.to_string_lossy().into_owned()),
        sensors,
        events: sidecar
            .events
            .into_iter()
            .map(|e| (e.t_s, e.label))
            .collect(),
        side,
        hand_length_mm: options.hand_length_mm.or(sidecar.hand_length_mm),
        hand_breadth_mm: options.hand_breadth_mm.or(sidecar.hand_breadth_mm),
        pseudonym: sidecar.pseudonym,
        task: sidecar.task,
        recorded_utc: sidecar.recorded_utc,
        files,
    })
}

/// The sidecar beside the CSV, or an empty one.
fn read_sidecar(path: &Path) -> Result<Sidecar, ImportError> {
    if !path.is_file() {
        return Ok(Sidecar::default());
    }
    let text = std::fs::read_to_string(path).map_err(|cause| ImportError::Read {
        path: path.display().to_string(),
        cause,
    })?;
    serde_json::from_str(&text).map_err(|e| ImportError::Layout {
        path: path.display().to_string(),
        what: format!("is not a sidecar of the plain layout: {e} (docs/IMPORT.md)"),
    })
}

/// Every sensor's samples, by sensor name.
fn read_rows(path: &Path) -> Result<BTreeMap<String, Samples>, ImportError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|cause| ImportError::Read {
        path: file.clone(),
        cause,
    })?;
    let mut reader = csv::ReaderBuilder::new()
        .flexible(false)
        .from_reader(bytes.as_slice());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| column_error(&file, 1, "", e.to_string()))?
        .iter()
        .map(|h| h.trim().to_owned())
        .collect();
    let (time_factor, columns) = layout(&header, &file)?;
    let mut parts: BTreeMap<String, Samples> = BTreeMap::new();
    for c in &columns {
        parts.entry(c.sensor.clone()).or_default().has_mag |= c.kind == 2;
    }
    let mut last: Option<f64> = None;
    for (k, record) in reader.records().enumerate() {
        let line = k + 2;
        let record = record.map_err(|e| match e.kind() {
            csv::ErrorKind::UnequalLengths {
                expected_len, len, ..
            } => column_error(
                &file,
                line,
                "",
                format!("{len} fields where the header has {expected_len}"),
            ),
            _ => column_error(&file, line, "", e.to_string()),
        })?;
        let cell = |c: usize| record.get(c).map(str::trim).unwrap_or("");
        let t = cell(0)
            .parse::<f64>()
            .ok()
            .filter(|t| t.is_finite())
            .ok_or_else(|| {
                column_error(
                    &file,
                    line,
                    &header[0],
                    format!("`{}` is not a time", cell(0)),
                )
            })?
            * time_factor;
        if let Some(l) = last
            && t <= l
        {
            return Err(column_error(
                &file,
                line,
                &header[0],
                format!("time {t} s does not follow {l} s: times must increase row by row"),
            ));
        }
        last = Some(t);
        let mut row: BTreeMap<&str, [[Option<f64>; 3]; 3]> = BTreeMap::new();
        for (k, c) in columns.iter().enumerate() {
            let text = cell(k + 1);
            if text.is_empty() || text == "n/a" {
                continue;
            }
            let v = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    column_error(
                        &file,
                        line,
                        &header[k + 1],
                        format!("`{text}` is not a number"),
                    )
                })?;
            row.entry(c.sensor.as_str()).or_default()[c.kind][c.axis] = Some(v * c.factor);
        }
        for (sensor, v) in row {
            if let Some(p) = parts.get_mut(sensor) {
                p.push(t, v);
            }
        }
    }
    Ok(parts)
}

/// One sensor's track: its segment and axes from the map, the sidecar or its own name.
fn track(
    name: String,
    p: Samples,
    map: &[MapEntry],
    sidecar: &Sidecar,
    sidecar_path: &Path,
    side: Side,
    file: &str,
) -> Result<SensorTrack, ImportError> {
    let entry = map.iter().find(|e| e.tracked_point == name);
    let from_sidecar = sidecar.sensors.get(&name);
    let segment = match (entry, from_sidecar.and_then(|s| s.segment.as_deref())) {
        (Some(e), _) => Some(e.segment),
        (None, Some(seg)) => Some(segment_named(seg).ok_or_else(|| ImportError::Sensor {
            file: sidecar_path.display().to_string(),
            tracked_point: name.clone(),
            what: format!(
                "is put on `{seg}`, which is not a segment of this project (docs/IMPORT.md lists them)"
            ),
        })?),
        (None, None) => segment_named(&name),
    }
    .ok_or_else(|| ImportError::Sensor {
        file: file.to_owned(),
        tracked_point: name.clone(),
        what: "is on no segment: name it by its segment, or give the segment in the sidecar \
               or a --map TSV (docs/IMPORT.md)"
            .to_owned(),
    })?;
    let word = |from_map: Option<&String>, from_side: Option<&String>, default: &str| {
        from_map
            .or(from_side)
            .cloned()
            .unwrap_or_else(|| default.to_owned())
    };
    let x = word(
        entry.map(|e| &e.sensor_x),
        from_sidecar.and_then(|s| s.sensor_x.as_ref()),
        "distal",
    );
    let z = word(
        entry.map(|e| &e.sensor_z),
        from_sidecar.and_then(|s| s.sensor_z.as_ref()),
        "dorsal",
    );
    let to_strip_axes = to_strip_axes(&x, &z, side, &name, file)?;
    if p.t_s.len() < 2 {
        return Err(ImportError::Sensor {
            file: file.to_owned(),
            tracked_point: name,
            what: "has fewer than two rows with all of acc_x..z and gyr_x..z".to_owned(),
        });
    }
    Ok(SensorTrack {
        tracked_point: name,
        segment,
        sensor_x: x,
        sensor_z: z,
        to_strip_axes,
        t_s: p.t_s,
        acc_m_s2: p.acc,
        gyr_rad_s: p.gyr,
        mag: p.has_mag.then_some((p.mag_t, p.mag)),
    })
}

fn column_error(file: &str, line: usize, column: &str, what: String) -> ImportError {
    ImportError::Column {
        file: file.to_owned(),
        line,
        column: column.to_owned(),
        what,
    }
}

/// The time column's factor to seconds and what every other column holds.
fn layout(header: &[String], file: &str) -> Result<(f64, Vec<Column>), ImportError> {
    let split = |h: &str| -> Option<(String, String)> {
        let (name, rest) = h.split_once('[')?;
        let unit = rest.strip_suffix(']')?;
        Some((name.trim().to_owned(), unit.trim().to_owned()))
    };
    let first = header.first().map(String::as_str).unwrap_or("");
    let time_factor = match split(first) {
        Some((n, u)) if n == "time" && u == "s" => 1.0,
        Some((n, u)) if n == "time" && u == "ms" => 1e-3,
        Some((n, u)) if n == "time" && u == "us" => 1e-6,
        _ => {
            return Err(column_error(
                file,
                1,
                first,
                "the first column must be the time, `time [s]` or `time [ms]`".to_owned(),
            ));
        }
    };
    let mut columns = Vec::new();
    for h in &header[1..] {
        let Some((name, unit)) = split(h) else {
            return Err(ImportError::Unit {
                file: file.to_owned(),
                channel: h.clone(),
                what: "has no unit: write it in the header, e.g. `index_proximal_gyr_x [deg/s]`"
                    .to_owned(),
            });
        };
        let parts: Vec<&str> = name.rsplitn(3, '_').collect();
        let (axis, kind, sensor) = match parts[..] {
            [a, k, s] => (a, k, s),
            _ => ("", "", ""),
        };
        let axis = ["x", "y", "z"].iter().position(|x| *x == axis);
        let kind = ["acc", "gyr", "mag"].iter().position(|x| *x == kind);
        let (Some(axis), Some(kind)) = (axis, kind) else {
            return Err(column_error(
                file,
                1,
                h,
                "is not `<sensor>_<acc|gyr|mag>_<x|y|z> [unit]`".to_owned(),
            ));
        };
        let q = [
            Quantity::Acceleration,
            Quantity::AngularRate,
            Quantity::MagneticField,
        ][kind];
        let factor = factor(q, &unit, file, h)?;
        if columns
            .iter()
            .any(|c: &Column| c.sensor == sensor && c.kind == kind && c.axis == axis)
        {
            return Err(column_error(file, 1, h, "appears twice".to_owned()));
        }
        columns.push(Column {
            sensor: sensor.to_owned(),
            kind,
            axis,
            factor,
        });
    }
    Ok((time_factor, columns))
}
