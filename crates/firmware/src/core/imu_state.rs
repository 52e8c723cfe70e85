//! One IMU's state in the firmware: its configuration, the index of every sample it has taken and
//! sent, and its buffer of magnetometer samples. Never talks to the chip.

use handmocap_protocol::{ImuConfig, RawMag};

use super::MAG_BUFFER;

/// The firmware's state of one IMU.
#[derive(Clone, Copy, Debug)]
pub(super) struct Imu {
    pub(super) config: ImuConfig,
    /// WHO_AM_I and the AK8963 answered at the last initialisation.
    pub(super) chip: bool,
    pub(super) seq: u16,
    /// The chip's sample period in ticks, and every how many of its records the configured rate keeps
    /// (`mpu9250::chip_divider`).
    pub(super) chip_period: u64,
    pub(super) ratio: u32,
    /// The chip's index of the next FIFO record to be read (one per `chip_period` ticks).
    pub(super) next_record: u32,
    pub(super) mags: [RawMag; MAG_BUFFER],
    pub(super) mag_head: usize,
    pub(super) mag_len: usize,
    pub(super) mag_first_index: u32,
    pub(super) next_mag_index: u32,
    pub(super) mag_overflow: Option<(u32, u32)>,
    /// A magnetometer measurement's sample tick and index: measurement `k` is in the record of tick
    /// `tick + 10 (k − index)`. Set from the first measurement after a (re)start.
    pub(super) mag_ref: Option<(u64, u32)>,
    /// The last read: the ticks sampled by then and the record and magnetometer counts after it.
    /// What was lost since is counted from it at the nominal rate, so a chip whose clock runs off
    /// by ε miscounts by ε of the time since that read, not of the whole stream.
    pub(super) read_at: (u64, u32, u32),
}

impl Imu {
    pub(super) const NEW: Imu = Imu {
        config: ImuConfig {
            enabled: true,
            rate_divider: 0,
            dlpf: handmocap_protocol::Dlpf::Hz184,
            acc_range: handmocap_protocol::AccRange::G8,
            gyr_range: handmocap_protocol::GyrRange::Dps2000,
        },
        chip: false,
        seq: 0,
        chip_period: 1,
        ratio: 1,
        next_record: 0,
        mags: [RawMag {
            st1: 0,
            raw: [0; 3],
            st2: 0,
        }; MAG_BUFFER],
        mag_head: 0,
        mag_len: 0,
        mag_first_index: 0,
        next_mag_index: 0,
        mag_overflow: None,
        mag_ref: None,
        read_at: (0, 0, 0),
    };

    pub(super) fn set_config(&mut self, config: ImuConfig) {
        self.config = config;
        let (div, ratio) = crate::mpu9250::chip_divider(config.rate_divider);
        self.chip_period = 1 + u64::from(div);
        self.ratio = ratio;
    }

    /// The configured sample index of a chip record index, rounded up (the first kept record at or
    /// after it).
    pub(super) fn index_of_record(&self, record: u32) -> u32 {
        record.div_ceil(self.ratio)
    }

    /// Chip records taken at stream ticks before `tick`.
    pub(super) fn records_before(&self, tick: u64) -> u32 {
        tick.div_ceil(self.chip_period) as u32
    }

    /// Chip records taken at stream ticks before `tick`, counted on from the last read.
    pub(super) fn records_since_read(&self, tick: u64) -> u32 {
        let (at, records, _) = self.read_at;
        let since = self.records_before(tick.max(at)) - self.records_before(at);
        records.wrapping_add(since)
    }

    /// Magnetometer measurements whose records are at stream ticks before `tick`, counted on from
    /// the last read.
    pub(super) fn mags_since_read(&self, tick: u64) -> u32 {
        let (at, _, mags) = self.read_at;
        let since = self
            .mags_before(tick.max(at))
            .saturating_sub(self.mags_before(at));
        mags.wrapping_add(since)
    }

    /// Notes a read that has taken every record of the ticks before `ticks_sampled`.
    pub(super) fn note_read(&mut self, ticks_sampled: u64) {
        self.read_at = (ticks_sampled, self.next_record, self.next_mag_index);
    }

    /// Index of the next ACC/GYR sample the host gets.
    pub(super) fn next_index(&self) -> u32 {
        self.index_of_record(self.next_record)
    }

    /// Magnetometer measurements whose records are at stream ticks before `tick`.
    pub(super) fn mags_before(&self, tick: u64) -> u32 {
        match self.mag_ref {
            Some((t0, j0)) if tick > t0 => j0 + (tick - t0).div_ceil(10) as u32,
            Some((t0, j0)) => j0.saturating_sub(((t0 - tick) / 10) as u32),
            // Not seen yet: counted as if measuring on the tens of milliseconds.
            None => (tick / 10) as u32,
        }
    }

    pub(super) fn first_unread_mag(&self) -> u32 {
        if self.mag_len == 0 {
            self.next_mag_index
        } else {
            self.mag_first_index
        }
    }

    /// Restarts the indices at stream tick `tick`; returns the ACC/GYR and MAG samples that will never be
    /// read (slots skipped while the unit was away plus what its FIFO and buffer still held). The
    /// indices go on from the stream tick's slots, never back (a chip whose clock ran fast may be
    /// ahead of them).
    pub(super) fn resume_at(&mut self, tick: u64) -> (u64, u64) {
        let acc_slot = self
            .index_of_record(self.records_before(tick))
            .max(self.next_index());
        let mag_slot = self.mags_before(tick).max(self.first_unread_mag());
        let lost_acc = u64::from(acc_slot.saturating_sub(self.next_index()));
        let lost_mag = u64::from(mag_slot.saturating_sub(self.first_unread_mag()));
        self.next_record = acc_slot * self.ratio;
        self.next_mag_index = mag_slot;
        self.mag_first_index = mag_slot;
        self.mag_head = 0;
        self.mag_len = 0;
        self.mag_overflow = None;
        self.note_read(tick);
        (lost_acc, lost_mag)
    }

    /// A measurement found in the record of stream tick `tick`, into the MCU's buffer (or counted as
    /// lost when it is full).
    /// Returns the magnetometer's timing reference when this measurement set it.
    pub(super) fn push_mag(&mut self, tick: u64, mag: RawMag) -> Option<(u64, u32)> {
        let index = self.next_mag_index;
        let new_ref = self.mag_ref.is_none().then_some((tick, index));
        self.mag_ref.get_or_insert((tick, index));
        self.next_mag_index = index.wrapping_add(1);
        if self.mag_len < MAG_BUFFER && self.mag_overflow.is_none() {
            if self.mag_len == 0 {
                self.mag_first_index = index;
            }
            self.mags[(self.mag_head + self.mag_len) % MAG_BUFFER] = mag;
            self.mag_len += 1;
        } else {
            self.mag_overflow.get_or_insert((index, 0)).1 += 1;
        }
        new_ref
    }
}
