//! Typed protocol messages (commands, responses, IMU data frames, events) and their payload encodings.
//!
//! All protocol fields are little-endian (the Cortex-M4's order). Accelerometer, temperature and gyroscope
//! samples travel as the MPU9250 FIFO holds them (big-endian int16); magnetometer samples as the AK8963
//! registers hold them (ST1, little-endian HX/HY/HZ, ST2), in the AK8963's own axes.

#[cfg(feature = "alloc")]
use alloc::{format, string::String, vec::Vec};

#[cfg(feature = "alloc")]
use super::calibration::UnitInfo;
use super::calibration::{ImuCalibration, SensorCalibration};
use super::config::{AccRange, Dlpf, GyrRange, ImuConfig};
use super::frame::{MAX_PAYLOAD, Sink, SliceSink, encode_frame};
use super::imu_id::{ImuId, UnitSlot};

/// Frame kinds. Host to device below 0x80, device to host from 0x80.
pub mod kind {
    pub const GET_INFO: u8 = 0x01;
    pub const CONFIGURE: u8 = 0x02;
    pub const START_STREAM: u8 = 0x03;
    pub const STOP_STREAM: u8 = 0x04;
    pub const SET_PORT_POWER: u8 = 0x05;
    pub const WRITE_CALIBRATION: u8 = 0x06;
    pub const ACK: u8 = 0x81;
    pub const DEVICE_INFO: u8 = 0x82;
    pub const UNIT_INFO: u8 = 0x83;
    pub const IMU_DATA: u8 = 0x90;
    pub const EVENT: u8 = 0x91;
}

/// Bytes per FIFO record: ACCEL_XOUT_H..ACCEL_ZOUT_L, TEMP_OUT_H/L, GYRO_XOUT_H..GYRO_ZOUT_L.
pub const FIFO_RECORD_LEN: usize = 14;
/// Bytes per magnetometer record: ST1, HXL, HXH, HYL, HYH, HZL, HZH, ST2.
pub const MAG_RECORD_LEN: usize = 8;
/// Most magnetometer records one data frame carries.
pub const MAX_MAGS_PER_FRAME: usize = 8;
/// Fixed part of an IMU data payload.
pub const IMU_DATA_HEADER_LEN: usize = 23;

/// A payload that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    #[error("unknown frame kind 0x{0:02x}")]
    UnknownKind(u8),
    #[error(
        "frame kind 0x{kind:02x}: payload ends at byte {have}, field '{field}' needs {need} bytes"
    )]
    Truncated {
        kind: u8,
        field: &'static str,
        need: usize,
        have: usize,
    },
    #[error("frame kind 0x{kind:02x}: field '{field}' has invalid value {value}")]
    Invalid {
        kind: u8,
        field: &'static str,
        value: u64,
    },
    #[error("frame kind 0x{kind:02x}: {extra} unexpected bytes after the last field")]
    TrailingBytes { kind: u8, extra: usize },
}

struct Reader<'a> {
    kind: u8,
    bytes: &'a [u8],
    at: usize,
}

// Without `alloc` only the command side (the firmware's) parses, and some readers go unused.
#[cfg_attr(not(feature = "alloc"), allow(dead_code))]
impl<'a> Reader<'a> {
    fn new(kind: u8, bytes: &'a [u8]) -> Self {
        Reader { kind, bytes, at: 0 }
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], MessageError> {
        match self.bytes.get(self.at..self.at + n) {
            Some(s) => {
                self.at += n;
                Ok(s)
            }
            None => Err(MessageError::Truncated {
                kind: self.kind,
                field,
                need: n,
                have: self.bytes.len(),
            }),
        }
    }

    fn u8(&mut self, field: &'static str) -> Result<u8, MessageError> {
        Ok(self.take(1, field)?[0])
    }

    fn u16(&mut self, field: &'static str) -> Result<u16, MessageError> {
        let b = self.take(2, field)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, MessageError> {
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, field: &'static str) -> Result<u64, MessageError> {
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    fn f32(&mut self, field: &'static str) -> Result<f32, MessageError> {
        Ok(f32::from_bits(self.u32(field)?))
    }

    fn bool(&mut self, field: &'static str) -> Result<bool, MessageError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.invalid(field, u64::from(v))),
        }
    }

    fn invalid(&self, field: &'static str, value: u64) -> MessageError {
        MessageError::Invalid {
            kind: self.kind,
            field,
            value,
        }
    }

    fn imu(&mut self) -> Result<ImuId, MessageError> {
        let raw = self.u8("imu")?;
        ImuId::new(raw).ok_or_else(|| self.invalid("imu", u64::from(raw)))
    }

    fn slot(&mut self) -> Result<UnitSlot, MessageError> {
        let raw = self.u8("slot")?;
        UnitSlot::from_code(raw).ok_or_else(|| self.invalid("slot", u64::from(raw)))
    }

    /// The (ACC/GYR, MAG) index pairs of a slot's IMUs that end a plug event, if it has them.
    fn slot_indices(&mut self, slot: UnitSlot) -> Result<Option<[(u32, u32); 3]>, MessageError> {
        if self.at == self.bytes.len() {
            return Ok(None);
        }
        let mut out = [(0, 0); 3];
        for pair in out.iter_mut().take(slot.imu_count()) {
            *pair = (self.u32("index")?, self.u32("mag_index")?);
        }
        Ok(Some(out))
    }

    fn finish(&self) -> Result<(), MessageError> {
        let extra = self.bytes.len() - self.at;
        if extra == 0 {
            Ok(())
        } else {
            Err(MessageError::TrailingBytes {
                kind: self.kind,
                extra,
            })
        }
    }
}

/// One FIFO record: raw accelerometer, temperature and gyroscope counts in the MPU's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RawAccGyr {
    pub acc: [i16; 3],
    pub temp: i16,
    pub gyr: [i16; 3],
}

impl RawAccGyr {
    pub fn to_fifo_bytes(&self) -> [u8; FIFO_RECORD_LEN] {
        let mut out = [0u8; FIFO_RECORD_LEN];
        let words = [
            self.acc[0],
            self.acc[1],
            self.acc[2],
            self.temp,
            self.gyr[0],
            self.gyr[1],
            self.gyr[2],
        ];
        for (i, w) in words.iter().enumerate() {
            out[2 * i..2 * i + 2].copy_from_slice(&w.to_be_bytes());
        }
        out
    }

    pub fn from_fifo_bytes(b: &[u8; FIFO_RECORD_LEN]) -> RawAccGyr {
        let w = |i: usize| i16::from_be_bytes([b[2 * i], b[2 * i + 1]]);
        RawAccGyr {
            acc: [w(0), w(1), w(2)],
            temp: w(3),
            gyr: [w(4), w(5), w(6)],
        }
    }
}

/// One AK8963 measurement as read from ST1..ST2, in the AK8963's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RawMag {
    /// ST1: bit 0 DRDY, bit 1 DOR (a measurement was skipped).
    pub st1: u8,
    pub raw: [i16; 3],
    /// ST2: bit 3 HOFL (magnetic sensor overflow), bit 4 BITM (16-bit output).
    pub st2: u8,
}

impl RawMag {
    pub const ST2_HOFL: u8 = 0x08;
    pub const ST2_BITM: u8 = 0x10;
    pub const ST1_DRDY: u8 = 0x01;
    pub const ST1_DOR: u8 = 0x02;

    pub fn to_bytes(&self) -> [u8; MAG_RECORD_LEN] {
        let mut out = [0u8; MAG_RECORD_LEN];
        out[0] = self.st1;
        for i in 0..3 {
            out[1 + 2 * i..3 + 2 * i].copy_from_slice(&self.raw[i].to_le_bytes());
        }
        out[7] = self.st2;
        out
    }

    pub fn from_bytes(b: &[u8; MAG_RECORD_LEN]) -> RawMag {
        let w = |i: usize| i16::from_le_bytes([b[1 + 2 * i], b[2 + 2 * i]]);
        RawMag {
            st1: b[0],
            raw: [w(0), w(1), w(2)],
            st2: b[7],
        }
    }

    pub fn overflowed(&self) -> bool {
        self.st2 & Self::ST2_HOFL != 0
    }
}

/// The contents of one IMU's FIFO read plus the magnetometer samples since the previous read.
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImuData {
    pub imu: ImuId,
    /// Per-IMU frame counter, wraps at 2^16.
    pub seq: u16,
    /// Device time of the FIFO read, µs since power-on.
    pub t_dev_us: u64,
    /// Sample index (since stream start) of `records[0]`, counted by the firmware from the IMU's
    /// data-ready interrupts, so a jump means samples were lost.
    pub first_index: u32,
    pub records: Vec<RawAccGyr>,
    /// Magnetometer sample index of `mags[0]`.
    pub mag_first_index: u32,
    pub mags: Vec<RawMag>,
}

/// Largest record count that fits a frame with `n_mag` magnetometer records.
pub const fn max_records(n_mag: usize) -> usize {
    (MAX_PAYLOAD - IMU_DATA_HEADER_LEN - n_mag * MAG_RECORD_LEN) / FIFO_RECORD_LEN
}

#[cfg(feature = "alloc")]
impl ImuData {
    /// Largest record count that fits a frame with `n_mag` magnetometer records.
    pub fn max_records(n_mag: usize) -> usize {
        max_records(n_mag)
    }
}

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

/// Result code of a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AckStatus {
    Ok,
    BadArgument,
    /// The command is not allowed while streaming (e.g. configuration changes).
    Busy,
    /// The addressed IMU or port has no sensor attached.
    NotPresent,
    FlashError,
    UnknownCommand,
}

impl AckStatus {
    const ALL: [AckStatus; 6] = [
        AckStatus::Ok,
        AckStatus::BadArgument,
        AckStatus::Busy,
        AckStatus::NotPresent,
        AckStatus::FlashError,
        AckStatus::UnknownCommand,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(c: u8) -> Option<AckStatus> {
        Self::ALL.get(usize::from(c)).copied()
    }
}

/// Device identification, the reply to [`Command::GetInfo`] (followed by one `UnitInfo` per slot).
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DeviceInfo {
    pub protocol_version: u8,
    pub firmware: [u8; 3],
    pub hardware_revision: u8,
    pub serial: String,
    pub streaming: bool,
}

#[cfg(feature = "alloc")]
impl DeviceInfo {
    pub fn firmware_version(&self) -> String {
        format!(
            "{}.{}.{}",
            self.firmware[0], self.firmware[1], self.firmware[2]
        )
    }
}

/// Host-to-device commands. Every command carries a token that its reply echoes.
// WriteCalibration holds its three records inline: without an allocator there is no box for them, and a
// command lives only while it is handled.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    GetInfo,
    Configure {
        imu: ImuId,
        config: ImuConfig,
    },
    StartStream,
    StopStream,
    /// Switch a strip port's high-side power switch (power-cycles and so resets its IMUs).
    SetPortPower {
        port: u8,
        on: bool,
    },
    /// Store new calibration in a unit's flash.
    WriteCalibration {
        slot: UnitSlot,
        imus: ImuCalibrations,
    },
}

/// The calibration records of one unit's IMUs (at most 3), held without an allocator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuCalibrations {
    len: u8,
    items: [ImuCalibration; 3],
}

impl ImuCalibrations {
    pub const EMPTY: ImuCalibrations = ImuCalibrations {
        len: 0,
        items: [ImuCalibration::IDENTITY; 3],
    };

    /// The records of `cals`, or `None` when there are more than 3 (no unit has more IMUs).
    pub fn from_slice(cals: &[ImuCalibration]) -> Option<ImuCalibrations> {
        let mut out = ImuCalibrations::EMPTY;
        for c in cals {
            out.push(*c)?;
        }
        Some(out)
    }

    /// Appends a record; `None` when 3 are held already.
    pub fn push(&mut self, c: ImuCalibration) -> Option<()> {
        let slot = self.items.get_mut(usize::from(self.len))?;
        *slot = c;
        self.len += 1;
        Some(())
    }

    pub fn as_slice(&self) -> &[ImuCalibration] {
        &self.items[..usize::from(self.len)]
    }
}

impl core::ops::Deref for ImuCalibrations {
    type Target = [ImuCalibration];

    fn deref(&self) -> &[ImuCalibration] {
        self.as_slice()
    }
}

/// A device-to-host message whose variable parts are borrowed: what a firmware without an allocator
/// encodes (straight from its FIFO read buffer). [`DeviceMessage::encode`] goes through it, so the
/// host's and the firmware's bytes come from one encoder.
#[derive(Clone, Copy, Debug)]
pub enum DeviceMessageRef<'a> {
    Ack {
        token: u8,
        command: u8,
        status: AckStatus,
    },
    DeviceInfo {
        token: u8,
        protocol_version: u8,
        firmware: [u8; 3],
        hardware_revision: u8,
        /// At most 16 bytes are sent.
        serial: &'a str,
        streaming: bool,
    },
    UnitInfo {
        token: u8,
        slot: UnitSlot,
        present: bool,
        unit_id: u32,
        imus: &'a [ImuCalibration],
    },
    ImuData {
        imu: ImuId,
        seq: u16,
        t_dev_us: u64,
        first_index: u32,
        /// Whole FIFO records as the MPU9250 returns them (`n × FIFO_RECORD_LEN` bytes).
        fifo: &'a [u8],
        mag_first_index: u32,
        mags: &'a [RawMag],
    },
    Event(DeviceEvent),
}

impl DeviceMessageRef<'_> {
    pub fn kind(&self) -> u8 {
        match self {
            DeviceMessageRef::Ack { .. } => kind::ACK,
            DeviceMessageRef::DeviceInfo { .. } => kind::DEVICE_INFO,
            DeviceMessageRef::UnitInfo { .. } => kind::UNIT_INFO,
            DeviceMessageRef::ImuData { .. } => kind::IMU_DATA,
            DeviceMessageRef::Event(_) => kind::EVENT,
        }
    }

    /// Writes the payload (without framing).
    pub fn encode_payload<S: Sink + ?Sized>(&self, p: &mut S) {
        match *self {
            DeviceMessageRef::Ack {
                token,
                command,
                status,
            } => p.put(&[token, command, status.code()]),
            DeviceMessageRef::DeviceInfo {
                token,
                protocol_version,
                firmware,
                hardware_revision,
                serial,
                streaming,
            } => {
                p.put(&[token, protocol_version]);
                p.put(&firmware);
                p.put(&[hardware_revision]);
                let mut field = [0u8; 16];
                for (d, s) in field.iter_mut().zip(serial.bytes()) {
                    *d = s;
                }
                p.put(&field);
                p.put(&[u8::from(streaming)]);
            }
            DeviceMessageRef::UnitInfo {
                token,
                slot,
                present,
                unit_id,
                imus,
            } => {
                p.put(&[token, slot.code(), u8::from(present)]);
                p.put(&unit_id.to_le_bytes());
                p.put(&[imus.len().min(3) as u8]);
                for c in imus.iter().take(3) {
                    put_imu_cal(p, c);
                }
            }
            DeviceMessageRef::ImuData {
                imu,
                seq,
                t_dev_us,
                first_index,
                fifo,
                mag_first_index,
                mags,
            } => {
                debug_assert!(mags.len() <= MAX_MAGS_PER_FRAME);
                let n_mag = mags.len().min(MAX_MAGS_PER_FRAME);
                let n = (fifo.len() / FIFO_RECORD_LEN).min(max_records(n_mag));
                p.put(&[imu.raw(), 0]); // flags, reserved
                p.put(&seq.to_le_bytes());
                p.put(&t_dev_us.to_le_bytes());
                p.put(&first_index.to_le_bytes());
                p.put(&(n as u16).to_le_bytes());
                p.put(&mag_first_index.to_le_bytes());
                p.put(&[n_mag as u8]);
                p.put(&fifo[..n * FIFO_RECORD_LEN]);
                for m in &mags[..n_mag] {
                    p.put(&m.to_bytes());
                }
            }
            DeviceMessageRef::Event(e) => encode_event(&e, p),
        }
    }

    /// Writes the message as one frame.
    pub fn encode<S: Sink + ?Sized>(&self, out: &mut S) {
        let mut buf = [0u8; MAX_PAYLOAD];
        let mut p = SliceSink::new(&mut buf);
        self.encode_payload(&mut p);
        debug_assert!(!p.overflowed());
        encode_frame(self.kind(), p.written(), out);
    }
}

/// Device-to-host messages.
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceMessage {
    Ack {
        token: u8,
        command: u8,
        status: AckStatus,
    },
    DeviceInfo {
        token: u8,
        info: DeviceInfo,
    },
    UnitInfo {
        /// 0 when sent unsolicited after a plug event.
        token: u8,
        info: UnitInfo,
    },
    ImuData(ImuData),
    Event(DeviceEvent),
}

fn put_cal<S: Sink + ?Sized>(out: &mut S, c: &SensorCalibration) {
    for v in c.bias.iter().chain(c.matrix.iter().flatten()) {
        out.put(&v.to_le_bytes());
    }
}

fn get_cal(r: &mut Reader<'_>) -> Result<SensorCalibration, MessageError> {
    let mut c = SensorCalibration::IDENTITY;
    for v in c.bias.iter_mut() {
        *v = r.f32("calibration bias")?;
    }
    for v in c.matrix.iter_mut().flatten() {
        *v = r.f32("calibration matrix")?;
    }
    Ok(c)
}

/// Bytes of one IMU's calibration record on the wire and in a unit's flash: ASA, then bias and matrix
/// of ACC, GYR and MAG as little-endian f32.
pub const IMU_CALIBRATION_LEN: usize = 3 + 3 * 12 * 4;

/// Writes one IMU's calibration record (as on the wire).
pub fn put_imu_calibration<S: Sink + ?Sized>(out: &mut S, c: &ImuCalibration) {
    put_imu_cal(out, c);
}

/// Reads one IMU's calibration record written by [`put_imu_calibration`].
pub fn parse_imu_calibration(bytes: &[u8]) -> Result<ImuCalibration, MessageError> {
    let mut r = Reader::new(kind::WRITE_CALIBRATION, bytes);
    let c = get_imu_cal(&mut r)?;
    r.finish()?;
    Ok(c)
}

fn put_imu_cal<S: Sink + ?Sized>(out: &mut S, c: &ImuCalibration) {
    out.put(&c.mag_asa);
    put_cal(out, &c.acc);
    put_cal(out, &c.gyr);
    put_cal(out, &c.mag);
}

fn get_imu_cal(r: &mut Reader<'_>) -> Result<ImuCalibration, MessageError> {
    let asa = r.take(3, "mag_asa")?;
    let mag_asa = [asa[0], asa[1], asa[2]];
    Ok(ImuCalibration {
        mag_asa,
        acc: get_cal(r)?,
        gyr: get_cal(r)?,
        mag: get_cal(r)?,
    })
}

fn get_imu_cals(r: &mut Reader<'_>) -> Result<ImuCalibrations, MessageError> {
    let n = r.u8("imu count")?;
    if n > 3 {
        return Err(r.invalid("imu count", u64::from(n)));
    }
    let mut out = ImuCalibrations::EMPTY;
    for _ in 0..n {
        out.push(get_imu_cal(r)?);
    }
    Ok(out)
}

impl Command {
    pub fn kind(&self) -> u8 {
        match self {
            Command::GetInfo => kind::GET_INFO,
            Command::Configure { .. } => kind::CONFIGURE,
            Command::StartStream => kind::START_STREAM,
            Command::StopStream => kind::STOP_STREAM,
            Command::SetPortPower { .. } => kind::SET_PORT_POWER,
            Command::WriteCalibration { .. } => kind::WRITE_CALIBRATION,
        }
    }

    /// Writes the command as one frame.
    pub fn encode<S: Sink + ?Sized>(&self, token: u8, out: &mut S) {
        let mut buf = [0u8; MAX_PAYLOAD];
        let mut p = SliceSink::new(&mut buf);
        p.put(&[token]);
        match self {
            Command::GetInfo | Command::StartStream | Command::StopStream => {}
            Command::Configure { imu, config } => p.put(&[
                imu.raw(),
                u8::from(config.enabled),
                config.rate_divider,
                config.dlpf.code(),
                config.acc_range.code(),
                config.gyr_range.code(),
            ]),
            Command::SetPortPower { port, on } => p.put(&[*port, u8::from(*on)]),
            Command::WriteCalibration { slot, imus } => {
                p.put(&[slot.code(), imus.len() as u8]);
                for c in imus.iter() {
                    put_imu_cal(&mut p, c);
                }
            }
        }
        encode_frame(self.kind(), p.written(), out);
    }

    /// Parses a host-to-device frame into its token and command (the device side).
    pub fn parse(kind: u8, payload: &[u8]) -> Result<(u8, Command), MessageError> {
        let mut r = Reader::new(kind, payload);
        let token = r.u8("token")?;
        let cmd = match kind {
            kind::GET_INFO => Command::GetInfo,
            kind::START_STREAM => Command::StartStream,
            kind::STOP_STREAM => Command::StopStream,
            kind::CONFIGURE => {
                let imu = r.imu()?;
                let enabled = r.bool("enabled")?;
                let rate_divider = r.u8("rate_divider")?;
                let d = r.u8("dlpf")?;
                let dlpf = Dlpf::from_code(d).ok_or_else(|| r.invalid("dlpf", u64::from(d)))?;
                let a = r.u8("acc_range")?;
                let acc_range =
                    AccRange::from_code(a).ok_or_else(|| r.invalid("acc_range", u64::from(a)))?;
                let g = r.u8("gyr_range")?;
                let gyr_range =
                    GyrRange::from_code(g).ok_or_else(|| r.invalid("gyr_range", u64::from(g)))?;
                Command::Configure {
                    imu,
                    config: ImuConfig {
                        enabled,
                        rate_divider,
                        dlpf,
                        acc_range,
                        gyr_range,
                    },
                }
            }
            kind::SET_PORT_POWER => {
                let port = r.u8("port")?;
                if port >= UnitSlot::STRIP_PORTS {
                    return Err(r.invalid("port", u64::from(port)));
                }
                Command::SetPortPower {
                    port,
                    on: r.bool("on")?,
                }
            }
            kind::WRITE_CALIBRATION => Command::WriteCalibration {
                slot: r.slot()?,
                imus: get_imu_cals(&mut r)?,
            },
            other => return Err(MessageError::UnknownKind(other)),
        };
        r.finish()?;
        Ok((token, cmd))
    }
}

#[cfg(feature = "alloc")]
impl DeviceMessage {
    /// The message with its variable parts borrowed; `fifo` receives the records' bytes.
    pub fn as_ref<'a>(&'a self, fifo: &'a mut [u8; MAX_PAYLOAD]) -> DeviceMessageRef<'a> {
        match self {
            DeviceMessage::Ack {
                token,
                command,
                status,
            } => DeviceMessageRef::Ack {
                token: *token,
                command: *command,
                status: *status,
            },
            DeviceMessage::DeviceInfo { token, info } => DeviceMessageRef::DeviceInfo {
                token: *token,
                protocol_version: info.protocol_version,
                firmware: info.firmware,
                hardware_revision: info.hardware_revision,
                serial: &info.serial,
                streaming: info.streaming,
            },
            DeviceMessage::UnitInfo { token, info } => DeviceMessageRef::UnitInfo {
                token: *token,
                slot: info.slot,
                present: info.present,
                unit_id: info.unit_id,
                imus: &info.imus,
            },
            DeviceMessage::ImuData(d) => {
                let n_mag = d.mags.len().min(MAX_MAGS_PER_FRAME);
                let n = d.records.len().min(max_records(n_mag));
                for (chunk, rec) in fifo.chunks_exact_mut(FIFO_RECORD_LEN).zip(&d.records[..n]) {
                    chunk.copy_from_slice(&rec.to_fifo_bytes());
                }
                DeviceMessageRef::ImuData {
                    imu: d.imu,
                    seq: d.seq,
                    t_dev_us: d.t_dev_us,
                    first_index: d.first_index,
                    fifo: &fifo[..n * FIFO_RECORD_LEN],
                    mag_first_index: d.mag_first_index,
                    mags: &d.mags[..n_mag],
                }
            }
            DeviceMessage::Event(e) => DeviceMessageRef::Event(*e),
        }
    }

    /// Appends the message as one frame.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut fifo = [0u8; MAX_PAYLOAD];
        self.as_ref(&mut fifo).encode(out);
    }

    /// Parses a device-to-host frame.
    pub fn parse(kind: u8, payload: &[u8]) -> Result<DeviceMessage, MessageError> {
        let mut r = Reader::new(kind, payload);
        let msg = match kind {
            kind::ACK => {
                let token = r.u8("token")?;
                let command = r.u8("command")?;
                let s = r.u8("status")?;
                let status =
                    AckStatus::from_code(s).ok_or_else(|| r.invalid("status", u64::from(s)))?;
                DeviceMessage::Ack {
                    token,
                    command,
                    status,
                }
            }
            kind::DEVICE_INFO => {
                let token = r.u8("token")?;
                let protocol_version = r.u8("protocol_version")?;
                let fw = r.take(3, "firmware")?;
                let hardware_revision = r.u8("hardware_revision")?;
                let serial_bytes = r.take(16, "serial")?;
                let end = serial_bytes.iter().position(|&b| b == 0).unwrap_or(16);
                let serial = serial_bytes[..end]
                    .iter()
                    .map(|&b| {
                        if b.is_ascii_graphic() {
                            char::from(b)
                        } else {
                            '?'
                        }
                    })
                    .collect();
                DeviceMessage::DeviceInfo {
                    token,
                    info: DeviceInfo {
                        protocol_version,
                        firmware: [fw[0], fw[1], fw[2]],
                        hardware_revision,
                        serial,
                        streaming: r.bool("streaming")?,
                    },
                }
            }
            kind::UNIT_INFO => {
                let token = r.u8("token")?;
                let slot = r.slot()?;
                let present = r.bool("present")?;
                let unit_id = r.u32("unit_id")?;
                let imus = get_imu_cals(&mut r)?.to_vec();
                DeviceMessage::UnitInfo {
                    token,
                    info: UnitInfo {
                        slot,
                        present,
                        unit_id,
                        imus,
                    },
                }
            }
            kind::IMU_DATA => DeviceMessage::ImuData(parse_imu_data(&mut r)?),
            kind::EVENT => DeviceMessage::Event(parse_event(&mut r)?),
            other => return Err(MessageError::UnknownKind(other)),
        };
        r.finish()?;
        Ok(msg)
    }
}

#[cfg(feature = "alloc")]
fn parse_imu_data(r: &mut Reader<'_>) -> Result<ImuData, MessageError> {
    let imu = r.imu()?;
    let _flags = r.u8("flags")?;
    let seq = r.u16("seq")?;
    let t_dev_us = r.u64("t_dev_us")?;
    let first_index = r.u32("first_index")?;
    let n = usize::from(r.u16("record count")?);
    let mag_first_index = r.u32("mag_first_index")?;
    let n_mag = usize::from(r.u8("mag count")?);
    let fifo = r.take(n * FIFO_RECORD_LEN, "fifo records")?;
    let mags = r.take(n_mag * MAG_RECORD_LEN, "mag records")?;
    Ok(ImuData {
        imu,
        seq,
        t_dev_us,
        first_index,
        records: fifo
            .chunks_exact(FIFO_RECORD_LEN)
            .filter_map(|c| c.try_into().ok().map(RawAccGyr::from_fifo_bytes))
            .collect(),
        mag_first_index,
        mags: mags
            .chunks_exact(MAG_RECORD_LEN)
            .filter_map(|c| c.try_into().ok().map(RawMag::from_bytes))
            .collect(),
    })
}

fn encode_event<S: Sink + ?Sized>(e: &DeviceEvent, p: &mut S) {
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
fn parse_event(r: &mut Reader<'_>) -> Result<DeviceEvent, MessageError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FrameParser, ParsedFrame};

    fn round_trip(msg: DeviceMessage) {
        let mut bytes = Vec::new();
        msg.encode(&mut bytes);
        let mut p = FrameParser::new();
        p.push(&bytes);
        match p.next_frame() {
            Some(ParsedFrame::Frame { kind, payload, .. }) => {
                assert_eq!(DeviceMessage::parse(kind, payload), Ok(msg));
            }
            other => panic!("no frame: {other:?}"),
        }
    }

    #[test]
    fn every_device_message_round_trips() {
        round_trip(DeviceMessage::Ack {
            token: 3,
            command: kind::CONFIGURE,
            status: AckStatus::Busy,
        });
        round_trip(DeviceMessage::DeviceInfo {
            token: 1,
            info: DeviceInfo {
                protocol_version: 1,
                firmware: [1, 2, 3],
                hardware_revision: 2,
                serial: "HMC-0001".into(),
                streaming: false,
            },
        });
        round_trip(DeviceMessage::UnitInfo {
            token: 0,
            info: UnitInfo {
                slot: UnitSlot::Port(2),
                present: true,
                unit_id: 0xDEAD_BEEF,
                imus: vec![ImuCalibration::IDENTITY; 3],
            },
        });
        round_trip(DeviceMessage::ImuData(ImuData {
            imu: ImuId::FOREARM,
            seq: 65535,
            t_dev_us: 1 << 40,
            first_index: 12345,
            records: vec![
                RawAccGyr {
                    acc: [-32768, 0, 32767],
                    temp: -5,
                    gyr: [1, -1, 300],
                };
                36
            ],
            mag_first_index: 77,
            mags: vec![RawMag {
                st1: 1,
                raw: [-100, 200, -32760],
                st2: 0x10,
            }],
        }));
        for e in [
            DeviceEvent::StreamStarted { t_dev_us: 5 },
            DeviceEvent::StreamStopped {
                t_dev_us: 9,
                next_index: [(7, 3); ImuId::COUNT],
            },
            DeviceEvent::UnitUnplugged {
                t_dev_us: 6,
                slot: UnitSlot::Forearm,
                next_index: None,
            },
            DeviceEvent::UnitUnplugged {
                t_dev_us: 6,
                slot: UnitSlot::Port(2),
                next_index: Some([(1, 2), (3, 4), (5, 6)]),
            },
            DeviceEvent::UnitPlugged {
                t_dev_us: 6,
                slot: UnitSlot::Forearm,
                first_index: Some([(70, 7), (0, 0), (0, 0)]),
            },
            DeviceEvent::FifoOverflow {
                t_dev_us: 7,
                imu: ImuId::BASE,
                mag: true,
                first_lost_index: 9,
                lost: 10,
            },
            DeviceEvent::TxOverflow {
                t_dev_us: 8,
                frames_dropped: 4,
            },
            DeviceEvent::MagTiming {
                t_dev_us: 8,
                imu: ImuId::FOREARM,
                offset_us: 7000,
            },
        ] {
            round_trip(DeviceMessage::Event(e));
        }
    }

    #[test]
    fn fifo_bytes_are_big_endian_and_mag_bytes_little_endian() {
        let r = RawAccGyr {
            acc: [0x0102, 0, 0],
            temp: 0,
            gyr: [0, 0, 0x0304],
        };
        let b = r.to_fifo_bytes();
        assert_eq!((b[0], b[1], b[12], b[13]), (1, 2, 3, 4));
        let m = RawMag {
            st1: 1,
            raw: [0x0102, 0, 0],
            st2: 0,
        };
        assert_eq!(m.to_bytes()[1..3], [2, 1]);
    }

    #[test]
    fn truncated_or_invalid_payloads_are_typed_errors() {
        assert!(matches!(
            DeviceMessage::parse(kind::IMU_DATA, &[0, 0, 1]),
            Err(MessageError::Truncated { .. })
        ));
        assert!(matches!(
            DeviceMessage::parse(kind::IMU_DATA, &[17; 23]),
            Err(MessageError::Invalid { field: "imu", .. })
        ));
        assert_eq!(
            DeviceMessage::parse(0x42, &[]),
            Err(MessageError::UnknownKind(0x42))
        );
        let mut cmd = Vec::new();
        Command::SetPortPower { port: 1, on: true }.encode(9, &mut cmd);
        assert_eq!(
            Command::parse(kind::SET_PORT_POWER, &cmd[6..cmd.len() - 4]),
            Ok((9, Command::SetPortPower { port: 1, on: true }))
        );
    }
}
