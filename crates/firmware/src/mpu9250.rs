//! MPU9250 and AK8963 registers (InvenSense RM-MPU-9250A-00 rev 1.6, AK8963 datasheet) and the
//! firmware's register sequences: reset and set-up, a configuration, starting and stopping the FIFO,
//! FIFO reads, and the AK8963 behind the MPU's I2C master.
//!
//! The magnetometer travels in the FIFO: I2C slave 0 reads the AK8963's ST1..ST2 (8 bytes) into
//! EXT_SENS_DATA_00..07 at every sample, and FIFO_EN's SLV_0 bit appends them to each record, so a
//! FIFO record is 14 bytes of ACC/TEMP/GYR and 8 of magnetometer (22 bytes, 23 records in the 512-byte
//! FIFO). The AK8963 clears DRDY when ST2 is read, so exactly one record after each measurement has
//! ST1.DRDY set: the firmware finds every measurement, and its sample time, however late it reads.
//! Single AK8963 accesses go through slave 4, which reports completion in I2C_MST_STATUS.
//!
//! SPI: the first byte is the register address, bit 7 set for a read; the MPU auto-increments the
//! address, except at `FIFO_R_W`, where every further byte is the next FIFO byte. Register access runs at
//! 1 MHz ([`SpiSpeed::Register`]); sensor, interrupt-status and FIFO reads at up to 20 MHz
//! ([`SpiSpeed::Data`]), the two limits of the datasheet.

use handmocap_protocol::message::{FIFO_RECORD_LEN, MAG_RECORD_LEN};
use handmocap_protocol::{ImuConfig, ImuId};

use crate::hal::{ImuBus, SpiSpeed};

/// MPU9250 register addresses.
pub mod reg {
    pub const SMPLRT_DIV: u8 = 0x19;
    pub const CONFIG: u8 = 0x1A;
    pub const GYRO_CONFIG: u8 = 0x1B;
    pub const ACCEL_CONFIG: u8 = 0x1C;
    pub const ACCEL_CONFIG2: u8 = 0x1D;
    pub const FIFO_EN: u8 = 0x23;
    pub const I2C_MST_CTRL: u8 = 0x24;
    pub const I2C_SLV0_ADDR: u8 = 0x25;
    pub const I2C_SLV0_REG: u8 = 0x26;
    pub const I2C_SLV0_CTRL: u8 = 0x27;
    pub const I2C_SLV4_ADDR: u8 = 0x31;
    pub const I2C_SLV4_REG: u8 = 0x32;
    pub const I2C_SLV4_DO: u8 = 0x33;
    pub const I2C_SLV4_CTRL: u8 = 0x34;
    pub const I2C_SLV4_DI: u8 = 0x35;
    pub const I2C_MST_STATUS: u8 = 0x36;
    pub const INT_PIN_CFG: u8 = 0x37;
    pub const INT_ENABLE: u8 = 0x38;
    pub const INT_STATUS: u8 = 0x3A;
    pub const ACCEL_XOUT_H: u8 = 0x3B;
    pub const EXT_SENS_DATA_00: u8 = 0x49;
    pub const I2C_SLV0_DO: u8 = 0x63;
    pub const USER_CTRL: u8 = 0x6A;
    pub const PWR_MGMT_1: u8 = 0x6B;
    pub const PWR_MGMT_2: u8 = 0x6C;
    pub const FIFO_COUNTH: u8 = 0x72;
    pub const FIFO_R_W: u8 = 0x74;
    pub const WHO_AM_I: u8 = 0x75;
    /// Number of addressable registers.
    pub const COUNT: usize = 0x80;
}

/// Register bits.
pub mod bits {
    /// SPI address byte: read.
    pub const READ: u8 = 0x80;
    /// CONFIG: when the FIFO is full, further writes are dropped (instead of overwriting the oldest).
    pub const FIFO_MODE_STOP: u8 = 0x40;
    /// FIFO_EN: temperature, gyroscope x/y/z, accelerometer (the protocol's 14-byte record) and
    /// I2C slave 0 (the AK8963's 8 bytes).
    pub const FIFO_EN_RECORD: u8 = 0xF9;
    /// I2C_MST_STATUS: the slave 4 transfer is done.
    pub const I2C_SLV4_DONE: u8 = 0x40;
    /// INT_STATUS / INT_ENABLE.
    pub const FIFO_OFLOW_INT: u8 = 0x10;
    pub const RAW_RDY_INT: u8 = 0x01;
    /// USER_CTRL.
    pub const USER_FIFO_EN: u8 = 0x40;
    pub const I2C_MST_EN: u8 = 0x20;
    pub const I2C_IF_DIS: u8 = 0x10;
    pub const FIFO_RST: u8 = 0x04;
    pub const I2C_MST_RST: u8 = 0x02;
    /// PWR_MGMT_1.
    pub const H_RESET: u8 = 0x80;
    pub const CLKSEL_PLL: u8 = 0x01;
    /// I2C_MST_CTRL: 400 kHz I2C master clock.
    pub const I2C_MST_400KHZ: u8 = 0x0D;
    /// I2C_SLV0_CTRL: enable, with the transfer length in the low nibble.
    pub const SLV_EN: u8 = 0x80;
    /// WHO_AM_I of an MPU9250.
    pub const MPU9250_ID: u8 = 0x71;
}

/// AK8963 (the magnetometer inside the MPU9250, on its auxiliary I2C bus).
pub mod ak8963 {
    pub const I2C_ADDR: u8 = 0x0C;
    pub const WIA: u8 = 0x00;
    pub const ST1: u8 = 0x02;
    pub const CNTL1: u8 = 0x0A;
    pub const CNTL2: u8 = 0x0B;
    pub const ASAX: u8 = 0x10;
    /// WIA of an AK8963.
    pub const DEVICE_ID: u8 = 0x48;
    /// CNTL1: 16-bit output, continuous measurement mode 2 (100 Hz).
    pub const CONTINUOUS_100HZ_16BIT: u8 = 0x16;
    pub const POWER_DOWN: u8 = 0x00;
    /// CNTL1: fuse ROM access (the sensitivity adjustment values ASAX..ASAZ).
    pub const FUSE_ROM: u8 = 0x0F;
    /// CNTL2: soft reset.
    pub const SRST: u8 = 0x01;
    /// ST1 bit 0: data ready.
    pub const ST1_DRDY: u8 = 0x01;
}

/// Bytes per FIFO record: ACC/TEMP/GYR, then the AK8963's ST1..ST2.
pub const FIFO_RECORD: usize = FIFO_RECORD_LEN + MAG_RECORD_LEN;
/// Whole records the 512-byte FIFO holds.
pub const FIFO_RECORDS: usize = 512 / FIFO_RECORD;

/// The chip's own sample-rate divider for a configured one. The I2C master reads the AK8963 once per
/// sample, so the chip samples every 1, 2, 5 or 10 ms (periods that divide the magnetometer's 10 ms,
/// so every measurement is read, at a constant delay); the firmware keeps every `ratio`-th record
/// for the configured rate. Returns (chip divider, ratio).
pub fn chip_divider(rate_divider: u8) -> (u8, u32) {
    let period = 1 + u32::from(rate_divider);
    let chip_period = [10, 5, 2, 1]
        .into_iter()
        .find(|&p| period.is_multiple_of(p))
        .unwrap_or(1);
    ((chip_period - 1) as u8, period / chip_period)
}

/// The register values that carry an [`ImuConfig`]: (register, value) in write order.
pub fn config_writes(c: &ImuConfig) -> [(u8, u8); 5] {
    [
        (reg::SMPLRT_DIV, chip_divider(c.rate_divider).0),
        // DLPF_CFG 1..=6 with FIFO_MODE = stop when full.
        (reg::CONFIG, bits::FIFO_MODE_STOP | c.dlpf.code()),
        // FCHOICE_B = 00: the DLPF above is used.
        (reg::GYRO_CONFIG, c.gyr_range.code() << 3),
        (reg::ACCEL_CONFIG, c.acc_range.code() << 3),
        // ACCEL_FCHOICE_B = 0, A_DLPF_CFG = the same index (218/99/45/21/10/5 Hz).
        (reg::ACCEL_CONFIG2, c.dlpf.code()),
    ]
}

/// Register-level access to one IMU.
pub struct Mpu<'a, B: ImuBus + ?Sized> {
    pub bus: &'a mut B,
    pub imu: ImuId,
}

impl<B: ImuBus + ?Sized> core::fmt::Debug for Mpu<'_, B> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Mpu").field("imu", &self.imu).finish()
    }
}

impl<B: ImuBus + ?Sized> Mpu<'_, B> {
    pub fn write(&mut self, register: u8, value: u8) {
        let mut buf = [register & !bits::READ, value];
        self.bus.transfer(self.imu, SpiSpeed::Register, &mut buf);
    }

    /// Reads `out.len()` consecutive registers (at most 32) from `register` on.
    pub fn read(&mut self, register: u8, speed: SpiSpeed, out: &mut [u8]) {
        let mut buf = [0u8; 33];
        let n = out.len().min(32);
        buf[0] = register | bits::READ;
        self.bus.transfer(self.imu, speed, &mut buf[..=n]);
        out[..n].copy_from_slice(&buf[1..=n]);
    }

    pub fn read_u8(&mut self, register: u8, speed: SpiSpeed) -> u8 {
        let mut b = [0u8];
        self.read(register, speed, &mut b);
        b[0]
    }

    /// Waits for the slave 4 transfer to finish (the I2C master runs it at the next sample, within
    /// 1-10 ms); `false` after 20 000 status reads (about 40 ms at 12 MHz) without it.
    fn slave4_done(&mut self) -> bool {
        (0..20_000)
            .any(|_| self.read_u8(reg::I2C_MST_STATUS, SpiSpeed::Data) & bits::I2C_SLV4_DONE != 0)
    }

    /// Writes one AK8963 register through I2C slave 4; `false` if the transfer did not finish.
    pub fn ak_write(&mut self, register: u8, value: u8) -> bool {
        self.write(reg::I2C_SLV4_ADDR, ak8963::I2C_ADDR);
        self.write(reg::I2C_SLV4_REG, register);
        self.write(reg::I2C_SLV4_DO, value);
        self.write(reg::I2C_SLV4_CTRL, bits::SLV_EN);
        self.slave4_done()
    }

    /// Reads one AK8963 register through I2C slave 4.
    pub fn ak_read(&mut self, register: u8) -> Option<u8> {
        self.write(reg::I2C_SLV4_ADDR, bits::READ | ak8963::I2C_ADDR);
        self.write(reg::I2C_SLV4_REG, register);
        self.write(reg::I2C_SLV4_CTRL, bits::SLV_EN);
        self.slave4_done()
            .then(|| self.read_u8(reg::I2C_SLV4_DI, SpiSpeed::Register))
    }

    /// The AK8963's sensitivity adjustment (fuse ROM), for a unit whose flash has no record.
    pub fn ak_sensitivity(&mut self) -> Option<[u8; 3]> {
        self.ak_write(ak8963::CNTL1, ak8963::FUSE_ROM);
        let asa = [
            self.ak_read(ak8963::ASAX)?,
            self.ak_read(ak8963::ASAX + 1)?,
            self.ak_read(ak8963::ASAX + 2)?,
        ];
        self.ak_write(ak8963::CNTL1, ak8963::POWER_DOWN);
        Some(asa)
    }

    /// Sets I2C slave 0 to read the AK8963's ST1..ST2 (8 bytes) into EXT_SENS_DATA_00..07 at every
    /// sample.
    pub fn ak_read_measurements(&mut self) {
        self.write(reg::I2C_SLV0_ADDR, bits::READ | ak8963::I2C_ADDR);
        self.write(reg::I2C_SLV0_REG, ak8963::ST1);
        self.write(reg::I2C_SLV0_CTRL, bits::SLV_EN | MAG_RECORD_LEN as u8);
    }

    /// Device reset (H_RESET). The chip needs up to 100 ms before it takes registers again.
    pub fn reset(&mut self) {
        self.write(reg::PWR_MGMT_1, bits::H_RESET);
    }

    /// The set-up that does not change with the configuration, on a chip fresh from power-on or
    /// [`Mpu::reset`]: PLL clock, SPI only, the I2C master at 400 kHz for the AK8963 (reset, powered
    /// down), interrupts for data ready and FIFO overflow. Returns whether WHO_AM_I answered as an
    /// MPU9250 and the AK8963 as itself (no chip: the bus reads 0x00 or 0xFF).
    pub fn init(&mut self) -> bool {
        self.write(reg::PWR_MGMT_1, bits::CLKSEL_PLL);
        self.write(reg::PWR_MGMT_2, 0x00);
        self.write(reg::USER_CTRL, bits::I2C_IF_DIS | bits::I2C_MST_EN);
        self.write(reg::I2C_MST_CTRL, bits::I2C_MST_400KHZ);
        self.write(reg::INT_PIN_CFG, 0x00);
        self.write(reg::INT_ENABLE, bits::FIFO_OFLOW_INT | bits::RAW_RDY_INT);
        let mpu = self.read_u8(reg::WHO_AM_I, SpiSpeed::Register) == bits::MPU9250_ID;
        let ak = mpu
            && self.ak_write(ak8963::CNTL2, ak8963::SRST)
            && self.ak_read(ak8963::WIA) == Some(ak8963::DEVICE_ID);
        ak && self.ak_write(ak8963::CNTL1, ak8963::POWER_DOWN)
    }

    pub fn configure(&mut self, c: &ImuConfig) {
        for (r, v) in config_writes(c) {
            self.write(r, v);
        }
    }

    /// Starts a stream: FIFO emptied and enabled for the 14-byte record, the AK8963 measuring at
    /// 100 Hz and read by the I2C master.
    pub fn start(&mut self) {
        self.write(reg::FIFO_EN, 0x00);
        self.write(
            reg::USER_CTRL,
            bits::I2C_IF_DIS | bits::I2C_MST_EN | bits::FIFO_RST,
        );
        self.read_u8(reg::INT_STATUS, SpiSpeed::Data);
        self.ak_write(ak8963::CNTL1, ak8963::CONTINUOUS_100HZ_16BIT);
        self.ak_read_measurements();
        self.write(
            reg::USER_CTRL,
            bits::I2C_IF_DIS | bits::I2C_MST_EN | bits::USER_FIFO_EN,
        );
        self.write(reg::FIFO_EN, bits::FIFO_EN_RECORD);
    }

    /// Ends a stream: FIFO writes off, the AK8963 powered down.
    pub fn stop(&mut self) {
        self.write(reg::FIFO_EN, 0x00);
        self.ak_write(ak8963::CNTL1, ak8963::POWER_DOWN);
    }

    /// Bytes in the FIFO.
    pub fn fifo_count(&mut self) -> usize {
        let mut b = [0u8; 2];
        self.read(reg::FIFO_COUNTH, SpiSpeed::Data, &mut b);
        usize::from(u16::from_be_bytes([b[0] & 0x1F, b[1]]))
    }

    /// INT_STATUS (reading clears it).
    pub fn int_status(&mut self) -> u8 {
        self.read_u8(reg::INT_STATUS, SpiSpeed::Data)
    }

    /// Reads `n` whole FIFO records into `out` (at least `1 + n × FIFO_RECORD` bytes); returns them
    /// (the address byte stripped).
    pub fn read_fifo<'o>(&mut self, n: usize, out: &'o mut [u8]) -> &'o [u8] {
        let len = n * FIFO_RECORD;
        out[0] = reg::FIFO_R_W | bits::READ;
        self.bus
            .transfer(self.imu, SpiSpeed::Data, &mut out[..=len]);
        &out[1..=len]
    }

    /// Empties the FIFO (after an overflow) and keeps it enabled.
    pub fn reset_fifo(&mut self) {
        self.write(
            reg::USER_CTRL,
            bits::I2C_IF_DIS | bits::I2C_MST_EN | bits::USER_FIFO_EN | bits::FIFO_RST,
        );
    }
}
