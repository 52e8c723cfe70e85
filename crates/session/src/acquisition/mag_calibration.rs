//! The device thread's side of the Setup screen's magnetometer calibration and of the local
//! calibration store: the store's calibrations replace the units' flash contents at connection, a
//! calibration taken live (its samples collected by processing, which sees them corrected by the
//! calibration in use) is composed with that calibration, saved into the store and put into the
//! live chain, and can be written into the unit's own flash.
//!
//! The store's calibrations are recorded in `Status::calibration_store` and in every recording's
//! and live chain's `SessionMeta::calibration_store`, so a re-plug keeps them.
//! `Command::MagCalibration` starts and stops collection in processing (progress in
//! `Status::mag_calibration`). None of it runs while a recording does; a flash write stops the
//! stream and is read back by a handshake.

use std::time::Duration;

use super::processing::Work;
use super::status::MagCalibrationStatus;
use super::{DeviceThread, MagCalibrationCommand};
use crate::recording::session::StoredCalibrationUse;
use handmocap_core::imu::{ImuCalibrationSet, LiveMagProgress};
use handmocap_protocol::{ImuId, UnitInfo, UnitSlot};

/// What the Setup screen shows of a calibration besides its progress.
#[derive(Clone, Debug, Default)]
pub(super) struct MagOutcome {
    /// A calibration was started and neither discarded nor saved since.
    active: bool,
    saved: Option<Result<String, String>>,
    flash: Option<Result<String, String>>,
}

impl MagOutcome {
    /// The status to publish, with processing's progress `view`.
    pub(super) fn status(
        &self,
        view: Option<&(bool, Vec<(ImuId, LiveMagProgress)>)>,
    ) -> Option<MagCalibrationStatus> {
        if !self.active && self.saved.is_none() && self.flash.is_none() {
            return None;
        }
        let (collecting, sensors) = match (self.active, view) {
            (true, Some((c, s))) => (*c, s.clone()),
            _ => (false, Vec::new()),
        };
        Some(MagCalibrationStatus {
            collecting,
            sensors,
            saved: self.saved.clone(),
            flash: self.flash.clone(),
        })
    }
}

/// Why a calibration cannot change while a recording runs.
const NOT_WHILE_RECORDING: &str =
    "stop the recording first: a calibration restarts the stream, and a recording keeps one";

impl DeviceThread {
    /// Replaces the calibration of every unit the store has one for; remembers which.
    pub(super) fn use_store(&mut self, units: &mut [UnitInfo]) {
        self.store_uses.clear();
        let mut error = None;
        if let Some(store) = &self.store {
            for u in units.iter_mut().filter(|u| u.present) {
                match store.load(u.unit_id) {
                    Ok(Some(stored)) if stored.imus.len() == u.imus.len() => {
                        u.imus.clone_from(&stored.imus);
                        self.store_uses.push(StoredCalibrationUse {
                            unit_id: u.unit_id,
                            created_utc: stored.created_utc,
                            note: stored.note,
                            imus: stored.imus,
                        });
                    }
                    Ok(Some(stored)) => {
                        error = Some(format!(
                            "the stored calibration of unit {:08X} is for {} sensors, the unit has \
                             {}: its flash calibration is used",
                            u.unit_id,
                            stored.imus.len(),
                            u.imus.len()
                        ));
                    }
                    Ok(None) => {}
                    Err(e) => error = Some(format!("{e}: the unit's flash calibration is used")),
                }
            }
        }
        self.set(|s| s.calibration_store_error = error);
    }

    pub(super) fn mag_calibration(&mut self, command: MagCalibrationCommand) {
        match command {
            MagCalibrationCommand::Start(imus) => {
                self.mag.saved = None;
                self.mag.flash = None;
                if self.recorder.is_some() {
                    self.mag.saved = Some(Err(NOT_WHILE_RECORDING.into()));
                    return;
                }
                self.mag.active = true;
                self.queue.control(Work::MagCollect(Some(imus)));
            }
            MagCalibrationCommand::Stop => self.queue.control(Work::MagCollect(Some(Vec::new()))),
            MagCalibrationCommand::Discard => {
                self.mag = MagOutcome::default();
                self.queue.control(Work::MagCollect(None));
            }
            MagCalibrationCommand::Save => {
                let outcome = self.save_mag_calibration();
                if outcome.is_ok() {
                    self.mag.active = false;
                    self.queue.control(Work::MagCollect(None));
                }
                self.mag.saved = Some(outcome);
            }
            MagCalibrationCommand::WriteToFlash(slot) => {
                self.mag.flash = Some(self.write_to_flash(slot));
            }
        }
    }

    /// Composes every good result with the calibration its samples were corrected by, saves each
    /// unit's into the store and restarts the live chain with them.
    fn save_mag_calibration(&mut self) -> Result<String, String> {
        if self.recorder.is_some() {
            return Err(NOT_WHILE_RECORDING.into());
        }
        let Some(store) = self.store.clone() else {
            return Err("there is no calibration store (set HOME or XDG_CONFIG_HOME)".into());
        };
        // Everything received so far is in the results.
        self.queue.flush(Duration::from_secs(2));
        let sensors = match &super::status::lock(&self.view).mag {
            Some((_, s)) => s.clone(),
            None => return Err("no magnetometer calibration is being taken".into()),
        };
        let Some(conn) = &mut self.conn else {
            return Err("connect a base unit first".into());
        };
        let (mut kept, mut files) = (0, Vec::new());
        for unit in conn.snapshot.units.iter_mut().filter(|u| u.present) {
            let mut cals = unit.imus.clone();
            let mut changed = Vec::new();
            for (imu, cal) in unit.slot.imus().into_iter().zip(cals.iter_mut()) {
                let Some(fit) = sensors
                    .iter()
                    .find(|(i, p)| *i == imu && p.is_good())
                    .and_then(|(_, p)| p.fit)
                else {
                    continue;
                };
                // The samples were corrected by what the channel used: the stored calibration as
                // `ImuCalibrationSet` reads it (a damaged part as identity).
                let used = ImuCalibrationSet::from_stored(cal).mag;
                let Some(composed) = used.followed_by(&fit.calibration) else {
                    continue;
                };
                cal.mag = composed.to_stored();
                changed.push(format!(
                    "{}: hard iron {:.1} µT, field {:.1} µT, {:.1}% residual, {:.0}% of directions",
                    imu.label(),
                    fit.calibration.bias_ut.length(),
                    fit.calibration.field_ut,
                    100.0 * fit.quality.residual_rms_fraction,
                    100.0 * fit.quality.coverage_fraction
                ));
            }
            if changed.is_empty() {
                continue;
            }
            let note = format!(
                "magnetometer calibration in the app ({})",
                changed.join("; ")
            );
            let path = store
                .save(unit.unit_id, &cals, &note)
                .map_err(|e| e.to_string())?;
            let created_utc = store
                .load(unit.unit_id)
                .ok()
                .flatten()
                .map(|s| s.created_utc)
                .unwrap_or_default();
            unit.imus.clone_from(&cals);
            self.store_uses.retain(|u| u.unit_id != unit.unit_id);
            self.store_uses.push(StoredCalibrationUse {
                unit_id: unit.unit_id,
                created_utc,
                note,
                imus: cals,
            });
            kept += changed.len();
            files.push(path);
        }
        if kept == 0 {
            return Err(
                "no sensor's calibration is good yet: keep turning the hand slowly through all \
                 directions"
                    .into(),
            );
        }
        let units = conn.snapshot.units.clone();
        self.set(|s| s.units = units);
        let not_good = sensors.len() - kept;
        let setup = self.setup.clone();
        let applied = self.apply(setup);
        self.set(|s| s.applied = Some(applied));
        Ok(format!(
            "Saved for {kept} sensor{}{} in {}. The live view uses it from now on, and recordings \
             store it in session.json.",
            if kept == 1 { "" } else { "s" },
            if not_good > 0 {
                format!(" ({not_good} not good enough kept their calibration)")
            } else {
                String::new()
            },
            files
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    }

    /// Writes the calibration the unit in `slot` uses into its flash (the stream stops for it).
    fn write_to_flash(&mut self, slot: UnitSlot) -> Result<String, String> {
        if self.recorder.is_some() {
            return Err(NOT_WHILE_RECORDING.into());
        }
        let Some(mut conn) = self.conn.take() else {
            return Err("connect a base unit first".into());
        };
        let Some(unit) = conn
            .snapshot
            .units
            .iter()
            .find(|u| u.slot == slot && u.present)
            .cloned()
        else {
            self.conn = Some(conn);
            return Err(format!("there is no unit on {}", slot.label()));
        };
        // The base unit refuses to program flash while it streams.
        if conn.link.is_connected() && conn.link.is_streaming() {
            let _ = conn.link.stop(&mut |i| self.on_item(&i));
        }
        let written = conn
            .link
            .write_calibration(slot, unit.imus.clone(), &mut |i| self.on_item(&i))
            .map_err(|e| e.to_string())
            // Read back what the unit now reports.
            .and_then(|()| {
                let again = conn
                    .link
                    .handshake(&mut |i| self.on_item(&i))
                    .map_err(|e| format!("it did not answer after writing: {e}"))?;
                match again.units.iter().find(|u| u.slot == slot) {
                    Some(u) if u.imus == unit.imus => Ok(()),
                    _ => Err("it reports other values after writing".to_owned()),
                }
            });
        self.conn = Some(conn);
        let setup = self.setup.clone();
        let applied = self.apply(setup);
        self.set(|s| s.applied = Some(applied));
        written
            .map(|()| {
                format!(
                    "Written into the flash of {} (unit {:08X}): it carries this calibration to \
                     any base unit and PC.",
                    slot.label(),
                    unit.unit_id
                )
            })
            .map_err(|e| format!("{} kept its flash as it was: {e}", slot.label()))
    }
}
