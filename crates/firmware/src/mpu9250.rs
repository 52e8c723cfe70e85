//! MPU9250 and AK8963 registers (InvenSense RM-MPU-9250A-00 rev 1.6, AK8963 datasheet) and the
//! firmware's register sequences: reset and set-up, a configuration, starting and stopping the FIFO,
//! FIFO reads and magnetometer reads through the MPU's I2C master.
//!
//! SPI: the first byte is the register address, bit 7 set for a read; the MPU auto-increments the
//! address, except at `FIFO_R_W`, where every further byte is the next FIFO byte. Register access runs at
//! 1 MHz ([`SpiSpeed::Register`]); sensor, interrupt-status, external-sensor and FIFO reads at 20 MHz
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
    /// FIFO_EN: temperature, gyroscope x/y/z, accelerometer: the 14-byte record of the protocol.
    pub const FIFO_EN_RECORD: u8 = 0xF8;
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
    /// CNTL2: soft reset.
    pub const SRST: u8 = 0x01;
    /// ST1 bit 0: data ready.
    pub const ST1_DRDY: u8 = 0x01;
}

/// The register values that carry an [`ImuConfig`]: (register, value) in write order.
pub fn config_writes(c: &ImuConfig) -> [(u8, u8); 5] {
    [
        (reg::SMPLRT_DIV, c.rate_divider),
        // DLPF_CFG 1..=6 with FIFO_MODE = stop when full.
        (reg::CONFIG, bits::FIFO_MODE_STOP | c.dlpf.code()),
        // FCHOICE_B = 00: the DLPF above is used.
        (reg::GYRO_CONFIG, c.gyr_range.code() << 3),
        (reg::ACCEL_CONFIG, c.acc_range.code() << 3),
        // ACCEL_FCHOICE_B = 0, A_DLPF_CFG = the same index (218/99/45/21/10/5 Hz).
        (reg::ACCEL_CONFIG2, c.dlpf.code()),
    ]
}

/// Bytes one SPI transaction moves, for the work-per-period accounting (address byte included).
pub const fn transaction_bytes(data: usize) -> usize {
    1 + data
}

/// Bytes that a FIFO read of `n` whole records moves.
pub const fn fifo_read_bytes(n: usize) -> usize {
    transaction_bytes(n * FIFO_RECORD_LEN)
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

    /// Writes one AK8963 register through I2C slave 0.
    pub fn ak_write(&mut self, register: u8, value: u8) {
        self.write(reg::I2C_SLV0_ADDR, ak8963::I2C_ADDR);
        self.write(reg::I2C_SLV0_REG, register);
        self.write(reg::I2C_SLV0_DO, value);
        self.write(reg::I2C_SLV0_CTRL, bits::SLV_EN | 1);
    }

    /// Sets I2C slave 0 to read the AK8963's ST1..ST2 (8 bytes) into EXT_SENS_DATA_00..07.
    pub fn ak_read_measurements(&mut self) {
        self.write(reg::I2C_SLV0_ADDR, bits::READ | ak8963::I2C_ADDR);
        self.write(reg::I2C_SLV0_REG, ak8963::ST1);
        self.write(reg::I2C_SLV0_CTRL, bits::SLV_EN | MAG_RECORD_LEN as u8);
    }

    /// Reset and the set-up that does not change with the configuration: PLL clock, SPI only, the
    /// I2C master at 400 kHz for the AK8963, interrupts for data ready and FIFO overflow. Returns
    /// whether WHO_AM_I answered as an MPU9250 (no chip: the bus reads 0x00 or 0xFF).
    pub fn init(&mut self) -> bool {
        self.write(reg::PWR_MGMT_1, bits::H_RESET);
        self.write(reg::PWR_MGMT_1, bits::CLKSEL_PLL);
        self.write(reg::PWR_MGMT_2, 0x00);
        self.write(reg::USER_CTRL, bits::I2C_IF_DIS | bits::I2C_MST_EN);
        self.write(reg::I2C_MST_CTRL, bits::I2C_MST_400KHZ);
        self.write(reg::INT_PIN_CFG, 0x00);
        self.write(reg::INT_ENABLE, bits::FIFO_OFLOW_INT | bits::RAW_RDY_INT);
        self.ak_write(ak8963::CNTL2, ak8963::SRST);
        self.ak_write(ak8963::CNTL1, ak8963::POWER_DOWN);
        self.read_u8(reg::WHO_AM_I, SpiSpeed::Register) == bits::MPU9250_ID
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

    /// Reads `n` whole FIFO records into `out` (at least `1 + n × 14` bytes); returns them (the
    /// address byte stripped).
    pub fn read_fifo<'o>(&mut self, n: usize, out: &'o mut [u8]) -> &'o [u8] {
        let len = n * FIFO_RECORD_LEN;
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

    /// ST1 of the last AK8963 read by the I2C master: is a new measurement there?
    pub fn mag_ready(&mut self) -> bool {
        self.read_u8(reg::EXT_SENS_DATA_00, SpiSpeed::Data) & ak8963::ST1_DRDY != 0
    }

    /// The 8 measurement bytes ST1, HXL..HZH, ST2 (reading ST2 releases the next measurement).
    pub fn read_mag(&mut self) -> [u8; MAG_RECORD_LEN] {
        let mut m = [0u8; MAG_RECORD_LEN];
        self.read(reg::EXT_SENS_DATA_00, SpiSpeed::Data, &mut m);
        m
    }
}
