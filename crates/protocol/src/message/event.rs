//! The events a device reports on its own ([`DeviceEvent`]) and their payload encoding. Never
//! decides what an event means for the samples (the decoder does).

#[cfg(feature = "alloc")]
use super::{MessageError, reader::Reader};
use crate::frame::Sink;
use crate::imu_id::{ImuId, UnitSlot};

/// Something the device reports on its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DeviceEvent {
    /// Streaming began; every IMU's sample indices restart at 0.
    StreamStarted { t_dev_us: u64 },
    /// Streaming ended. `next_index[imu]` is (ACC/GYR, MAG) index of the first sample *not* sent, so the
    /// host can account for losses at the very end of a stream too.
    StreamStopped {
        t_dev_us: u64,
        next_index: [(u32, u32); ImuId::COUNT],
    },
    /// A unit appeared (strip plugged in, forearm sensor linked); its `UnitInfo` follows. While
    /// streaming, `first_index[k]` is the (ACC/GYR, MAG) index of the first sample the slot's k-th
    /// IMU takes after powering up (`None` from firmware that does not send it, or not streaming).
    UnitPlugged {
        t_dev_us: u64,
        slot: UnitSlot,
        first_index: Option<[(u32, u32); 3]>,
    },
    /// A unit disappeared (strip unplugged, forearm link lost). While streaming, `next_index[k]` is the
    /// (ACC/GYR, MAG) index of the slot's k-th IMU's first sample the host will not receive: from there
    /// to the `UnitPlugged` indices, samples are lost because the unit was away.
    UnitUnplugged {
        t_dev_us: u64,
        slot: UnitSlot,
        next_index: Option<[(u32, u32); 3]>,
    },
    /// The IMU's 512-byte FIFO (or, with `mag` set, the MCU's magnetometer buffer) filled up;
    /// `lost` samples from `first_lost_index` on were never read.
    FifoOverflow {
        t_dev_us: u64,
        imu: ImuId,
        mag: bool,
        first_lost_index: u32,
        lost: u32,
    },
    /// The device's USB transmit queue was full or the link was down: it dropped whole data frames.
    TxOverflow { t_dev_us: u64, frames_dropped: u32 },
    /// The stream time at which this IMU's AK8963 took MAG sample 0, µs: sample `k` was measured at
    /// `offset_us + k × 10 ms` (the magnetometer runs on its own 100 Hz clock, 0-9 ms off the MCU's
    /// ticks). Sent after `StreamStarted` for each IMU that streams.
    MagTiming {
        t_dev_us: u64,
        imu: ImuId,
        offset_us: u32,
    },
}

mod event_code {
    pub const STREAM_STARTED: u8 = 1;
    pub const STREAM_STOPPED: u8 = 2;
    pub const UNIT_PLUGGED: u8 = 3;
    pub const UNIT_UNPLUGGED: u8 = 4;
    pub const FIFO_OVERFLOW: u8 = 5;
    pub const TX_OVERFLOW: u8 = 6;
    pub const MAG_TIMING: u8 = 7;
}

pub(super) fn encode_event<S: Sink + ?Sized>(e: &DeviceEvent, p: &mut S) {
    let (t, code) = match *e {
        DeviceEvent::StreamStarted { t_dev_us } => (t_dev_us, event_code::STREAM_STARTED),
        DeviceEvent::StreamStopped { t_dev_us, .. } => (t_dev_us, event_code::STREAM_STOPPED),
        DeviceEvent::UnitPlugged { t_dev_us, .. } => (t_dev_us, event_code::UNIT_PLUGGED),
        DeviceEvent::UnitUnplugged { t_dev_us, .. } => (t_dev_us, event_code::UNIT_UNPLUGGED),
        DeviceEvent::FifoOverflow { t_dev_us, .. } => (t_dev_us, event_code::FIFO_OVERFLOW),
        DeviceEvent::TxOverflow { t_dev_us, .. } => (t_dev_us, event_code::TX_OVERFLOW),
        DeviceEvent::MagTiming { t_dev_us, .. } => (t_dev_us, event_code::MAG_TIMING),
    };
    p.put(&t.to_le_bytes());
    p.put(&[code]);
    match *e {
        DeviceEvent::StreamStarted { .. } => {}
        DeviceEvent::StreamStopped { next_index, .. } => {
            for (a, m) in next_index {
                p.put(&a.to_le_bytes());
                p.put(&m.to_le_bytes());
            }
        }
        DeviceEvent::UnitPlugged {
            slot,
            first_index: indices,
            ..
        }
        | DeviceEvent::UnitUnplugged {
            slot,
            next_index: indices,
            ..
        } => {
            p.put(&[slot.code()]);
            if let Some(indices) = indices {
                for (a, m) in indices.iter().take(slot.imu_count()) {
                    p.put(&a.to_le_bytes());
                    p.put(&m.to_le_bytes());
                }
            }
        }
        DeviceEvent::FifoOverflow {
            imu,
            mag,
            first_lost_index,
            lost,
            ..
        } => {
            p.put(&[imu.raw()]);
            p.put(&[u8::from(mag)]);
            p.put(&first_lost_index.to_le_bytes());
            p.put(&lost.to_le_bytes());
        }
        DeviceEvent::TxOverflow { frames_dropped, .. } => p.put(&frames_dropped.to_le_bytes()),
        DeviceEvent::MagTiming { imu, offset_us, .. } => {
            p.put(&[imu.raw()]);
            p.put(&offset_us.to_le_bytes());
        }
    }
}

#[cfg(feature = "alloc")]
pub(super) fn parse_event(r: &mut Reader<'_>) -> Result<DeviceEvent, MessageError> {
    let t_dev_us = r.u64("t_dev_us")?;
    let code = r.u8("event code")?;
    Ok(match code {
        event_code::STREAM_STARTED => DeviceEvent::StreamStarted { t_dev_us },
        event_code::STREAM_STOPPED => {
            let mut next_index = [(0, 0); ImuId::COUNT];
            for n in next_index.iter_mut() {
                *n = (r.u32("next_index")?, r.u32("next_mag_index")?);
            }
            DeviceEvent::StreamStopped {
                t_dev_us,
                next_index,
            }
        }
        event_code::UNIT_PLUGGED => {
            let slot = r.slot()?;
            DeviceEvent::UnitPlugged {
                t_dev_us,
                slot,
                first_index: r.slot_indices(slot)?,
            }
        }
        event_code::UNIT_UNPLUGGED => {
            let slot = r.slot()?;
            DeviceEvent::UnitUnplugged {
                t_dev_us,
                slot,
                next_index: r.slot_indices(slot)?,
            }
        }
        event_code::FIFO_OVERFLOW => DeviceEvent::FifoOverflow {
            t_dev_us,
            imu: r.imu()?,
            mag: r.bool("mag")?,
            first_lost_index: r.u32("first_lost_index")?,
            lost: r.u32("lost")?,
        },
        event_code::TX_OVERFLOW => DeviceEvent::TxOverflow {
            t_dev_us,
            frames_dropped: r.u32("frames_dropped")?,
        },
        event_code::MAG_TIMING => DeviceEvent::MagTiming {
            t_dev_us,
            imu: r.imu()?,
            offset_us: r.u32("offset_us")?,
        },
        other => return Err(r.invalid("event code", u64::from(other))),
    })
}
