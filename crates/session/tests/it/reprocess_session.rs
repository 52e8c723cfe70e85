//! Re-deriving orientations from a recorded session: online reprocessing reproduces the live pipeline
//! sample by sample, the offline estimator is more accurate than the online one against the simulator's
//! truth, and progress is reported from 0 to 1.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::sync::Mutex;

use handmocap_core::fusion::FilterParams;
use handmocap_core::pipeline::Pipeline;
use handmocap_protocol::{ImuConfig, ImuId};
use handmocap_session::broad::error_angles;
use handmocap_session::derive::reprocess::{ReprocessMode, reprocess_orientations};
use handmocap_session::device::sim::{ScenarioKind, SimConfig};
use handmocap_session::recording::replay_raw_log;

#[test]
fn offline_reprocessing_beats_online_and_online_reprocessing_equals_live() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 9,
        record_truth: true,
        ..SimConfig::default()
    };
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let rec = common::record_session(dir.path(), &config, 30.0);
    let unit = rec.sim.as_ref().unwrap().unit();
    let truth = unit.truth().unwrap();

    let seen = Mutex::new(Vec::new());
    let progress = |f: f64| seen.lock().unwrap().push(f);
    let params = FilterParams::default();
    let online =
        reprocess_orientations(dir.path(), ReprocessMode::Online, &params, &progress).unwrap();
    let offline =
        reprocess_orientations(dir.path(), ReprocessMode::Offline, &params, &progress).unwrap();
    let seen = seen.into_inner().unwrap();
    assert!(
        seen.windows(2).filter(|w| w[1] < w[0]).count() <= 1,
        "progress went back: {seen:?}"
    );
    assert_eq!(seen.last().copied(), Some(1.0));
    assert_eq!(online.len(), ImuId::COUNT);

    // Online reprocessing equals the live pipeline (replayed from the same bytes) for every sample.
    let mut live = Pipeline::new(&configs, &rec.snapshot.units, &params).unwrap();
    let mut live_quats = vec![Vec::new(); ImuId::COUNT];
    replay_raw_log(&dir.path().join("raw.hmlog"), &mut |item| {
        live.push(&item, &mut |u| {
            live_quats[u.imu.index()].push((u.index, u.world_from_sensor))
        });
    });
    for o in &online {
        let imu = o.imu.unwrap();
        assert_eq!(o.samples.len(), live_quats[imu.index()].len());
        for (a, b) in o.samples.iter().zip(&live_quats[imu.index()]) {
            assert_eq!(a.0, b.0);
            assert_eq!(a.1, b.1, "{imu} sample {}", a.0);
        }
    }

    // Against the truth, after the first 5 s: offline must be better than online.
    let rms = |set: &[handmocap_session::derive::reprocess::ImuOrientations]| {
        let (mut sum, mut n) = (0.0, 0usize);
        for o in set {
            let imu = o.imu.unwrap();
            let seg = unit.segment_of(imu).unwrap();
            let mount = unit.true_segment_from_sensor(imu).unwrap();
            for &(index, q) in o.samples.iter().filter(|(i, _)| i % 10 == 0 && *i >= 5000) {
                let Some(row) = truth.rows.get((index / 10) as usize) else {
                    continue;
                };
                let e = error_angles(q, row.world_from_segment[seg] * mount);
                sum += e.total_rad.powi(2);
                n += 1;
            }
        }
        (sum / n as f64).sqrt().to_degrees()
    };
    let (on, off) = (rms(&online), rms(&offline));
    println!("total RMSE against truth: online {on:.3}°, offline {off:.3}°");
    assert!(off < on, "offline {off} not better than online {on}");
}

#[test]
fn a_session_spills_outside_itself_block_reads_equal_the_whole_and_nothing_is_left_behind() {
    use handmocap_session::derive::spill::Spill;
    use handmocap_session::device::sim::FaultPlan;
    use handmocap_session::recording::{SessionMeta, summarize};

    let dir = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    // A USB drop splits every IMU's record into two runs.
    let config = SimConfig {
        faults: FaultPlan::parse("usb-drop@1.0-1.3").unwrap(),
        ..SimConfig::default()
    };
    common::record_session(dir.path(), &config, 3.0);
    let before: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let meta = SessionMeta::read(dir.path()).unwrap();
    let summary = summarize(dir.path()).unwrap();
    let spill = Spill::create_in(dir.path(), &meta, root.path()).unwrap();
    assert_eq!(spill.imus.len(), ImuId::COUNT);
    for imu in &spill.imus {
        let (rows, mags) = imu.counts();
        let s = summary
            .imus
            .iter()
            .find(|s| usize::from(s.id) == imu.imu.index())
            .unwrap();
        // Every magnetometer sample; the ACC/GYR rows are the stream's slots the chip's samples
        // cover (its clock within 1 % of nominal, a slot more or less at each run's ends).
        assert_eq!(mags, s.mag_samples, "{:?}", imu.imu);
        assert!(
            (rows as f64 - s.acc_samples as f64).abs() <= 0.01 * s.acc_samples as f64 + 4.0,
            "{:?}: {rows} rows of {} samples",
            imu.imu,
            s.acc_samples
        );
        // Runs follow the sample indices and cover every row.
        assert_eq!(imu.runs.len(), 2, "{:?}: {:?}", imu.imu, imu.runs);
        assert_eq!(imu.runs.iter().map(|r| r.rows).sum::<u64>(), rows);
        let (whole, whole_mag) = imu.load().unwrap();
        let mut block = Vec::new();
        for run in &imu.runs {
            imu.read_rows(run.first_row..run.first_row + run.rows, &mut block)
                .unwrap();
            for (k, r) in block.iter().enumerate() {
                assert_eq!(r.sample.index, run.first_index + k as u32);
                assert_eq!(r.sample, whole[run.first_row as usize + k]);
            }
        }
        // Each MAG sample goes with the first row at or after its time (a row per ms, a MAG
        // sample per 10 ms): all are paired but those after the last row.
        assert_eq!(whole_mag.len() as u64, mags);
        let mut paired = Vec::new();
        imu.for_each_row(&mut |r| {
            if let Some(m) = r.mag_ut {
                paired.push((r.sample.t_s, m));
            }
        })
        .unwrap();
        assert!(
            paired.len() as u64 <= mags && paired.len() as u64 + 3 >= mags,
            "{} of {mags} paired",
            paired.len()
        );
        for (t_s, m) in &paired {
            // (Quantised readings repeat, so the source is any sample of that value and time.)
            assert!(
                whole_mag
                    .iter()
                    .any(|w| w.mag_ut == *m && w.t_s <= *t_s && *t_s - w.t_s < 1.5e-3),
                "the MAG field paired with the row at {t_s} s was not measured just before it"
            );
        }
    }
    let spilled: Vec<_> = std::fs::read_dir(root.path()).unwrap().collect();
    assert_eq!(spilled.len(), 1, "one spill directory while in use");
    drop(spill);
    assert_eq!(
        std::fs::read_dir(root.path()).unwrap().count(),
        0,
        "the spill is removed when done"
    );
    let after: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "the session directory is only read");
}

#[test]
fn an_angle_rate_above_the_sample_rate_repeats_samples_and_leaves_no_instant_empty() {
    use handmocap_core::anatomy::Segment;
    use handmocap_core::kinematics::KinematicsOptions;
    use handmocap_session::derive::angles::session_angles;

    let dir = tempfile::tempdir().unwrap();
    common::record_session(dir.path(), &SimConfig::default(), 2.0);
    // 2.5 instants per 1 kHz sample: each sample is read by two or three instants.
    let series = session_angles(
        dir.path(),
        ReprocessMode::Online,
        2500.0,
        &KinematicsOptions::plain(),
        &|_| {},
    )
    .unwrap();
    assert!(series.t_s.len() > 4900, "{}", series.t_s.len());
    let empty: Vec<f64> = series
        .world_from_segment
        .iter()
        .zip(&series.t_s)
        .filter(|(row, _)| row[Segment::Hand].is_none())
        .map(|(_, t)| *t)
        .collect();
    assert!(empty.is_empty(), "instants without the hand: {empty:?}");
}
