//! BIDS-motion (BIDS ≥ 1.9) in: every `_motion.tsv` under the path given (a dataset, a subject,
//! a session, or one file), its `_channels.tsv` (name, component, type, tracked_point, units) and
//! `_motion.json` (`SamplingFrequency`); a LATENCY channel gives each row's time where sampling is
//! irregular. Motion files that differ only in `tracksys` are one recording; a tracked point with
//! ACCEL and GYRO channels is a sensor (MAGN where it has one); other channel types (an optical
//! system's POS, JNTANG, ORNT) are left out. `participants.tsv` gives the side (`hand_tested`) and
//! hand size (`hand_length_mm`, `hand_breadth_mm`), `_events.tsv` the markers, `_scans.tsv` the
//! time of recording.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glam::DVec3;

use super::map::{MapEntry, segment_named, to_strip_axes};
use super::recording::{Recording, Samples, SensorTrack, push_sensor};
use super::units::{Quantity, factor};
use super::{ImportError, ImportOptions};
use handmocap_core::anatomy::Side;

const MOTION: &str = "_motion.tsv";

/// Every recording at `path`.
pub fn read(
    path: &Path,
    map: &[MapEntry],
    options: &ImportOptions,
) -> Result<Vec<Recording>, ImportError> {
    let shown = path.display().to_string();
    let mut motion_files = Vec::new();
    if path.is_file() {
        if !path.to_string_lossy().ends_with(MOTION) {
            return Err(ImportError::Layout {
                path: shown,
                what: "is neither a BIDS _motion.tsv nor a .csv of the plain layout \
                       (docs/IMPORT.md)"
                    .to_owned(),
            });
        }
        motion_files.push(path.to_owned());
    } else if path.is_dir() {
        find_motion_files(path, &mut motion_files)?;
    } else {
        return Err(ImportError::Read {
            path: shown,
            cause: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    motion_files.sort();
    // Motion files of one recording differ only in their tracking system.
    let mut groups: BTreeMap<String, Vec<PathBuf>> = BTreeMap::new();
    for f in motion_files {
        groups.entry(group_key(&f)).or_default().push(f);
    }
    let root = dataset_root(path);
    let mut out = Vec::new();
    for (key, files) in groups {
        if let Some(rec) = read_group(&key, &files, root.as_deref(), map, options)? {
            out.push(rec);
        }
    }
    Ok(out)
}

fn find_motion_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), ImportError> {
    let entries = std::fs::read_dir(dir).map_err(|cause| ImportError::Read {
        path: dir.display().to_string(),
        cause,
    })?;
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name == "derivatives" || name == "sourcedata" {
            continue;
        }
        if p.is_dir() {
            find_motion_files(&p, out)?;
        } else if name.ends_with(MOTION) {
            out.push(p);
        }
    }
    Ok(())
}

/// The motion file's path without its `_tracksys-…` entity and suffix.
fn group_key(f: &Path) -> String {
    let s = f.to_string_lossy();
    let stem = s.trim_end_matches(MOTION);
    stem.split('_')
        .filter(|part| !part.starts_with("tracksys-"))
        .collect::<Vec<_>>()
        .join("_")
}

/// The BIDS entity `key` (`sub`, `ses`, `task`) of a file name.
fn entity(name: &str, key: &str) -> Option<String> {
    let file = Path::new(name).file_name()?.to_string_lossy().into_owned();
    file.split('_')
        .find_map(|part| part.strip_prefix(&format!("{key}-")).map(str::to_owned))
}

/// The dataset's root: the nearest folder at or above `path` with a `dataset_description.json`.
fn dataset_root(path: &Path) -> Option<PathBuf> {
    let start = if path.is_file() { path.parent()? } else { path };
    start
        .ancestors()
        .find(|d| d.join("dataset_description.json").is_file())
        .map(Path::to_owned)
}

/// One channel of a motion file.
struct Channel {
    kind: String,
    component: String,
    tracked_point: String,
    units: String,
    name: String,
}

fn read_text(path: &Path) -> Result<String, ImportError> {
    std::fs::read_to_string(path).map_err(|cause| ImportError::Read {
        path: path.display().to_string(),
        cause,
    })
}

/// A TSV as its header and rows (`crate::tsv`).
fn read_tsv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), ImportError> {
    Ok(crate::tsv::parse(&read_text(path)?))
}

fn channels(path: &Path) -> Result<Vec<Channel>, ImportError> {
    let file = path.display().to_string();
    if !path.is_file() {
        return Err(ImportError::Layout {
            path: file,
            what: "is missing: BIDS describes a motion file's columns in the _channels.tsv \
                   beside it"
                .to_owned(),
        });
    }
    let (header, rows) = read_tsv(path)?;
    let col = |name: &str| header.iter().position(|h| h == name);
    let need = |name: &str| {
        col(name).ok_or_else(|| ImportError::Column {
            file: file.clone(),
            line: 1,
            column: name.to_owned(),
            what: format!("no `{name}` column (BIDS: name, component, type, tracked_point, units)"),
        })
    };
    let (n, c, t, p, u) = (
        need("name")?,
        need("component")?,
        need("type")?,
        need("tracked_point")?,
        need("units")?,
    );
    let mut out = Vec::new();
    for (k, row) in rows.iter().enumerate() {
        if row.len() != header.len() {
            return Err(ImportError::Column {
                file: file.clone(),
                line: k + 2,
                column: String::new(),
                what: format!("{} fields where the header has {}", row.len(), header.len()),
            });
        }
        out.push(Channel {
            name: row[n].clone(),
            component: row[c].clone(),
            kind: row[t].to_uppercase(),
            tracked_point: row[p].clone(),
            units: row[u].clone(),
        });
    }
    Ok(out)
}

/// One sensor's columns in a motion file and the factors of its ACCEL, GYRO and MAGN units.
struct SensorCols {
    tracked_point: String,
    acc_gyr: [usize; 6],
    mag: Option<[usize; 3]>,
    factors: [f64; 3],
}

/// What one motion file gave: its sensors' samples and the files read for it.
type MotionRead = (Vec<(String, Samples)>, Vec<PathBuf>);

/// One motion file's sensors as tracks (segment not yet assigned), and the files it used.
fn read_motion(path: &Path) -> Result<MotionRead, ImportError> {
    let file = path.display().to_string();
    let stem = file.trim_end_matches(MOTION).to_owned();
    let channels_path = PathBuf::from(format!("{stem}_channels.tsv"));
    let sidecar_path = PathBuf::from(format!("{stem}_motion.json"));
    let channels = channels(&channels_path)?;
    let cols = sensor_columns(&channels, &channels_path.display().to_string())?;
    if cols.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let latency = channels.iter().position(|c| c.kind == "LATENCY");
    let rate = sampling_frequency(&sidecar_path)?;
    if latency.is_none() && rate.is_none() {
        return Err(ImportError::Layout {
            path: sidecar_path.display().to_string(),
            what: "gives no SamplingFrequency, and the motion file has no LATENCY channel: one \
                   of them must say when each row was sampled"
                .to_owned(),
        });
    }
    let parts = read_rows(path, &channels, &cols, latency, rate)?;
    let tracks = cols
        .into_iter()
        .map(|c| c.tracked_point)
        .zip(parts)
        .collect();
    Ok((tracks, vec![path.to_owned(), channels_path, sidecar_path]))
}

/// Every tracked point with ACCEL and GYRO channels (MAGN where it has them), in name order.
fn sensor_columns(channels: &[Channel], ch_file: &str) -> Result<Vec<SensorCols>, ImportError> {
    type Axes = [Option<(usize, f64)>; 3];
    let mut sensors: BTreeMap<String, [Axes; 3]> = BTreeMap::new();
    for (k, c) in channels.iter().enumerate() {
        let (q, slot) = match c.kind.as_str() {
            "ACCEL" => (Quantity::Acceleration, 0),
            "GYRO" => (Quantity::AngularRate, 1),
            "MAGN" => (Quantity::MagneticField, 2),
            _ => continue,
        };
        let Some(axis) = ["x", "y", "z"].iter().position(|a| *a == c.component) else {
            return Err(ImportError::Unit {
                file: ch_file.to_owned(),
                channel: c.name.clone(),
                what: format!(
                    "has the component `{}`; sensor channels need x, y or z",
                    c.component
                ),
            });
        };
        let f = factor(q, &c.units, ch_file, &c.name)?;
        sensors.entry(c.tracked_point.clone()).or_default()[slot][axis] = Some((k, f));
    }
    let complete = |a: &Axes| -> Option<[(usize, f64); 3]> { Some([a[0]?, a[1]?, a[2]?]) };
    let mut out = Vec::new();
    for (tp, [acc, gyr, mag]) in sensors {
        let bad = |what: &str| ImportError::Sensor {
            file: ch_file.to_owned(),
            tracked_point: tp.clone(),
            what: what.to_owned(),
        };
        let (Some(a), Some(g)) = (complete(&acc), complete(&gyr)) else {
            return Err(bad(
                "needs ACCEL and GYRO channels with components x, y and z (an orientation needs both)",
            ));
        };
        let m = complete(&mag);
        if m.is_none() && mag.iter().any(Option::is_some) {
            return Err(bad("has MAGN channels, but not all of x, y and z"));
        }
        out.push(SensorCols {
            tracked_point: tp.clone(),
            acc_gyr: [a[0].0, a[1].0, a[2].0, g[0].0, g[1].0, g[2].0],
            mag: m.map(|m| m.map(|c| c.0)),
            factors: [a[0].1, g[0].1, m.map_or(1.0, |m| m[0].1)],
        });
    }
    Ok(out)
}

/// The motion file's rows as each sensor's samples (a row counts for a sensor where all its ACCEL
/// and GYRO values are there; its MAGN where all three are).
fn read_rows(
    path: &Path,
    channels: &[Channel],
    cols: &[SensorCols],
    latency: Option<usize>,
    rate: Option<f64>,
) -> Result<Vec<Samples>, ImportError> {
    let file = path.display().to_string();
    let text = read_text(path)?;
    let mut parts: Vec<Samples> = cols
        .iter()
        .map(|c| Samples {
            has_mag: c.mag.is_some(),
            ..Samples::default()
        })
        .collect();
    let mut last_t: Option<f64> = None;
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let line_no = k + 1;
        let cells: Vec<&str> = line.split('\t').map(str::trim).collect();
        let bad = |column: &str, what: String| ImportError::Column {
            file: file.clone(),
            line: line_no,
            column: column.to_owned(),
            what,
        };
        if cells.len() != channels.len() {
            return Err(bad(
                "",
                format!(
                    "{} values where its _channels.tsv names {} channels",
                    cells.len(),
                    channels.len()
                ),
            ));
        }
        let number = |c: usize| -> Result<Option<f64>, ImportError> {
            let s = cells[c];
            if s == "n/a" || s.is_empty() {
                return Ok(None);
            }
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .map(Some)
                .ok_or_else(|| bad(&channels[c].name, format!("`{s}` is not a number")))
        };
        let t = match (latency, rate) {
            (Some(c), _) => number(c)?
                .ok_or_else(|| bad(&channels[c].name, "the row's time is n/a".to_owned()))?,
            (None, Some(r)) => k as f64 / r,
            (None, None) => 0.0,
        };
        if let Some(l) = last_t
            && t <= l
        {
            let column = latency.map_or("row time", |c| channels[c].name.as_str());
            return Err(bad(
                column,
                format!("time {t} s does not follow {l} s: times must increase row by row"),
            ));
        }
        last_t = Some(t);
        for (c, p) in cols.iter().zip(parts.iter_mut()) {
            let v: Vec<Option<f64>> = c
                .acc_gyr
                .iter()
                .map(|&k| number(k))
                .collect::<Result<_, _>>()?;
            if let [Some(ax), Some(ay), Some(az), Some(gx), Some(gy), Some(gz)] = v[..] {
                p.t_s.push(t);
                p.acc.push(DVec3::new(ax, ay, az) * c.factors[0]);
                p.gyr.push(DVec3::new(gx, gy, gz) * c.factors[1]);
            }
            if let Some(m) = c.mag {
                let mv: Vec<Option<f64>> =
                    m.iter().map(|&k| number(k)).collect::<Result<_, _>>()?;
                if let [Some(x), Some(y), Some(z)] = mv[..] {
                    p.mag_t.push(t);
                    p.mag.push(DVec3::new(x, y, z) * c.factors[2]);
                }
            }
        }
    }
    Ok(parts)
}

/// `SamplingFrequency` of a motion sidecar (`None` where it is `n/a` or the sidecar is absent).
fn sampling_frequency(path: &Path) -> Result<Option<f64>, ImportError> {
    if !path.is_file() {
        return Ok(None);
    }
    let text = read_text(path)?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| ImportError::Layout {
        path: path.display().to_string(),
        what: format!("is not valid JSON: {e}"),
    })?;
    Ok(json
        .get("SamplingFrequency")
        .and_then(serde_json::Value::as_f64)
        .filter(|r| r.is_finite() && *r > 0.0))
}

/// One recording from its motion files.
fn read_group(
    key: &str,
    files: &[PathBuf],
    root: Option<&Path>,
    map: &[MapEntry],
    options: &ImportOptions,
) -> Result<Option<Recording>, ImportError> {
    let mut tracks = Vec::new();
    let mut used = Vec::new();
    for f in files {
        let (t, mut u) = read_motion(f)?;
        if !t.is_empty() {
            tracks.extend(t.into_iter().map(|x| (f.display().to_string(), x)));
            used.append(&mut u);
        }
    }
    if tracks.is_empty() {
        return Ok(None);
    }
    let sub = entity(key, "sub");
    let participant = match (root, &sub) {
        (Some(r), Some(s)) => participant(&r.join("participants.tsv"), s, &mut used)?,
        _ => Participant::default(),
    };
    let side = options.side.or(participant.side).unwrap_or(Side::Right);
    let mut sensors: Vec<SensorTrack> = Vec::new();
    for (file, (tp, parts)) in tracks {
        let entry = map.iter().find(|e| e.tracked_point == tp);
        let segment = match entry {
            Some(e) => e.segment,
            None => segment_named(&tp).ok_or_else(|| ImportError::Sensor {
                file: file.clone(),
                tracked_point: tp.clone(),
                what: "is on no segment this project knows: name its segment in a --map TSV \
                       (columns tracked_point, segment; docs/IMPORT.md)"
                    .to_owned(),
            })?,
        };
        let (x, z) = entry.map_or(("distal", "dorsal"), |e| {
            (e.sensor_x.as_str(), e.sensor_z.as_str())
        });
        let to_strip_axes = to_strip_axes(x, z, side, &tp, &file)?;
        if parts.t_s.len() < 2 {
            return Err(ImportError::Sensor {
                file,
                tracked_point: tp,
                what: "has fewer than two complete ACCEL and GYRO samples".to_owned(),
            });
        }
        let track = SensorTrack {
            tracked_point: tp,
            segment,
            sensor_x: x.to_owned(),
            sensor_z: z.to_owned(),
            to_strip_axes,
            t_s: parts.t_s,
            acc_m_s2: parts.acc,
            gyr_rad_s: parts.gyr,
            mag: parts.has_mag.then_some((parts.mag_t, parts.mag)),
        };
        push_sensor(&mut sensors, track, &file)?;
    }
    let events = events(&PathBuf::from(format!("{key}_events.tsv")), &mut used)?;
    let recorded_utc = acq_time(files, &mut used);
    let name = Path::new(key)
        .file_name()
        .map_or_else(|| key.to_owned(), |n| n.to_string_lossy().into_owned());
    Ok(Some(Recording {
        format: "bids",
        name,
        sensors,
        events,
        side,
        hand_length_mm: options.hand_length_mm.or(participant.hand_length_mm),
        hand_breadth_mm: options.hand_breadth_mm.or(participant.hand_breadth_mm),
        pseudonym: sub,
        task: entity(key, "task"),
        recorded_utc,
        files: used,
    }))
}

#[derive(Default)]
struct Participant {
    side: Option<Side>,
    hand_length_mm: Option<f64>,
    hand_breadth_mm: Option<f64>,
}

/// The subject's row of `participants.tsv`, if there is one.
fn participant(
    path: &Path,
    sub: &str,
    used: &mut Vec<PathBuf>,
) -> Result<Participant, ImportError> {
    if !path.is_file() {
        return Ok(Participant::default());
    }
    let (header, rows) = read_tsv(path)?;
    let col = |name: &str| header.iter().position(|h| h == name);
    let Some(id) = col("participant_id") else {
        return Ok(Participant::default());
    };
    let Some(row) = rows
        .iter()
        .find(|r| r.get(id).map(String::as_str) == Some(&format!("sub-{sub}")))
    else {
        return Ok(Participant::default());
    };
    used.push(path.to_owned());
    let cell = |name: &str| col(name).and_then(|c| row.get(c)).map(String::as_str);
    let number = |name: &str| {
        cell(name)
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    Ok(Participant {
        side: match cell("hand_tested").or(cell("hand")) {
            Some("left" | "L" | "l") => Some(Side::Left),
            Some("right" | "R" | "r") => Some(Side::Right),
            _ => None,
        },
        hand_length_mm: number("hand_length_mm"),
        hand_breadth_mm: number("hand_breadth_mm"),
    })
}

/// The recording's events: (onset s, label); the task's own span (`task-…` over the whole
/// recording, as handmocap writes it) left out, and handmocap's `marker ` prefix taken off.
fn events(path: &Path, used: &mut Vec<PathBuf>) -> Result<Vec<(f64, String)>, ImportError> {
    if !path.is_file() {
        return Ok(Vec::new());
    }
    let (header, rows) = read_tsv(path)?;
    let col = |name: &str| header.iter().position(|h| h == name);
    let Some(onset) = col("onset") else {
        return Err(ImportError::Column {
            file: path.display().to_string(),
            line: 1,
            column: "onset".to_owned(),
            what: "an events file needs an onset column".to_owned(),
        });
    };
    let label = ["trial_type", "value", "label"].iter().find_map(|n| col(n));
    used.push(path.to_owned());
    let mut out = Vec::new();
    for (k, row) in rows.iter().enumerate() {
        let t = row
            .get(onset)
            .and_then(|v| v.parse::<f64>().ok())
            .ok_or_else(|| ImportError::Column {
                file: path.display().to_string(),
                line: k + 2,
                column: "onset".to_owned(),
                what: "not a time in seconds".to_owned(),
            })?;
        let text = label
            .and_then(|c| row.get(c))
            .cloned()
            .unwrap_or_else(|| "event".to_owned());
        if text.starts_with("task-") {
            continue;
        }
        let text = text
            .strip_prefix("marker ")
            .map_or(text.clone(), str::to_owned);
        out.push((t, text));
    }
    Ok(out)
}

/// The `acq_time` of the first motion file in its session's `_scans.tsv`, as RFC 3339 UTC.
fn acq_time(files: &[PathBuf], used: &mut Vec<PathBuf>) -> Option<String> {
    let motion = files.first()?;
    let motion_dir = motion.parent()?;
    let ses_dir = motion_dir.parent()?;
    let scans = std::fs::read_dir(ses_dir)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.to_string_lossy().ends_with("_scans.tsv"))?;
    let (header, rows) = read_tsv(&scans).ok()?;
    let (f, t) = (
        header.iter().position(|h| h == "filename")?,
        header.iter().position(|h| h == "acq_time")?,
    );
    let name = format!("motion/{}", motion.file_name()?.to_string_lossy());
    let time = rows
        .iter()
        .find(|r| r.get(f) == Some(&name))?
        .get(t)?
        .clone();
    if time.len() < 19 || time == "n/a" {
        return None;
    }
    used.push(scans);
    Some(format!("{}Z", &time[..19]))
}
