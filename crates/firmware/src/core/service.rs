//! The 1 kHz service while streaming: strips plugged and powered up, every [`POLL_TICKS`] the FIFO
//! reads into data frames with the magnetometer's records, their timing and overflow events.
//! Never decides how frames reach the host.

use handmocap_protocol::frame::MAX_FRAME;
use handmocap_protocol::message::{FIFO_RECORD_LEN, MAG_RECORD_LEN, MAX_MAGS_PER_FRAME};
use handmocap_protocol::{DeviceEvent, DeviceMessageRef, ImuId, RawMag, UnitSlot};

use super::{FIFO_RECORDS, Firmware, MAG_BUFFER, POLL_TICKS, POWER_UP_TICKS, TX_DATA_LIMIT};
use crate::hal::{Board, Discard, FrameMeta};
use crate::mpu9250::FIFO_RECORD;

/// Which read of every FIFO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Poll {
    /// Every [`POLL_TICKS`] while streaming.
    Periodic,
    /// The last, at stream stop.
    Final,
}

/// What one FIFO read found, held until its frame is sent.
#[derive(Clone, Copy, Debug)]
struct FifoRead {
    t_dev_us: u64,
    first_index: u32,
    records: [u8; FIFO_RECORDS * FIFO_RECORD_LEN],
    n: usize,
    overflow: Option<(u32, u32)>,
}

impl FifoRead {
    const EMPTY: FifoRead = FifoRead {
        t_dev_us: 0,
        first_index: 0,
        records: [0; FIFO_RECORDS * FIFO_RECORD_LEN],
        n: 0,
        overflow: None,
    };
}

impl<B: Board> Firmware<B> {
    pub(super) fn start_stream(&mut self) {
        self.streaming = true;
        self.stream_tick = 0;
        // Stamped by the first tick, when the chips take sample 0.
        self.stream_start_us = self.board.now_us();
        self.start_due = true;
        self.timing_due = true;
        for imu in ImuId::all() {
            let state = &mut self.imus[imu.index()];
            state.seq = 0;
            state.mag_ref = None;
            state.next_record = 0;
            state.next_mag_index = 0;
            state.mag_len = 0;
            state.resume_at(0);
            if self.imu_active(imu) {
                self.mpu(imu).start();
            }
        }
    }

    pub(super) fn stop_stream(&mut self) {
        // Send what is still in the FIFOs (the chips sampled up to the tick before this one), then say
        // where every IMU stopped.
        self.poll_fifos(Poll::Final, self.stream_tick);
        for imu in ImuId::all() {
            if self.imu_active(imu) {
                self.mpu(imu).stop();
            }
        }
        self.streaming = false;
        let mut next_index = [(0, 0); ImuId::COUNT];
        for imu in ImuId::all() {
            if self.unit_running(imu.slot()) {
                let s = &self.imus[imu.index()];
                next_index[imu.index()] = (s.next_index(), s.next_mag_index);
            }
        }
        self.flush_tx_overflow();
        let t_dev_us = self.board.now_us();
        self.event(DeviceEvent::StreamStopped {
            t_dev_us,
            next_index,
        });
    }

    /// Start of a tick: strips plugged and unplugged (presence lines) and strips whose power-up time
    /// is over. While idle, new strips are found when the host asks (GetInfo).
    pub fn tick_start(&mut self) {
        if !self.streaming {
            return;
        }
        if core::mem::take(&mut self.start_due) {
            // Stream time 0: this tick, whose samples are the stream's first.
            self.stream_start_us = self.board.now_us();
            let t_dev_us = self.stream_start_us;
            self.event(DeviceEvent::StreamStarted { t_dev_us });
        }
        let tick = self.stream_tick;
        for port in 0..UnitSlot::STRIP_PORTS {
            let slot = UnitSlot::Port(port);
            let present = self.board.present(port);
            let Some(unit) = self.units[usize::from(port)].as_mut() else {
                continue;
            };
            if !present && unit.connected {
                unit.connected = false;
                if unit.running {
                    self.stop_unit(slot);
                }
            } else if present && !unit.connected {
                unit.connected = true;
                if unit.power_on {
                    unit.power_up_at_tick = Some(tick + POWER_UP_TICKS);
                }
            } else if unit.power_up_at_tick.is_some_and(|t| t <= tick) {
                self.start_unit(slot);
            }
        }
    }

    /// End of a tick, after the IMUs sampled: every [`POLL_TICKS`] the FIFO reads (the first of a
    /// stream sends the MagTiming events first). Advances the stream tick.
    pub fn tick_end(&mut self) {
        if !self.streaming {
            return;
        }
        let tick = self.stream_tick;
        if tick % POLL_TICKS == POLL_TICKS - 1 {
            self.poll_fifos(Poll::Periodic, tick + 1);
        }
        self.stream_tick += 1;
    }

    /// One tick on a board whose IMUs sample on their own (start and end back to back).
    pub fn tick(&mut self) {
        self.tick_start();
        self.tick_end();
    }

    /// When a magnetometer took MAG sample `index`: the record of stream tick `tick`, so sample 0 at
    /// `tick − 10 × index` ms (sent before the first data frame that carries its samples).
    fn send_mag_timing(&mut self, imu: ImuId, tick: u64, index: u32) {
        let offset_ms = tick.saturating_sub(10 * u64::from(index));
        self.event(DeviceEvent::MagTiming {
            t_dev_us: self.stream_start_us,
            imu,
            offset_us: (offset_ms * 1000) as u32,
        });
    }

    /// Reads every FIFO into data frames; the chips have sampled every tick before `ticks_sampled`.
    /// [`Poll::Final`] ignores back-pressure and also sends every buffered magnetometer sample (stream
    /// stop).
    fn poll_fifos(&mut self, poll: Poll, ticks_sampled: u64) {
        let final_read = poll == Poll::Final;
        // Start each round at another IMU so back-pressure does not always starve the same ones.
        let first = (self.stream_tick / POLL_TICKS) as usize;
        let order =
            (0..ImuId::COUNT).filter_map(|k| ImuId::new(((first + k) % ImuId::COUNT) as u8));
        if core::mem::take(&mut self.timing_due) {
            // The stream's first read: every FIFO is read, in IMU order, before any data frame is
            // sent, so the MagTiming events of the magnetometers that have measured come first.
            let mut reads = [FifoRead::EMPTY; ImuId::COUNT];
            for imu in ImuId::all() {
                if self.imu_active(imu) {
                    reads[imu.index()] = self.read_fifo(imu, ticks_sampled);
                }
            }
            for imu in order {
                if self.imu_active(imu) {
                    self.send_read(imu, &reads[imu.index()]);
                }
            }
            return;
        }
        for imu in order {
            if !self.imu_active(imu) {
                continue;
            }
            // Back-pressure: leave the FIFO alone while the queue cannot take a full frame.
            if !final_read && self.tx.pending() + MAX_FRAME > TX_DATA_LIMIT {
                continue;
            }
            loop {
                let read = self.read_fifo(imu, ticks_sampled);
                self.send_read(imu, &read);
                if !(final_read && self.imus[imu.index()].mag_len > 0) {
                    break;
                }
            }
        }
    }

    /// One FIFO read: the records the configured rate keeps, the magnetometer measurements into the
    /// MCU's buffer, and what an overflow lost.
    fn read_fifo(&mut self, imu: ImuId, ticks_sampled: u64) -> FifoRead {
        let mut raw = [0u8; 1 + FIFO_RECORDS * FIFO_RECORD];
        let mut read = FifoRead::EMPTY;
        read.t_dev_us = self.board.now_us();
        let mut mpu = self.mpu(imu);
        let n = (mpu.fifo_count() / FIFO_RECORD).min(FIFO_RECORDS);
        if n > 0 {
            mpu.read_fifo(n, &mut raw);
        }
        // After the read: an overflow that came while reading is caught too.
        let overflowed = mpu.int_status() & crate::mpu9250::bits::FIFO_OFLOW_INT != 0;
        if overflowed {
            mpu.reset_fifo();
        }
        let s = &mut self.imus[imu.index()];
        read.first_index = s.next_index();
        let mut timing = None;
        for rec in raw[1..=n * FIFO_RECORD].chunks_exact(FIFO_RECORD) {
            let record = s.next_record;
            s.next_record = s.next_record.wrapping_add(1);
            if record.is_multiple_of(s.ratio) {
                let at = read.n * FIFO_RECORD_LEN;
                read.records[at..at + FIFO_RECORD_LEN].copy_from_slice(&rec[..FIFO_RECORD_LEN]);
                read.n += 1;
            }
            let mut mag = [0u8; MAG_RECORD_LEN];
            mag.copy_from_slice(&rec[FIFO_RECORD_LEN..]);
            if mag[0] & crate::mpu9250::ak8963::ST1_DRDY != 0 {
                let tick = u64::from(record) * s.chip_period;
                if let Some(r) = s.push_mag(tick, RawMag::from_bytes(&mag)) {
                    timing = Some(r);
                }
            }
        }
        if overflowed {
            // Records were not written from the FIFO's filling to its reset, nor the measurements in
            // them: the nominal sample clock since the last read says how many (a chip's clock off
            // by ε miscounts by ε of that time only).
            let produced = s.records_since_read(ticks_sampled);
            if produced > s.next_record {
                let first_lost = s.next_index();
                s.next_record = produced.next_multiple_of(s.ratio);
                let lost = s.next_index() - first_lost;
                if lost > 0 {
                    read.overflow = Some((first_lost, lost));
                }
            }
            let mags = s.mags_since_read(ticks_sampled);
            if mags > s.next_mag_index {
                let (first, lost) = (s.next_mag_index, mags - s.next_mag_index);
                s.next_mag_index = mags;
                s.mag_overflow.get_or_insert((first, 0)).1 += lost;
            }
        }
        s.note_read(ticks_sampled);
        // When this magnetometer's samples were measured, before the frame that carries the first.
        if let Some((tick, index)) = timing {
            self.send_mag_timing(imu, tick, index);
        }
        read
    }

    /// The data frame of one read (if there is anything) and its overflow events.
    fn send_read(&mut self, imu: ImuId, read: &FifoRead) {
        let s = &mut self.imus[imu.index()];
        let mut mags = [RawMag::default(); MAX_MAGS_PER_FRAME];
        let m = s.mag_len.min(MAX_MAGS_PER_FRAME);
        for slot in mags.iter_mut().take(m) {
            *slot = s.mags[s.mag_head];
            s.mag_head = (s.mag_head + 1) % MAG_BUFFER;
        }
        s.mag_len -= m;
        let mag_first_index = s.mag_first_index;
        s.mag_first_index = s.mag_first_index.wrapping_add(m as u32);
        let mag_overflow = if s.mag_len == 0 {
            s.mag_overflow.take()
        } else {
            None
        };
        if let Some((first, lost)) = mag_overflow {
            s.mag_first_index = first.wrapping_add(lost);
        }
        if read.n > 0 || m > 0 {
            let seq = s.seq;
            s.seq = seq.wrapping_add(1);
            let msg = DeviceMessageRef::ImuData {
                imu,
                seq,
                t_dev_us: read.t_dev_us,
                first_index: read.first_index,
                fifo: &read.records[..read.n * FIFO_RECORD_LEN],
                mag_first_index,
                mags: &mags[..m],
            };
            let meta = FrameMeta {
                imu,
                acc_gyr: read.n as u16,
                mag: m as u8,
            };
            self.enqueue(&msg, Some(meta));
        }
        for (mag, ovf) in [(false, read.overflow), (true, mag_overflow)] {
            if let Some((first_lost_index, lost)) = ovf {
                let (acc, mags) = if mag { (0, lost) } else { (lost, 0) };
                self.board
                    .discarded(imu, u64::from(acc), u64::from(mags), Discard::Overflow);
                self.event(DeviceEvent::FifoOverflow {
                    t_dev_us: read.t_dev_us,
                    imu,
                    mag,
                    first_lost_index,
                    lost,
                });
            }
        }
    }
}
