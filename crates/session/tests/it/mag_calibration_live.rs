//! The Setup screen's magnetometer calibration through the acquisition service, on the simulator
//! with the index strip magnetised since its factory calibration: collected live while the hand
//! turns, judged per sensor, saved into the local store, used by the live chain and recorded in
//! session.json, written into the strip's flash and read back, and used again at the next connection.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use glam::DVec3;

use handmocap_core::anatomy::StripPosition;
use handmocap_core::imu::{AffineCalibration, MagCalibrationVerdict};
use handmocap_protocol::{ImuId, UnitSlot};
use handmocap_session::acquisition::{
    Backend, Command, Connection, MagCalibrationCommand, Source, Status,
};
use handmocap_session::device::sim::{Pacing, ScenarioKind, SimConfig, SimTransport};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::calibration_store::CalibrationStore;

fn wait_for(backend: &Backend, what: &str, timeout_s: u64, ok: impl Fn(&Status) -> bool) -> Status {
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    loop {
        let s = backend.status();
        if ok(&s) {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {s:?}"
        );
        backend.drain_frames(|_| {});
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The index strip's sensors magnetised by 15–25 µT after the factory calibrated them.
fn config() -> SimConfig {
    let offsets = [[18.0, -12.0, 9.0], [-15.0, 6.0, 14.0], [10.0, 20.0, -8.0]];
    SimConfig {
        scenario: ScenarioKind::RotateAll,
        seed: 22,
        magnetised_sensors: StripPosition::ALL
            .into_iter()
            .zip(offsets)
            .map(|(p, o)| (ImuId::strip(1, p).unwrap(), o))
            .collect(),
        ..SimConfig::default()
    }
}

fn start(store: &CalibrationStore) -> Backend {
    let backend = Backend::start_with(None, Pacing::AsFastAsPossible);
    backend.send(Command::SetCalibrationStore(Some(store.clone())));
    backend.send(Command::Connect(Source::Sim(config())));
    wait_for(&backend, "streaming", 30, |s| {
        s.connection == Connection::Streaming
    });
    backend
}

/// The stored magnetometer calibration of `imu` in `units`.
fn mag_of(units: &[handmocap_protocol::UnitInfo], imu: ImuId) -> AffineCalibration {
    let u = units.iter().find(|u| u.slot == imu.slot()).unwrap();
    let k = u.slot.imus().iter().position(|i| *i == imu).unwrap();
    AffineCalibration::from_stored(&u.imus[k].mag).unwrap()
}

#[test]
fn a_live_magnetometer_calibration_finds_a_magnetised_strip_and_is_used_stored_and_written() {
    let dir = tempfile::tempdir().unwrap();
    let store = CalibrationStore::new(dir.path().join("calibration"));
    let truth = SimTransport::new(&config(), Pacing::AsFastAsPossible).unwrap();
    let truth = truth.unit();
    let backend = start(&store);
    let before = backend.status().units;
    let index = StripPosition::ALL.map(|p| ImuId::strip(1, p).unwrap());
    let all: Vec<ImuId> = ImuId::all()
        .filter(|i| before.iter().any(|u| u.present && u.slot == i.slot()))
        .collect();
    assert_eq!(all.len(), ImuId::COUNT);
    collect_until_every_sensor_is_good(&backend, &all, &index);
    let saved = save_into_the_store(&backend, &store, &truth, &before, &all, &index);
    a_recording_stores_the_calibration_it_used(&backend, &saved, &index);
    write_into_the_flash_of_the_index_strip(&backend);
    drop(backend);
    the_next_connection_uses_the_store(&store, &saved, &index);
}

/// Collects while the hand turns: early on the verdict asks for more turning; within the
/// scenario's minute every sensor is good, and the fits find the index strip's magnetisation.
fn collect_until_every_sensor_is_good(backend: &Backend, all: &[ImuId], index: &[ImuId; 3]) {
    backend.send(Command::MagCalibration(MagCalibrationCommand::Start(
        all.to_vec(),
    )));
    // Early on, the verdict asks for more turning.
    let early = wait_for(backend, "the first samples", 30, |s| {
        s.mag_calibration.as_ref().is_some_and(|m| {
            m.sensors.len() == ImuId::COUNT && m.sensors.iter().all(|(_, p)| p.samples > 300)
        })
    });
    let m = early.mag_calibration.unwrap();
    assert!(m.collecting);
    assert!(m.good() < all.len(), "good after 3 s of turning");
    assert!(
        m.sensors.iter().any(|(_, p)| matches!(
            p.verdict,
            MagCalibrationVerdict::NeedMoreRotation { .. }
        ) && p.message.contains("Rotate")),
        "{:?}",
        m.sensors
            .iter()
            .map(|(_, p)| &p.message)
            .collect::<Vec<_>>()
    );
    // The scenario turns the hand through all directions within its minute.
    let done = wait_for(backend, "every sensor good", 120, |s| {
        s.mag_calibration
            .as_ref()
            .is_some_and(|m| m.good() == m.sensors.len() && !m.sensors.is_empty())
    });
    let m = done.mag_calibration.unwrap();
    for (imu, p) in &m.sensors {
        let fit = p.fit.unwrap();
        let hard_iron = fit.calibration.bias_ut.length();
        println!(
            "{imu}: {:.0}% of directions, residual hard iron {hard_iron:.2} µT, field {:.1} µT",
            100.0 * p.coverage_fraction,
            fit.calibration.field_ut
        );
        // What the flash calibration missed: the magnetisation on the index strip, a factory
        // residual (0.5 µT per axis) elsewhere.
        if index.contains(imu) {
            assert!(hard_iron > 10.0, "{imu}: {hard_iron} µT");
        } else {
            assert!(hard_iron < 3.0, "{imu}: {hard_iron} µT");
        }
        assert_eq!(
            p.cells.iter().filter(|(_, hit)| *hit).count() as f64 / 100.0,
            p.coverage_fraction
        );
    }
}

/// Saves the fits: every unit's calibration is in the store and the units report it, and the
/// corrected hard iron matches the simulator's truth. Returns the units as saved.
fn save_into_the_store(
    backend: &Backend,
    store: &CalibrationStore,
    truth: &handmocap_session::device::sim::SimBaseUnit,
    before: &[handmocap_protocol::UnitInfo],
    all: &[ImuId],
    index: &[ImuId; 3],
) -> Vec<handmocap_protocol::UnitInfo> {
    backend.send(Command::MagCalibration(MagCalibrationCommand::Save));
    let saved = wait_for(backend, "saved", 30, |s| {
        s.mag_calibration
            .as_ref()
            .is_some_and(|m| m.saved.is_some())
            && s.connection == Connection::Streaming
    });
    let message = saved
        .mag_calibration
        .as_ref()
        .unwrap()
        .saved
        .clone()
        .unwrap();
    let message = message.unwrap();
    assert!(message.contains("Saved for 17 sensors"), "{message}");
    // Every unit's calibration is in the store, and the units now report it.
    assert_eq!(
        saved.calibration_store.len(),
        7,
        "{:?}",
        saved.calibration_store
    );
    let mut worst_before: f64 = 0.0;
    let mut worst_after: f64 = 0.0;
    for imu in all {
        let e = truth.true_errors(*imu).unwrap();
        let was = (mag_of(before, *imu).bias - e.mag_bias_ut).length();
        let now = (mag_of(&saved.units, *imu).bias - e.mag_bias_ut).length();
        let stored = store
            .load(
                saved
                    .units
                    .iter()
                    .find(|u| u.slot == imu.slot())
                    .unwrap()
                    .unit_id,
            )
            .unwrap()
            .unwrap();
        let k = imu.slot().imus().iter().position(|i| i == imu).unwrap();
        assert_eq!(stored.imus[k], {
            let u = saved.units.iter().find(|u| u.slot == imu.slot()).unwrap();
            u.imus[k]
        });
        println!("{imu}: hard iron off by {was:.2} µT in flash, {now:.2} µT after");
        if index.contains(imu) {
            worst_before = worst_before.max(was);
        }
        worst_after = worst_after.max(now);
        // The corrected field has the same strength in every direction.
        let cal = mag_of(&saved.units, *imu);
        let strengths: Vec<f64> = [
            DVec3::X,
            DVec3::Y,
            DVec3::Z,
            -DVec3::X,
            -DVec3::Y,
            -DVec3::Z,
        ]
        .iter()
        .map(|d| cal.apply(e.mag_gain * (*d * 50.0) + e.mag_bias_ut).length())
        .collect();
        let spread = strengths.iter().cloned().fold(f64::MIN, f64::max)
            - strengths.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread < 3.0, "{imu}: |B| spread {spread} µT");
    }
    assert!(worst_before > 15.0, "{worst_before}");
    // Beside the typical room's steel table the field changes across the centimetres the sensors
    // move while the hand turns, so the fit is good to about a microtesla, not to the noise (in a
    // uniform field: 0.3 µT).
    assert!(worst_after < 2.5, "hard iron off by up to {worst_after} µT");

    saved.units
}

/// A recording stores the calibration it used, and nothing changes the calibration meanwhile.
fn a_recording_stores_the_calibration_it_used(
    backend: &Backend,
    saved: &[handmocap_protocol::UnitInfo],
    index: &[ImuId; 3],
) {
    // A recording stores the calibration it used.
    let sessions = tempfile::tempdir().unwrap();
    backend.send(Command::StartRecording {
        root: sessions.path().to_owned(),
        meta: Box::new(SessionMeta::default()),
    });
    wait_for(backend, "recording", 30, |s| {
        s.recording.as_ref().is_some_and(|r| r.elapsed_s > 1.0)
    });
    // Nothing changes the calibration while it records.
    backend.send(Command::MagCalibration(
        MagCalibrationCommand::WriteToFlash(UnitSlot::Port(1)),
    ));
    let refused = wait_for(backend, "refused", 30, |s| {
        s.mag_calibration
            .as_ref()
            .is_some_and(|m| m.flash.is_some())
    });
    let refused = refused.mag_calibration.unwrap().flash.unwrap().unwrap_err();
    assert!(refused.contains("stop the recording first"), "{refused}");
    backend.send(Command::StopRecording);
    let s = wait_for(backend, "saved session", 30, |s| s.saved.is_some());
    let session = s.saved.unwrap().unwrap();
    let meta = SessionMeta::read(&session).unwrap();
    assert_eq!(meta.calibration_store.len(), 7);
    for imu in index {
        assert_eq!(mag_of(&meta.units, *imu), mag_of(saved, *imu));
    }
}

fn write_into_the_flash_of_the_index_strip(backend: &Backend) {
    // Into the strip's flash, read back.
    backend.send(Command::MagCalibration(
        MagCalibrationCommand::WriteToFlash(UnitSlot::Port(1)),
    ));
    let written = wait_for(backend, "written", 30, |s| {
        s.mag_calibration
            .as_ref()
            .is_some_and(|m| m.flash.as_ref().is_some_and(|f| f.is_ok()))
            && s.connection == Connection::Streaming
    });
    let written = written.mag_calibration.unwrap().flash.unwrap().unwrap();
    assert!(
        written.contains("Written into the flash of port 2"),
        "{written}"
    );
}

fn the_next_connection_uses_the_store(
    store: &CalibrationStore,
    saved: &[handmocap_protocol::UnitInfo],
    index: &[ImuId; 3],
) {
    // The next connection uses the store without being asked.
    let again = start(store);
    let s = again.status();
    assert_eq!(s.calibration_store.len(), 7);
    for imu in index {
        assert_eq!(mag_of(&s.units, *imu), mag_of(saved, *imu));
    }
    assert_eq!(s.calibration_store_error, None);
}
