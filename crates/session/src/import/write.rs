//! A [`Recording`] as a session of the store, through the same raw log and `session.json` a base
//! unit's recording has: each sensor becomes the IMU slot of its segment; its samples are put on
//! that slot's sample clock (the smallest rate 1000/(1+n) Hz at or above the source's, linear
//! interpolation, no interpolation across a gap of more than 2.5 source periods; magnetometers at
//! 100 Hz), written as the MPU9250's counts at the smallest range that holds them (½ LSB: 0.24 mg,
//! 0.03 °/s, 0.075 µT at most), and framed as the base unit frames them. How the sensor is worn
//! goes into its unit's calibration, so the counts keep the source's axes. Everything downstream
//! (info, export, report, the app) reads it as any recording.

use std::path::Path;

use glam::{DMat3, DVec3};

use super::ImportError;
use super::recording::{Recording, SensorTrack, median_interval};
use crate::device::link::{DeviceSnapshot, LinkItem};
use crate::recording::recorder::Recorder;
use crate::recording::session::{
    ImportSource, SensorMapping, SessionMeta, SessionSource, SourceFile, imu_config_entries,
};
use handmocap_core::anatomy::Segment;
use handmocap_core::imu::{MAG_UT_PER_LSB_16BIT, STANDARD_GRAVITY_M_S2};
use handmocap_protocol::config::{AccRange, GyrRange, MAG_RATE_HZ};
use handmocap_protocol::{
    DeviceEvent, DeviceInfo, DeviceMessage, ImuCalibration, ImuConfig, ImuData, ImuId, RawAccGyr,
    RawMag, SensorCalibration, UnitInfo, UnitSlot,
};

/// Device time of the stream's start, µs (any value; a base unit's is its time since power-on).
const STREAM_START_US: u64 = 1_000_000;
/// The base unit reads its FIFOs every 10 ms.
const WINDOW_US: u64 = 10_000;
/// At most this many magnetometer records go into one frame (the unit sends one per 10 ms).
const MAX_MAGS_PER_FRAME: usize = 8;
/// A source interval longer than this many of its median periods is a gap.
const GAP_PERIODS: f64 = 2.5;

/// The IMU slot that instruments `segment`.
pub fn imu_of(segment: Segment) -> ImuId {
    match segment {
        Segment::Hand => ImuId::BASE,
        Segment::Forearm => ImuId::FOREARM,
        Segment::Digit(f, p) => ImuId::strip(f.index() as u8, p).unwrap_or(ImuId::BASE),
    }
}

/// The rate divider of a source sampled every `period_s`: the smallest rate 1000/(1+n) Hz at or
/// above the source's, where a source up to 0.2 % faster than a rate (clock error, jitter) counts
/// as that rate.
fn stored_divider(period_s: f64) -> u8 {
    ((period_s * 1000.0 * 1.002).floor() - 1.0).clamp(0.0, 255.0) as u8
}

/// One sensor as the session stores it.
struct Stored {
    imu: ImuId,
    config: ImuConfig,
    /// (sample index, counts).
    records: Vec<(u32, RawAccGyr)>,
    /// Magnetometer: the offset of its 100 Hz clock from the stream start, µs, and (index, record).
    mag_offset_us: u32,
    mags: Vec<(u32, RawMag)>,
    clipped: usize,
}

/// Writes `rec` into the new, empty directory `dir` as a session whose source is `files`; returns
/// its `session.json` (with how each sensor was stored, and what was resampled or clipped).
pub fn write_session_into(
    rec: &Recording,
    dir: &Path,
    files: Vec<SourceFile>,
) -> Result<SessionMeta, ImportError> {
    let t0 = rec
        .sensors
        .iter()
        .flat_map(|s| {
            let m = s.mag.as_ref().and_then(|(t, _)| t.first().copied());
            s.t_s.first().copied().into_iter().chain(m)
        })
        .fold(f64::INFINITY, f64::min);
    let stored: Vec<Stored> = rec.sensors.iter().map(|s| store(s, t0)).collect();
    let mut source = ImportSource {
        format: rec.format.to_owned(),
        name: rec.name.clone(),
        files,
        sensors: rec.sensors.iter().zip(&stored).map(mapping).collect(),
        notes: Vec::new(),
    };
    note_changes(rec, &stored, &mut source);
    let meta = session_meta(rec, &stored, source);
    let end_s = stored
        .iter()
        .filter_map(|s| {
            s.records
                .last()
                .map(|(i, _)| (f64::from(*i) + 1.0) * s.config.period_s())
        })
        .fold(0.0, f64::max);
    let mut recorder =
        Recorder::create(dir, meta).map_err(|e| ImportError::Session(e.to_string()))?;
    recorder.handshake(&DeviceSnapshot {
        device: DeviceInfo {
            protocol_version: handmocap_protocol::PROTOCOL_VERSION,
            firmware: [0, 0, 0],
            hardware_revision: 0,
            serial: "import".to_owned(),
            streaming: false,
        },
        units: units(rec),
    });
    let mut bytes = Vec::new();
    DeviceMessage::Event(DeviceEvent::StreamStarted {
        t_dev_us: STREAM_START_US,
    })
    .encode(&mut bytes);
    for s in stored.iter().filter(|s| !s.mags.is_empty()) {
        DeviceMessage::Event(DeviceEvent::MagTiming {
            t_dev_us: STREAM_START_US,
            imu: s.imu,
            offset_us: s.mag_offset_us,
        })
        .encode(&mut bytes);
    }
    recorder.record(&LinkItem::Received(&bytes));
    let windows = (end_s * 1e6 / WINDOW_US as f64).ceil() as u64 + 1;
    let mut cursors = vec![(0usize, 0usize, 0u16); stored.len()];
    for w in 1..=windows {
        bytes.clear();
        let until_us = w * WINDOW_US;
        for (s, (next, next_mag, seq)) in stored.iter().zip(cursors.iter_mut()) {
            if let Some(frame) = frame(s, until_us, next, next_mag, seq) {
                DeviceMessage::ImuData(frame).encode(&mut bytes);
            }
        }
        if !bytes.is_empty() {
            recorder.record(&LinkItem::Received(&bytes));
        }
    }
    for (t, label) in &rec.events {
        recorder.marker((t - t0).max(0.0), label);
    }
    // A write that failed on the way fails here, with its cause.
    recorder
        .finish(Some(end_s))
        .map_err(|e| ImportError::Session(e.to_string()))
}

/// How one sensor was mapped and stored, as `session.json` keeps it.
fn mapping((s, st): (&SensorTrack, &Stored)) -> SensorMapping {
    SensorMapping {
        tracked_point: s.tracked_point.clone(),
        segment: s.segment.name(),
        sensor_x: s.sensor_x.clone(),
        sensor_z: s.sensor_z.clone(),
        imu: st.imu,
        source_rate_hz: 1.0 / s.period_s(),
        stored_rate_hz: st.config.rate_hz(),
        magnetometer: s.mag.is_some(),
    }
}

/// What storing changed, in words: resampling and clipping, per sensor.
fn note_changes(rec: &Recording, stored: &[Stored], source: &mut ImportSource) {
    for (s, st) in rec.sensors.iter().zip(stored) {
        let source_hz = 1.0 / s.period_s();
        let stored_hz = st.config.rate_hz();
        if s.irregular() {
            source.notes.push(format!(
                "{}: irregular sampling (about {source_hz:.3} Hz) put on a regular {stored_hz:.3} \
                 Hz clock by linear interpolation",
                s.tracked_point
            ));
        } else if (source_hz - stored_hz).abs() > 1e-3 * stored_hz {
            source.notes.push(format!(
                "{}: resampled from {source_hz:.3} Hz to {stored_hz:.3} Hz (the nearest rate \
                 1000/(1+n) Hz at or above it)",
                s.tracked_point
            ));
        }
        if st.clipped > 0 {
            source.notes.push(format!(
                "{}: {} samples beyond ±16 g or ±2000 °/s, stored at full scale (flagged \
                 saturated)",
                s.tracked_point, st.clipped
            ));
        }
    }
}

/// The next frame of `s` with its records and magnetometer samples up to `until_us` (stream
/// time), stamped with its last record's time as a FIFO read right after it.
fn frame(
    s: &Stored,
    until_us: u64,
    next: &mut usize,
    next_mag: &mut usize,
    seq: &mut u16,
) -> Option<ImuData> {
    let period_us = (s.config.period_s() * 1e6).round() as u64;
    let first = *next;
    while *next < s.records.len() && u64::from(s.records[*next].0) * period_us <= until_us {
        *next += 1;
    }
    let first_mag = *next_mag;
    let mag_us = |i: u32| u64::from(s.mag_offset_us) + u64::from(i) * 10_000;
    while *next_mag < s.mags.len() && mag_us(s.mags[*next_mag].0) <= until_us {
        *next_mag += 1;
    }
    let n_mag = (*next_mag - first_mag).min(MAX_MAGS_PER_FRAME);
    *next_mag = first_mag + n_mag;
    let n = (*next - first).min(ImuData::max_records(n_mag));
    *next = first + n;
    if n == 0 && n_mag == 0 {
        return None;
    }
    let records = &s.records[first..first + n];
    let mags = &s.mags[first_mag..first_mag + n_mag];
    let last_us = records
        .last()
        .map(|(i, _)| u64::from(*i) * period_us)
        .into_iter()
        .chain(mags.last().map(|(i, _)| mag_us(*i)))
        .max()
        .unwrap_or(until_us);
    *seq = seq.wrapping_add(1);
    Some(ImuData {
        imu: s.imu,
        seq: seq.wrapping_sub(1),
        t_dev_us: STREAM_START_US + last_us,
        first_index: records.first().map_or(0, |r| r.0),
        records: records.iter().map(|r| r.1).collect(),
        mag_first_index: mags.first().map_or(0, |m| m.0),
        mags: mags.iter().map(|m| m.1).collect(),
    })
}

/// One sensor on its slot's sample clock, in counts.
fn store(s: &SensorTrack, t0: f64) -> Stored {
    let divider = stored_divider(s.period_s());
    let max_acc = s
        .acc_m_s2
        .iter()
        .map(|v| v.abs().max_element())
        .fold(0.0, f64::max);
    let max_gyr = s
        .gyr_rad_s
        .iter()
        .map(|v| v.abs().max_element())
        .fold(0.0, f64::max);
    let acc_range = AccRange::ALL
        .into_iter()
        .find(|r| max_acc < 0.999 * r.full_scale_g() * STANDARD_GRAVITY_M_S2)
        .unwrap_or(AccRange::G16);
    let gyr_range = GyrRange::ALL
        .into_iter()
        .find(|r| max_gyr.to_degrees() < 0.999 * r.full_scale_dps())
        .unwrap_or(GyrRange::Dps2000);
    let config = ImuConfig {
        enabled: true,
        rate_divider: divider,
        acc_range,
        gyr_range,
        ..ImuConfig::default()
    };
    let acc_lsb = STANDARD_GRAVITY_M_S2 / acc_range.lsb_per_g();
    let gyr_lsb = (1.0 / gyr_range.lsb_per_dps()).to_radians();
    let mut clipped = 0;
    let mut counts = |v: DVec3, lsb: f64| {
        let c = (v / lsb).round();
        if c.abs().max_element() >= 32767.0 {
            clipped += 1;
        }
        c.to_array().map(|x| x.clamp(-32768.0, 32767.0) as i16)
    };
    let rate = config.rate_hz();
    let pairs: Vec<(DVec3, DVec3)> = s
        .acc_m_s2
        .iter()
        .copied()
        .zip(s.gyr_rad_s.iter().copied())
        .collect();
    let records = on_grid(&s.t_s, &pairs, t0, 0.0, rate, |a, b, w| {
        (a.0.lerp(b.0, w), a.1.lerp(b.1, w))
    })
    .into_iter()
    .map(|(i, (acc, gyr))| {
        (
            i,
            RawAccGyr {
                acc: counts(acc, acc_lsb),
                temp: 0,
                gyr: counts(gyr, gyr_lsb),
            },
        )
    })
    .collect();
    let (mag_offset_us, mags) = match &s.mag {
        Some((t, v)) if !t.is_empty() => {
            // The magnetometer's clock: its first sample's phase within the 10 ms period.
            let first = t[0] - t0;
            let offset_s = first - (first * MAG_RATE_HZ).floor() / MAG_RATE_HZ;
            let offset_us = ((offset_s * 1e6).round() as u32).min(9_999);
            let offset_s = f64::from(offset_us) * 1e-6;
            let mags = on_grid(t, v, t0, offset_s, MAG_RATE_HZ, |a, b, w| a.lerp(b, w))
                .into_iter()
                .map(|(i, m)| (i, ak8963_record(m)))
                .collect();
            (offset_us, mags)
        }
        _ => (0, Vec::new()),
    };
    Stored {
        imu: imu_of(s.segment),
        config,
        records,
        mag_offset_us,
        mags,
        clipped,
    }
}

/// A field in the MPU's axes as the AK8963's 16-bit record (AK8963 x = MPU y, y = MPU x, z = −MPU z).
fn ak8963_record(m: DVec3) -> RawMag {
    let c = |v: f64| (v / MAG_UT_PER_LSB_16BIT).round().clamp(-32760.0, 32760.0) as i16;
    RawMag {
        st1: RawMag::ST1_DRDY,
        raw: [c(m.y), c(m.x), c(-m.z)],
        st2: RawMag::ST2_BITM,
    }
}

/// The values at the instants `t0 + offset + i / rate` within the source's span, each linear
/// between the two source samples around it; none where those are further apart than
/// [`GAP_PERIODS`] median intervals. An instant on a source sample takes it unchanged.
fn on_grid<T: Copy>(
    t: &[f64],
    v: &[T],
    t0: f64,
    offset_s: f64,
    rate: f64,
    lerp: impl Fn(T, T, f64) -> T,
) -> Vec<(u32, T)> {
    let (Some(&first), Some(&last)) = (t.first(), t.last()) else {
        return Vec::new();
    };
    let max_gap = GAP_PERIODS * median_interval(t).min(1.0);
    let at = |i: u64| t0 + offset_s + i as f64 / rate;
    let mut i = (((first - t0 - offset_s) * rate) - 1e-6).ceil().max(0.0) as u64;
    let mut out = Vec::new();
    let mut k = 0usize;
    while at(i) <= last + 1e-9 && i <= u64::from(u32::MAX) {
        let ti = at(i);
        while k + 1 < t.len() && t[k + 1] <= ti {
            k += 1;
        }
        let value = if (t[k] - ti).abs() < 1e-9 {
            Some(v[k])
        } else if k + 1 < t.len() && t[k + 1] - t[k] <= max_gap && t[k] <= ti {
            Some(lerp(v[k], v[k + 1], (ti - t[k]) / (t[k + 1] - t[k])))
        } else {
            None
        };
        if let Some(value) = value {
            out.push((i as u32, value));
        }
        i += 1;
    }
    out
}

/// Every slot's unit as the handshake reports it: present where a sensor is imported, its IMUs'
/// calibration the turn from the sensor's axes into the strip's.
fn units(rec: &Recording) -> Vec<UnitInfo> {
    UnitSlot::all()
        .map(|slot| {
            let imus: Vec<ImuCalibration> = slot
                .imu_ids()
                .map(|imu| {
                    rec.sensors
                        .iter()
                        .find(|s| imu_of(s.segment) == imu)
                        .map_or(ImuCalibration::IDENTITY, |s| calibration(s.to_strip_axes))
                })
                .collect();
            let present = rec.sensors.iter().any(|s| imu_of(s.segment).slot() == slot);
            if present {
                UnitInfo {
                    slot,
                    present: true,
                    unit_id: 0x494D_0000 | u32::from(slot.code()),
                    imus,
                }
            } else {
                UnitInfo::absent(slot)
            }
        })
        .collect()
}

/// `calibrated = m · raw` for all three sensors.
fn calibration(m: DMat3) -> ImuCalibration {
    let rows = [m.row(0), m.row(1), m.row(2)].map(|r| [r.x as f32, r.y as f32, r.z as f32]);
    let c = SensorCalibration {
        bias: [0.0; 3],
        matrix: rows,
    };
    ImuCalibration {
        acc: c,
        gyr: c,
        mag: c,
        mag_asa: [128; 3],
    }
}

fn session_meta(rec: &Recording, stored: &[Stored], source: ImportSource) -> SessionMeta {
    let mut strip_fingers = [None; 5];
    for s in &rec.sensors {
        if let Segment::Digit(f, _) = s.segment {
            strip_fingers[f.index()] = Some(f);
        }
    }
    let configs: Vec<(ImuId, ImuConfig)> = stored.iter().map(|s| (s.imu, s.config)).collect();
    let mut meta = SessionMeta {
        patient_pseudonym: rec.pseudonym.clone(),
        task: rec.task.clone(),
        notes: format!("Imported from {} ({}).", rec.name, rec.format),
        imu_configs: imu_config_entries(&configs),
        strip_fingers,
        side: rec.side,
        hand_length_m: rec.hand_length_mm.map(|mm| mm / 1000.0),
        hand_breadth_m: rec.hand_breadth_mm.map(|mm| mm / 1000.0),
        source: Some(SessionSource::Import(source)),
        ..SessionMeta::default()
    };
    if let Some(t) = &rec.recorded_utc {
        meta.created_utc = t.clone();
    }
    meta
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stored_rate_is_the_smallest_at_or_above_the_sources() {
        let hz = |source_hz: f64| 1000.0 / (1.0 + f64::from(stored_divider(1.0 / source_hz)));
        assert_eq!(hz(1000.0), 1000.0);
        assert_eq!(hz(100.0), 100.0);
        // Within 0.2 % above a rate, that rate (a clock error); further, the next one up.
        assert_eq!(hz(100.15), 100.0);
        assert_eq!(hz(101.0), 1000.0 / 9.0);
        assert_eq!(hz(60.0), 62.5);
        assert_eq!(hz(2000.0), 1000.0);
        assert_eq!(hz(2.0), 1000.0 / 256.0);
    }

    #[test]
    fn the_grid_takes_source_samples_unchanged_interpolates_between_and_not_across_gaps() {
        // 100 Hz with one sample 4 ms late, then a 100 ms gap.
        let mut t: Vec<f64> = (0..10).map(|k| k as f64 / 100.0).collect();
        t[5] += 0.004;
        t.extend((0..5).map(|k| 0.19 + k as f64 / 100.0));
        let v: Vec<f64> = t.iter().map(|x| 10.0 * x).collect();
        let grid = on_grid(&t, &v, 0.0, 0.0, 100.0, |a, b, w| a + (b - a) * w);
        let at = |i: u32| grid.iter().find(|(k, _)| *k == i).map(|(_, v)| *v);
        assert_eq!(at(0), Some(0.0));
        assert_eq!(at(4), Some(v[4]));
        // Slot 5 lies between the samples at 40 ms and 54 ms: a straight line stays straight.
        assert!((at(5).unwrap() - 0.5).abs() < 1e-12);
        // Nothing inside the gap (90 ms to 190 ms), the samples after it on their slots.
        assert!((10..19).all(|i| at(i).is_none()), "{grid:?}");
        assert!((at(19).unwrap() - 1.9).abs() < 1e-12 && (at(23).unwrap() - 2.3).abs() < 1e-12);
        assert_eq!(at(24), None);
        // A stream that starts later starts at its own first slot.
        let late = on_grid(&t[11..], &v[11..], -0.5, 0.0, 100.0, |a, b, w| {
            a + (b - a) * w
        });
        assert_eq!(late.first().map(|s| s.0), Some(70));
    }

    #[test]
    fn a_field_is_stored_in_the_ak8963s_axes_and_read_back_in_the_mpus() {
        let m = DVec3::new(12.3, -45.6, 7.8);
        let r = ak8963_record(m);
        let back = handmocap_core::imu::mag_to_si(&r, [128; 3]).mag_ut;
        assert!(
            (back - m).abs().max_element() <= 0.5 * MAG_UT_PER_LSB_16BIT + 1e-12,
            "{back}"
        );
    }
}
