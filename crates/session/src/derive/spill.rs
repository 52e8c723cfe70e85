//! Per-IMU spill files: a session's raw log replayed once into every IMU's calibrated samples on
//! disk, so that reprocessing, the sensor export and calibration hold one block (or one IMU) at a
//! time instead of every sample of every IMU. An hour of 17 IMUs at 1 kHz is 61 M samples: about 4 GB
//! here, which memory could not hold.
//!
//! Layout: a directory `spill-PID-N` under [`spill_root`] (the user's cache directory), removed
//! when the [`Spill`] is dropped (and, on Linux, if the process was killed, by the next spill). Per IMU one
//! file of fixed-size rows (ACC/GYR) and one of magnetometer samples, little-endian. Each row carries
//! the magnetometer sample the filters pair with it (the live rule of `pipeline`: the latest MAG
//! sample that arrived by the row's time), so the offline passes read rows alone.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU32, Ordering};

use glam::DVec3;

use crate::recording::epochs::{Epoch, Epochs};
use crate::recording::session::SessionMeta;
use crate::recording::summary::replay_raw_log_timed;
use handmocap_core::fusion::{ImuSample, SampleSource};
use handmocap_core::imu::{AccGyrSample, ImuCalibrationSet, ImuProcessor, MagSample};
use handmocap_core::pipeline::{mag_pairs_with, unit_calibration};
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, ImuCalibration, ImuId, UnitInfo};

/// Bytes of one ACC/GYR row: index u32, paired MAG slot u32 (`u32::MAX`: none), flags u8 (bit 0 ACC
/// saturated, bit 1 GYR saturated), temperature f64, ACC and GYR 3 × f64 each.
const ROW_BYTES: usize = 4 + 4 + 1 + 8 + 48;
/// Bytes of one MAG sample: index u32, time f64, field 3 × f64.
const MAG_BYTES: usize = 4 + 8 + 24;
const NO_MAG: u32 = u32::MAX;

/// Numbers spill directories made by this process.
static NEXT: AtomicU32 = AtomicU32::new(0);

/// Rows of consecutive sample indices: a gap splits the record so no filter integrates across it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    /// Position of the run's first row in the IMU's file.
    pub first_row: u64,
    pub rows: u64,
    /// Sample index of the first row (the others follow one by one).
    pub first_index: u32,
}

/// One ACC/GYR row as spilled: the calibrated sample and the magnetometer field paired with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpilledRow {
    pub sample: AccGyrSample,
    pub mag_ut: Option<DVec3>,
}

/// One IMU's spilled record.
#[derive(Debug)]
pub struct SpilledImu {
    pub imu: ImuId,
    pub period_s: f64,
    pub runs: Vec<Run>,
    rows: u64,
    mags: u64,
    row_file: Mutex<File>,
    mag_file: Mutex<File>,
}

/// Every IMU's calibrated samples of a session, on disk.
#[derive(Debug)]
pub struct Spill {
    dir: PathBuf,
    /// IMUs with at least one sample, in `ImuId` order.
    pub imus: Vec<SpilledImu>,
    /// Where the raw log is damaged, if it is (every intact record around it was read).
    pub damage: Option<String>,
    /// The streams of the recording on the session time line.
    pub epochs: Vec<Epoch>,
}

impl Drop for Spill {
    fn drop(&mut self) {
        // Files first (Windows cannot remove an open file), then the directory.
        self.imus.clear();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// While spilling: one IMU's writers and the MAG samples not yet paired with a row.
struct Writer {
    rows: BufWriter<File>,
    mags: BufWriter<File>,
    row_count: u64,
    mag_count: u64,
    runs: Vec<Run>,
    last_index: Option<u32>,
    period_s: f64,
    /// MAG slots not yet paired, with their times.
    pending_mag: std::collections::VecDeque<(u32, f64)>,
}

/// Moves one frame's samples onto the session's time line (by the current epoch's whole-sample
/// shift); samples before session time 0 (a recording begun in a running stream) are dropped.
fn to_session_time(
    epochs: &Epochs,
    period_s: f64,
    acc_gyr: &mut Vec<AccGyrSample>,
    mags: &mut Vec<MagSample>,
) {
    if epochs.offset_s() == 0.0 {
        return;
    }
    let shift = epochs.index_shift(period_s);
    acc_gyr.retain_mut(|s| match shifted(s.index, shift) {
        Some(i) => {
            s.index = i;
            s.t_s = f64::from(i) * period_s;
            true
        }
        None => false,
    });
    let shift = epochs.index_shift(1.0 / MAG_RATE_HZ);
    mags.retain_mut(|m| match shifted(m.index, shift) {
        Some(i) => {
            m.index = i;
            m.t_s += shift as f64 / MAG_RATE_HZ;
            true
        }
        None => false,
    });
}

/// Every IMU's processor for a session's raw log: its configuration, the units' calibration, and
/// for a recording begun in a running stream the stream's start (its chips' clocks are learnt from
/// the recording's first frame on, as the app learnt them) and MAG timing.
fn session_processors(
    meta: &SessionMeta,
    overrides: &[(u32, Vec<ImuCalibration>)],
) -> Vec<ImuProcessor> {
    let mut processors: Vec<ImuProcessor> = ImuId::all()
        .map(|imu| ImuProcessor::new(imu, meta.config_of(imu), ImuCalibrationSet::identity()))
        .collect();
    apply_units(&mut processors, overrides, &meta.units);
    for imu in ImuId::all() {
        let p = &mut processors[imu.index()];
        if let Some(origin) = &meta.stream_origin {
            p.start_stream(origin.t_dev_start_us);
        }
        if let Some(offset_s) = meta.origin_mag_offset_s(imu) {
            p.mag_offset_s = offset_s;
        }
    }
    processors
}

/// The calibration of each present unit's IMUs (the local store's where it holds one).
fn apply_units(
    processors: &mut [ImuProcessor],
    overrides: &[(u32, Vec<ImuCalibration>)],
    units: &[UnitInfo],
) {
    for u in units.iter().filter(|u| u.present) {
        for (imu, cal) in u
            .slot
            .imus()
            .into_iter()
            .zip(unit_calibration(overrides, u))
        {
            processors[imu.index()].calibration = ImuCalibrationSet::from_stored(cal);
        }
    }
}

/// Sample index `index` moved by `shift` samples, if it is still at or after sample 0.
fn shifted(index: u32, shift: i64) -> Option<u32> {
    u32::try_from(i64::from(index) + shift).ok()
}

fn io_at(path: &Path, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

/// Where spill directories go: `HANDMOCAP_SPILL_DIR` if set, else the user's cache directory
/// (`$XDG_CACHE_HOME/handmocap`, `~/.cache/handmocap`: on disk, where `/tmp` may be memory), else the
/// system's temporary directory. Never the session itself, which reading leaves as it was.
pub fn spill_root() -> PathBuf {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if let Some(d) = var("HANDMOCAP_SPILL_DIR") {
        return d;
    }
    if let Some(d) = var("XDG_CACHE_HOME").or_else(|| var("HOME").map(|h| h.join(".cache"))) {
        return d.join("handmocap");
    }
    std::env::temp_dir().join("handmocap")
}

/// Removes spill directories left by processes that no longer run (killed while spilling). Only on
/// Linux, where `/proc` tells; elsewhere they stay until the cache is cleared.
fn remove_stale(root: &Path) {
    let Ok(entries) = std::fs::read_dir(root) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name
            .to_str()
            .and_then(|n| n.strip_prefix("spill-"))
            .and_then(|n| n.split('-').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        let running = pid == std::process::id()
            || !cfg!(target_os = "linux")
            || Path::new("/proc").join(pid.to_string()).exists();
        if !running {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// A new, empty spill directory under `root`.
fn make_dir(root: &Path) -> std::io::Result<PathBuf> {
    remove_stale(root);
    let dir = root.join(format!(
        "spill-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).map_err(|e| io_at(&dir, e))?;
    Ok(dir)
}

impl Spill {
    /// Replays the session at `dir` (with `meta` its `session.json`) once into spill files. Each
    /// stream's samples are shifted onto the session time line (`recording::epochs`). Fails only when
    /// the spill files cannot be written: under [`spill_root`], nor (unless `HANDMOCAP_SPILL_DIR`
    /// chose the place) in the system's temporary directory.
    pub fn create(dir: &Path, meta: &SessionMeta) -> std::io::Result<Spill> {
        let root = spill_root();
        let fallback = std::env::temp_dir().join("handmocap");
        let chosen = std::env::var_os("HANDMOCAP_SPILL_DIR").is_some_and(|v| !v.is_empty());
        match Spill::create_in(dir, meta, &root) {
            // The cache directory is not usable (read-only home, full disk): the temporary one.
            Err(e) if !chosen && root != fallback => Spill::create_in(dir, meta, &fallback)
                .map_err(|f| std::io::Error::new(f.kind(), format!("{e}; and {f}"))),
            other => other,
        }
    }

    /// [`Spill::create`] with the spill directory under `root`.
    pub fn create_in(dir: &Path, meta: &SessionMeta, root: &Path) -> std::io::Result<Spill> {
        let spill_dir = make_dir(root)?;
        // Guards the directory until the spill is complete.
        let mut spill = Spill {
            dir: spill_dir,
            imus: Vec::new(),
            damage: None,
            epochs: Vec::new(),
        };
        // A unit plugged in again reports its flash; the store's calibration still holds.
        let overrides = meta.calibration_overrides();
        let mut processors = session_processors(meta, &overrides);
        let mut writers: Vec<Option<Writer>> = ImuId::all().map(|_| None).collect();
        let mut epochs = Epochs::new(|imu| meta.config_of(imu).period_s())
            .with_origin(meta.stream_origin.as_ref());
        let (mut acc_gyr, mut mags) = (Vec::new(), Vec::new());
        let mut failed: Option<std::io::Error> = None;
        let outcome = replay_raw_log_timed(&dir.join(&meta.raw_log), &mut |item, host_t_us| {
            if failed.is_some() {
                return;
            }
            epochs.on_item(&item, host_t_us);
            match item {
                Decoded::Message(DeviceMessage::ImuData(d)) => {
                    let k = d.imu.index();
                    acc_gyr.clear();
                    mags.clear();
                    processors[k].process(&d, &mut acc_gyr, &mut mags);
                    let period_s = meta.config_of(d.imu).period_s();
                    to_session_time(&epochs, period_s, &mut acc_gyr, &mut mags);
                    if acc_gyr.is_empty() && mags.is_empty() {
                        return;
                    }
                    let w = match &mut writers[k] {
                        Some(w) => w,
                        slot => match Writer::new(&spill.dir, d.imu, period_s) {
                            Ok(w) => slot.insert(w),
                            Err(e) => {
                                failed = Some(e);
                                return;
                            }
                        },
                    };
                    if let Err(e) = w.append(&acc_gyr, &mags) {
                        failed = Some(io_at(&spill.dir, e));
                    }
                }
                Decoded::Message(DeviceMessage::UnitInfo { info, .. }) => {
                    apply_units(&mut processors, &overrides, std::slice::from_ref(&info))
                }
                Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { t_dev_us })) => {
                    for p in &mut processors {
                        p.start_stream(t_dev_us);
                    }
                }
                Decoded::Message(DeviceMessage::Event(DeviceEvent::MagTiming {
                    imu,
                    offset_us,
                    ..
                })) => processors[imu.index()].mag_offset_s = f64::from(offset_us) * 1e-6,
                _ => {}
            }
        });
        if let Some(e) = failed {
            return Err(e);
        }
        for (imu, w) in ImuId::all().zip(writers) {
            if let Some(w) = w {
                let period_s = meta.config_of(imu).period_s();
                spill.imus.push(
                    w.finish(&spill.dir, imu, period_s)
                        .map_err(|e| io_at(&spill.dir, e))?,
                );
            }
        }
        spill.damage = outcome.damage;
        spill.epochs = epochs.epochs().to_vec();
        Ok(spill)
    }

    pub fn imu(&self, imu: ImuId) -> Option<&SpilledImu> {
        self.imus.iter().find(|s| s.imu == imu)
    }
}

fn file_names(dir: &Path, imu: ImuId) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("imu{:02}.rows", imu.index())),
        dir.join(format!("imu{:02}.mag", imu.index())),
    )
}

impl Writer {
    fn new(dir: &Path, imu: ImuId, period_s: f64) -> std::io::Result<Writer> {
        let (rows, mags) = file_names(dir, imu);
        let create = |p: &Path| {
            File::create(p)
                .map(|f| BufWriter::with_capacity(1 << 16, f))
                .map_err(|e| io_at(p, e))
        };
        Ok(Writer {
            rows: create(&rows)?,
            mags: create(&mags)?,
            row_count: 0,
            mag_count: 0,
            runs: Vec::new(),
            last_index: None,
            period_s,
            pending_mag: std::collections::VecDeque::new(),
        })
    }

    fn append(&mut self, acc_gyr: &[AccGyrSample], mags: &[MagSample]) -> std::io::Result<()> {
        for m in mags {
            let mut b = [0u8; MAG_BYTES];
            b[0..4].copy_from_slice(&m.index.to_le_bytes());
            b[4..12].copy_from_slice(&m.t_s.to_le_bytes());
            for (i, v) in m.mag_ut.to_array().iter().enumerate() {
                b[12 + 8 * i..20 + 8 * i].copy_from_slice(&v.to_le_bytes());
            }
            self.mags.write_all(&b)?;
            let slot = u32::try_from(self.mag_count).unwrap_or(NO_MAG);
            self.pending_mag.push_back((slot, m.t_s));
            self.mag_count += 1;
        }
        for s in acc_gyr {
            // The latest MAG sample that arrived by this row's time goes with it (as live).
            let mut slot = NO_MAG;
            while let Some(&(m, t_s)) = self.pending_mag.front() {
                if t_s > s.t_s {
                    break;
                }
                if mag_pairs_with(t_s, s.t_s, self.period_s) {
                    slot = m;
                }
                self.pending_mag.pop_front();
            }
            let mut b = [0u8; ROW_BYTES];
            b[0..4].copy_from_slice(&s.index.to_le_bytes());
            b[4..8].copy_from_slice(&slot.to_le_bytes());
            b[8] = u8::from(s.acc_saturated) | (u8::from(s.gyr_saturated) << 1);
            b[9..17].copy_from_slice(&s.temp_c.to_le_bytes());
            for (i, v) in s.acc_m_s2.to_array().iter().enumerate() {
                b[17 + 8 * i..25 + 8 * i].copy_from_slice(&v.to_le_bytes());
            }
            for (i, v) in s.gyr_rad_s.to_array().iter().enumerate() {
                b[41 + 8 * i..49 + 8 * i].copy_from_slice(&v.to_le_bytes());
            }
            self.rows.write_all(&b)?;
            match self.runs.last_mut() {
                Some(run) if self.last_index.map(|i| i.wrapping_add(1)) == Some(s.index) => {
                    run.rows += 1
                }
                _ => self.runs.push(Run {
                    first_row: self.row_count,
                    rows: 1,
                    first_index: s.index,
                }),
            }
            self.last_index = Some(s.index);
            self.row_count += 1;
        }
        Ok(())
    }

    fn finish(self, dir: &Path, imu: ImuId, period_s: f64) -> std::io::Result<SpilledImu> {
        let flush = |w: BufWriter<File>| w.into_inner().map_err(|e| e.into_error());
        let (rows, mags) = (flush(self.rows)?, flush(self.mags)?);
        // Re-opened for reading (the writers' handles are write-only).
        drop((rows, mags));
        let (rows_path, mags_path) = file_names(dir, imu);
        Ok(SpilledImu {
            imu,
            period_s,
            runs: self.runs,
            rows: self.row_count,
            mags: self.mag_count,
            row_file: Mutex::new(File::open(&rows_path).map_err(|e| io_at(&rows_path, e))?),
            mag_file: Mutex::new(File::open(&mags_path).map_err(|e| io_at(&mags_path, e))?),
        })
    }
}

/// A spill file that does not hold what was written to it (changed on disk while in use).
fn corrupt(what: String) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("spill file damaged: {what}"),
    )
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_le_bytes(a)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn vec_at(b: &[u8], at: usize) -> DVec3 {
    DVec3::new(f64_at(b, at), f64_at(b, at + 8), f64_at(b, at + 16))
}

/// Replaces `buf` with the records `range` (record numbers) of `size` bytes each, of a file that
/// holds `total` (`what` names them in the error if the range lies beyond).
fn read_records(
    file: &Mutex<File>,
    range: Range<u64>,
    (total, what): (u64, &str),
    size: usize,
    buf: &mut Vec<u8>,
) -> std::io::Result<()> {
    if range.end > total {
        return Err(corrupt(format!("{what} {range:?} of {total}")));
    }
    let count = usize::try_from(range.end.saturating_sub(range.start))
        .map_err(|_| std::io::Error::other("block too large"))?;
    buf.resize(count * size, 0);
    if count == 0 {
        return Ok(());
    }
    let mut f = file.lock().unwrap_or_else(|e| e.into_inner());
    f.seek(SeekFrom::Start(range.start * size as u64))?;
    f.read_exact(buf)
}

impl SpilledImu {
    /// Number of ACC/GYR rows and of MAG samples.
    pub fn counts(&self) -> (u64, u64) {
        (self.rows, self.mags)
    }

    /// Replaces `out` with the rows `range` (row positions in the file).
    pub fn read_rows(&self, range: Range<u64>, out: &mut Vec<SpilledRow>) -> std::io::Result<()> {
        out.clear();
        let mut bytes = Vec::new();
        read_records(
            &self.row_file,
            range,
            (self.rows, "rows"),
            ROW_BYTES,
            &mut bytes,
        )?;
        let slots = bytes
            .chunks_exact(ROW_BYTES)
            .map(|b| u32_at(b, 4))
            .filter(|s| *s != NO_MAG);
        let (lo, hi) = slots.fold((u32::MAX, 0), |(lo, hi), s| (lo.min(s), hi.max(s)));
        let mut mag_bytes = Vec::new();
        if lo <= hi {
            let slots = u64::from(lo)..u64::from(hi) + 1;
            let total = (self.mags, "paired MAG samples");
            read_records(&self.mag_file, slots, total, MAG_BYTES, &mut mag_bytes)?;
        }
        for b in bytes.chunks_exact(ROW_BYTES) {
            let index = u32_at(b, 0);
            let slot = u32_at(b, 4);
            let mag_ut = (slot != NO_MAG).then(|| {
                let at = (slot - lo) as usize * MAG_BYTES;
                vec_at(&mag_bytes, at + 12)
            });
            out.push(SpilledRow {
                sample: AccGyrSample {
                    index,
                    t_s: f64::from(index) * self.period_s,
                    acc_m_s2: vec_at(b, 17),
                    gyr_rad_s: vec_at(b, 41),
                    temp_c: f64_at(b, 9),
                    acc_saturated: b[8] & 1 != 0,
                    gyr_saturated: b[8] & 2 != 0,
                },
                mag_ut,
            });
        }
        Ok(())
    }

    /// Replaces `out` with the MAG samples `range`.
    pub fn read_mags(&self, range: Range<u64>, out: &mut Vec<MagSample>) -> std::io::Result<()> {
        out.clear();
        let mut bytes = Vec::new();
        read_records(
            &self.mag_file,
            range,
            (self.mags, "MAG samples"),
            MAG_BYTES,
            &mut bytes,
        )?;
        out.extend(bytes.chunks_exact(MAG_BYTES).map(|b| MagSample {
            index: u32_at(b, 0),
            t_s: f64_at(b, 4),
            mag_ut: vec_at(b, 12),
        }));
        Ok(())
    }

    /// Calls `on` with every row in order, a block at a time.
    pub fn for_each_row(&self, on: &mut dyn FnMut(&SpilledRow)) -> std::io::Result<()> {
        self.for_each_row_in(0..self.rows, on)
    }

    /// Calls `on` with the rows `rows` in order, a block at a time.
    pub fn for_each_row_in(
        &self,
        rows: Range<u64>,
        on: &mut dyn FnMut(&SpilledRow),
    ) -> std::io::Result<()> {
        in_blocks(rows, |r, out| self.read_rows(r, out), on)
    }

    /// Calls `on` with every MAG sample in order, a block at a time.
    pub fn for_each_mag(&self, on: &mut dyn FnMut(&MagSample)) -> std::io::Result<()> {
        in_blocks(0..self.mags, |r, out| self.read_mags(r, out), on)
    }

    /// The whole record in memory (for what needs all of one IMU at once, e.g. a calibration fit).
    pub fn load(&self) -> std::io::Result<(Vec<AccGyrSample>, Vec<MagSample>)> {
        let cap = |n: u64| usize::try_from(n).unwrap_or(0);
        let (mut acc_gyr, mut mag) = (
            Vec::with_capacity(cap(self.rows)),
            Vec::with_capacity(cap(self.mags)),
        );
        self.for_each_row(&mut |r| acc_gyr.push(r.sample))?;
        self.for_each_mag(&mut |m| mag.push(*m))?;
        Ok((acc_gyr, mag))
    }

    /// One run as a record the filters read in blocks.
    pub fn run(&self, run: Run) -> RunSource<'_> {
        RunSource { imu: self, run }
    }
}

/// Rows a sequential reader takes at a time.
const BLOCK_ROWS: u64 = 4096;

/// Reads `range` with `read` a block at a time, handing each item to `on`.
fn in_blocks<T>(
    range: Range<u64>,
    read: impl Fn(Range<u64>, &mut Vec<T>) -> std::io::Result<()>,
    on: &mut dyn FnMut(&T),
) -> std::io::Result<()> {
    let mut block = Vec::new();
    let end = range.end;
    for start in range.step_by(BLOCK_ROWS as usize) {
        read(start..(start + BLOCK_ROWS).min(end), &mut block)?;
        block.iter().for_each(&mut *on);
    }
    Ok(())
}

/// One run of an IMU's spill as a [`SampleSource`]: sample `k` is the run's `k`-th row.
#[derive(Clone, Copy, Debug)]
pub struct RunSource<'a> {
    imu: &'a SpilledImu,
    run: Run,
}

impl SampleSource for RunSource<'_> {
    type Error = std::io::Error;

    fn len(&self) -> usize {
        usize::try_from(self.run.rows).unwrap_or(0)
    }

    fn read(&self, range: Range<usize>, out: &mut Vec<ImuSample>) -> std::io::Result<()> {
        let at = self.run.first_row;
        let mut rows = Vec::with_capacity(range.len());
        self.imu
            .read_rows(at + range.start as u64..at + range.end as u64, &mut rows)?;
        out.clear();
        out.extend(rows.iter().map(|r| ImuSample {
            gyr_rad_s: r.sample.gyr_rad_s,
            acc_m_s2: r.sample.acc_m_s2,
            mag_ut: r.mag_ut,
        }));
        Ok(())
    }
}
