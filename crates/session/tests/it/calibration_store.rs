//! A calibration made in the app is kept in the local store by unit ID, overrides the unit's flash
//! contents, and can be written back to the strip, after which the unit itself reports it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_protocol::{ImuCalibration, UnitSlot};
use handmocap_session::device::link::Link;
use handmocap_session::device::sim::{Pacing, SimConfig, SimTransport};
use handmocap_session::recording::calibration_store::CalibrationStore;

#[test]
fn a_stored_calibration_overrides_the_flash_and_can_be_written_back_to_the_strip() {
    let dir = tempfile::tempdir().unwrap();
    let store = CalibrationStore::new(dir.path());
    let mut link =
        Link::new(SimTransport::new(&SimConfig::default(), Pacing::AsFastAsPossible).unwrap());
    let snapshot = link.handshake(&mut |_| {}).unwrap();
    let strip = snapshot
        .units
        .iter()
        .find(|u| u.slot == UnitSlot::Port(1))
        .unwrap()
        .clone();
    assert!(strip.present && strip.imus.len() == 3);

    let mut new_cal: Vec<ImuCalibration> = strip.imus.clone();
    new_cal[0].gyr.bias = [0.011, -0.022, 0.033];
    store
        .save(strip.unit_id, &new_cal, "gyroscope bias from rest")
        .unwrap();
    assert!(store.load(0x1234_5678).unwrap().is_none());

    let mut units = snapshot.units.clone();
    let applied = store.apply(&mut units).unwrap();
    assert_eq!(applied, vec![strip.unit_id]);
    let overridden = units.iter().find(|u| u.slot == UnitSlot::Port(1)).unwrap();
    assert_eq!(overridden.imus[0].gyr.bias, [0.011, -0.022, 0.033]);

    link.write_calibration(UnitSlot::Port(1), new_cal.clone(), &mut |_| {})
        .unwrap();
    let again = link.handshake(&mut |_| {}).unwrap();
    let written = again
        .units
        .iter()
        .find(|u| u.slot == UnitSlot::Port(1))
        .unwrap();
    assert_eq!(written.imus, new_cal);

    // A damaged store file is an error that names the file, not a panic.
    let path = store.save(strip.unit_id, &new_cal, "x").unwrap();
    std::fs::write(&path, "{ not json").unwrap();
    let err = store.load(strip.unit_id).unwrap_err().to_string();
    assert!(err.contains(&path.display().to_string()), "{err}");
}
