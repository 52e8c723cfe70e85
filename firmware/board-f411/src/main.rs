//! The base unit's firmware on an STM32F411CEU6 board: the firmware core (`handmocap-firmware`) with
//! this board's implementations of its hardware traits. Pins, wiring and the budget per polling period
//! are in docs/HARDWARE.md. Built in CI; not yet run on a board.
//!
//! | function                              | pins                                   |
//! |---------------------------------------|----------------------------------------|
//! | USB OTG FS                            | PA11 (D−), PA12 (D+)                   |
//! | SPI1 to every IMU and flash           | PA5 SCK, PA6 MISO, PA7 MOSI            |
//! | chip-select address (74HC138 ×4)      | PB0, PB1, PB2, PB10, PB12; enable PA8  |
//! | strip presence 1–5 (pull-up, low = in)| PA1, PB6, PA15, PB4, PB5               |
//! | strip power 1–5 (high = on)           | PB13, PB14, PB15, PB8, PB9             |
//! | status LED (low = on)                 | PC13                                   |
//! | forearm radio (not yet built)         | USART1 PA9/PA10 kept free              |
//!
//! PA4 is left free: on WeAct Black Pill boards it selects the optional on-board SPI flash on SPI1.
//!
//! Chip-select addresses: 0–16 the IMUs by wire number, 17–21 the strip flashes of ports 1–5, 22 the
//! base unit's own flash.

#![no_std]
#![no_main]

use core::sync::atomic::{AtomicBool, Ordering};

use embassy_executor::Spawner;
use embassy_stm32::Peri;
use embassy_stm32::gpio::{Input, Level, Output, Pull, Speed};
use embassy_stm32::mode::Blocking;
use embassy_stm32::peripherals::{PA11, PA12, USB_OTG_FS};
use embassy_stm32::spi::mode::Master;
use embassy_stm32::spi::{self, Spi};
use embassy_stm32::time::Hertz;
use embassy_stm32::usb::{self, Driver};
use embassy_stm32::{bind_interrupts, rcc};
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex;
use embassy_sync::pipe::Pipe;
use embassy_time::{Duration, Instant, Ticker};
use embassy_usb::Builder;
use embassy_usb::driver::{
    Direction, Endpoint, EndpointAddress, EndpointError, EndpointIn, EndpointOut,
};
use handmocap_firmware::hal::{
    Clock, FlashError, ForearmLink, ImuBus, Probe, SpiSpeed, StripPorts, UnitFlash, UsbBulk,
};
use handmocap_firmware::{Firmware, Identity};
use handmocap_protocol::{ImuId, USB_EP_IN, USB_EP_OUT, USB_PID, USB_VID, UnitSlot};
use panic_halt as _;
use static_cell::StaticCell;

bind_interrupts!(struct Irqs {
    OTG_FS => usb::InterruptHandler<USB_OTG_FS>;
});

type UsbDriver = Driver<'static, USB_OTG_FS>;
type EpOut = <UsbDriver as embassy_usb::driver::Driver<'static>>::EndpointOut;
type EpIn = <UsbDriver as embassy_usb::driver::Driver<'static>>::EndpointIn;

const PACKET: usize = 64;
/// Device-to-host bytes between the firmware's queue and the IN endpoint (two polling periods of the
/// full stream, 3.1 KB each, fit).
static TO_HOST: Pipe<CriticalSectionRawMutex, 8192> = Pipe::new();
static FROM_HOST: Pipe<CriticalSectionRawMutex, 1024> = Pipe::new();
/// The host has configured the device (its endpoints are enabled).
static CONFIGURED: AtomicBool = AtomicBool::new(false);

/// The firmware revision reported to the host, and this board's hardware revision.
const FIRMWARE_VERSION: [u8; 3] = [1, 0, 0];
const HARDWARE_REVISION: u8 = 3;

/// Chip-select address of a strip's flash and of the base unit's flash.
const FLASH_CS: [u8; 5] = [17, 18, 19, 20, 21];
const BASE_FLASH_CS: u8 = 22;
/// SPI NOR commands (JEDEC, as W25Q-class flashes take them).
mod nor {
    pub const READ: u8 = 0x03;
    pub const WRITE_ENABLE: u8 = 0x06;
    pub const SECTOR_ERASE_4K: u8 = 0x20;
    pub const PAGE_PROGRAM: u8 = 0x02;
    pub const READ_STATUS: u8 = 0x05;
    pub const JEDEC_ID: u8 = 0x9F;
    pub const PAGE: usize = 256;
}

struct Board {
    spi: Spi<'static, Blocking, Master>,
    register_speed: spi::Config,
    data_speed: spi::Config,
    speed: Option<SpiSpeed>,
    cs_addr: [Output<'static>; 5],
    cs_enable_n: Output<'static>,
    presence: [Input<'static>; 5],
    power: [Output<'static>; 5],
    led: Output<'static>,
}

impl Board {
    fn with_cs<R>(
        &mut self,
        addr: u8,
        f: impl FnOnce(&mut Spi<'static, Blocking, Master>) -> R,
    ) -> R {
        for (bit, pin) in self.cs_addr.iter_mut().enumerate() {
            pin.set_level(Level::from(addr & (1 << bit) != 0));
        }
        self.cs_enable_n.set_low();
        let r = f(&mut self.spi);
        self.cs_enable_n.set_high();
        r
    }

    fn set_speed(&mut self, speed: SpiSpeed) {
        if self.speed != Some(speed) {
            let cfg = match speed {
                SpiSpeed::Register => &self.register_speed,
                SpiSpeed::Data => &self.data_speed,
            };
            // set_config cannot fail on this SPI version.
            let _ = self.spi.set_config(cfg);
            self.speed = Some(speed);
        }
    }

    fn flash_cs(slot: UnitSlot) -> Option<u8> {
        match slot {
            UnitSlot::Port(p) => FLASH_CS.get(usize::from(p)).copied(),
            UnitSlot::Base => Some(BASE_FLASH_CS),
            // The forearm sensor keeps its record on its own module (not yet built).
            UnitSlot::Forearm => None,
        }
    }

    fn nor_busy(&mut self, cs: u8) -> bool {
        let mut b = [nor::READ_STATUS, 0];
        self.with_cs(cs, |spi| spi.blocking_transfer_in_place(&mut b))
            .ok();
        b[1] & 0x01 != 0
    }

    fn nor_wait(&mut self, cs: u8) {
        let until = Instant::now() + Duration::from_millis(500);
        while self.nor_busy(cs) && Instant::now() < until {}
    }

    fn nor_command(&mut self, cs: u8, bytes: &[u8]) {
        self.with_cs(cs, |spi| spi.blocking_write(bytes)).ok();
    }
}

impl ImuBus for Board {
    fn transfer(&mut self, imu: ImuId, speed: SpiSpeed, buf: &mut [u8]) {
        if imu == ImuId::FOREARM {
            // No radio yet: the forearm IMU reads as absent.
            buf.iter_mut().skip(1).for_each(|b| *b = 0);
            return;
        }
        self.set_speed(speed);
        if self
            .with_cs(imu.raw(), |spi| spi.blocking_transfer_in_place(buf))
            .is_err()
        {
            buf.iter_mut().skip(1).for_each(|b| *b = 0);
        }
    }
}

impl StripPorts for Board {
    fn present(&mut self, port: u8) -> bool {
        self.presence
            .get(usize::from(port))
            .is_some_and(|p| p.is_low())
    }

    fn set_power(&mut self, port: u8, on: bool) {
        if let Some(p) = self.power.get_mut(usize::from(port)) {
            p.set_level(Level::from(on));
        }
    }
}

impl UnitFlash for Board {
    fn flash_read(
        &mut self,
        slot: UnitSlot,
        offset: u32,
        buf: &mut [u8],
    ) -> Result<(), FlashError> {
        let cs = Self::flash_cs(slot).ok_or(FlashError::NoDevice)?;
        self.set_speed(SpiSpeed::Data);
        let mut id = [nor::JEDEC_ID, 0, 0, 0];
        self.with_cs(cs, |spi| spi.blocking_transfer_in_place(&mut id))
            .ok();
        if id[1] == 0x00 || id[1] == 0xFF {
            return Err(FlashError::NoDevice);
        }
        let [_, a2, a1, a0] = offset.to_be_bytes();
        self.with_cs(cs, |spi| {
            spi.blocking_write(&[nor::READ, a2, a1, a0])?;
            buf.fill(0);
            spi.blocking_transfer_in_place(buf)
        })
        .map_err(|_| FlashError::NoDevice)
    }

    fn flash_write(&mut self, slot: UnitSlot, data: &[u8]) -> Result<(), FlashError> {
        let cs = Self::flash_cs(slot).ok_or(FlashError::NoDevice)?;
        self.set_speed(SpiSpeed::Data);
        self.nor_command(cs, &[nor::WRITE_ENABLE]);
        self.nor_command(cs, &[nor::SECTOR_ERASE_4K, 0, 0, 0]);
        self.nor_wait(cs);
        for (page, chunk) in data.chunks(nor::PAGE).enumerate() {
            let [_, a2, a1, a0] = ((page * nor::PAGE) as u32).to_be_bytes();
            self.nor_command(cs, &[nor::WRITE_ENABLE]);
            self.with_cs(cs, |spi| {
                spi.blocking_write(&[nor::PAGE_PROGRAM, a2, a1, a0])?;
                spi.blocking_write(chunk)
            })
            .map_err(|_| FlashError::WriteFailed)?;
            self.nor_wait(cs);
        }
        // Read back and compare.
        let mut check = [0u8; 32];
        for (k, chunk) in data.chunks(check.len()).enumerate() {
            let got = &mut check[..chunk.len()];
            self.flash_read(slot, (k * 32) as u32, got)?;
            if got != chunk {
                return Err(FlashError::WriteFailed);
            }
        }
        Ok(())
    }
}

impl Clock for Board {
    fn now_us(&self) -> u64 {
        Instant::now().as_micros()
    }

    fn delay_us(&mut self, us: u32) {
        embassy_time::block_for(Duration::from_micros(u64::from(us)));
    }
}

impl UsbBulk for Board {
    fn send(&mut self, bytes: &[u8]) -> usize {
        if !CONFIGURED.load(Ordering::Relaxed) {
            return 0;
        }
        TO_HOST.try_write(bytes).unwrap_or(0)
    }

    fn receive(&mut self, buf: &mut [u8]) -> usize {
        FROM_HOST.try_read(buf).unwrap_or(0)
    }
}

impl ForearmLink for Board {
    fn linked(&mut self) -> bool {
        // The forearm radio is not yet built in this firmware (docs/HARDWARE.md).
        false
    }
}

impl Probe for Board {
    fn discarded(
        &mut self,
        _imu: ImuId,
        _acc_gyr: u64,
        _mag: u64,
        _why: handmocap_firmware::hal::Discard,
    ) {
        // Lost data lights the LED until the next blink.
        self.led.set_low();
    }
}

#[embassy_executor::task]
async fn usb_device(mut usb: embassy_usb::UsbDevice<'static, UsbDriver>) -> ! {
    usb.run().await
}

#[embassy_executor::task]
async fn usb_out(mut ep: EpOut) -> ! {
    let mut buf = [0u8; PACKET];
    loop {
        ep.wait_enabled().await;
        CONFIGURED.store(true, Ordering::Relaxed);
        loop {
            match ep.read(&mut buf).await {
                Ok(n) => {
                    FROM_HOST.write_all(&buf[..n]).await;
                }
                Err(EndpointError::Disabled) => break,
                Err(EndpointError::BufferOverflow) => {}
            }
        }
        CONFIGURED.store(false, Ordering::Relaxed);
    }
}

#[embassy_executor::task]
async fn usb_in(mut ep: EpIn) -> ! {
    let mut buf = [0u8; PACKET];
    loop {
        ep.wait_enabled().await;
        loop {
            let n = TO_HOST.read(&mut buf).await;
            if let Err(EndpointError::Disabled) = ep.write(&buf[..n]).await {
                break;
            }
        }
    }
}

/// HSE 25 MHz → PLL (M 25, N 192): 96 MHz system clock (P 2) and exactly 48 MHz for USB (Q 4). 100 MHz
/// cannot give an exact 48 MHz on this chip.
fn clocks() -> embassy_stm32::Config {
    use embassy_stm32::rcc::*;
    let mut config = embassy_stm32::Config::default();
    config.rcc.hse = Some(Hse {
        freq: Hertz(25_000_000),
        mode: HseMode::Oscillator,
    });
    config.rcc.pll_src = PllSource::HSE;
    config.rcc.pll = Some(Pll {
        prediv: PllPreDiv::DIV25,
        mul: PllMul::MUL192,
        divp: Some(PllPDiv::DIV2),
        divq: Some(PllQDiv::DIV4),
        divr: None,
    });
    config.rcc.sys = Sysclk::PLL1_P;
    config.rcc.ahb_pre = AHBPrescaler::DIV1;
    config.rcc.apb1_pre = APBPrescaler::DIV2;
    config.rcc.apb2_pre = APBPrescaler::DIV1;
    config.rcc.mux.clk48sel = mux::Clk48sel::PLL1_Q;
    config
}

/// An SPI configuration at the fastest rate the SPI's kernel clock divides down to without exceeding
/// `max_hz` (at 96 MHz: 12 MHz for data, 750 kHz for registers).
fn spi_config(max_hz: u32) -> spi::Config {
    let kernel = rcc::frequency::<embassy_stm32::peripherals::SPI1>().0;
    let mut div = 2;
    while div < 256 && kernel / div > max_hz {
        div *= 2;
    }
    let mut cfg = spi::Config::default();
    cfg.mode = spi::MODE_3;
    cfg.bit_order = spi::BitOrder::MsbFirst;
    cfg.frequency = Hertz(kernel / div);
    cfg
}

fn serial() -> &'static str {
    static SERIAL: StaticCell<[u8; 16]> = StaticCell::new();
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    let uid = embassy_stm32::uid::uid();
    let buf = SERIAL.init(*b"HM-000000000000\0");
    // The last 6 bytes of the 96-bit unique ID as 12 hex digits after "HM-".
    for (i, b) in uid[6..].iter().enumerate() {
        buf[3 + 2 * i] = HEX[usize::from(b >> 4)];
        buf[4 + 2 * i] = HEX[usize::from(b & 0x0F)];
    }
    core::str::from_utf8(&buf[..15]).unwrap_or("HM-UNKNOWN")
}

/// The USB peripheral and its pins, kept apart from the board's.
struct UsbPeripherals {
    otg: Peri<'static, USB_OTG_FS>,
    dp: Peri<'static, PA12>,
    dm: Peri<'static, PA11>,
}

/// The board's SPI, chip-select lines, strip presence and power lines and LED, from the MCU's
/// peripherals (pins as in the module docs); the USB ones are handed back apart.
fn board(p: embassy_stm32::Peripherals) -> (Board, UsbPeripherals) {
    let register_speed = spi_config(1_000_000);
    let data_speed = spi_config(20_000_000);
    let spi = Spi::new_blocking(p.SPI1, p.PA5, p.PA7, p.PA6, register_speed);
    let board = Board {
        spi,
        register_speed,
        data_speed,
        speed: None,
        cs_addr: [
            Output::new(p.PB0, Level::Low, Speed::VeryHigh),
            Output::new(p.PB1, Level::Low, Speed::VeryHigh),
            Output::new(p.PB2, Level::Low, Speed::VeryHigh),
            Output::new(p.PB10, Level::Low, Speed::VeryHigh),
            Output::new(p.PB12, Level::Low, Speed::VeryHigh),
        ],
        cs_enable_n: Output::new(p.PA8, Level::High, Speed::VeryHigh),
        presence: [
            Input::new(p.PA1, Pull::Up),
            Input::new(p.PB6, Pull::Up),
            Input::new(p.PA15, Pull::Up),
            Input::new(p.PB4, Pull::Up),
            Input::new(p.PB5, Pull::Up),
        ],
        power: [
            Output::new(p.PB13, Level::Low, Speed::Low),
            Output::new(p.PB14, Level::Low, Speed::Low),
            Output::new(p.PB15, Level::Low, Speed::Low),
            Output::new(p.PB8, Level::Low, Speed::Low),
            Output::new(p.PB9, Level::Low, Speed::Low),
        ],
        led: Output::new(p.PC13, Level::High, Speed::Low),
    };
    let usb = UsbPeripherals {
        otg: p.USB_OTG_FS,
        dp: p.PA12,
        dm: p.PA11,
    };
    (board, usb)
}

/// The USB device the host looks for, with its one vendor interface: the device (to run as a
/// task) and the interface's bulk IN and OUT endpoints.
fn usb_device_with_endpoints(
    parts: UsbPeripherals,
    serial: &'static str,
) -> (embassy_usb::UsbDevice<'static, UsbDriver>, EpIn, EpOut) {
    static EP_OUT_BUF: StaticCell<[u8; 256]> = StaticCell::new();
    static CONFIG_DESC: StaticCell<[u8; 256]> = StaticCell::new();
    static BOS_DESC: StaticCell<[u8; 256]> = StaticCell::new();
    static MSOS_DESC: StaticCell<[u8; 256]> = StaticCell::new();
    static CONTROL_BUF: StaticCell<[u8; 64]> = StaticCell::new();
    let mut otg = usb::Config::default();
    // The board does not wire VBUS to PA9.
    otg.vbus_detection = false;
    let driver = Driver::new_fs(
        parts.otg,
        Irqs,
        parts.dp,
        parts.dm,
        EP_OUT_BUF.init([0; 256]),
        otg,
    );
    // The VID/PID/serial the host looks for (handmocap-protocol, `handmocap devices`).
    let mut dev = embassy_usb::Config::new(USB_VID, USB_PID);
    dev.manufacturer = Some("handmocap");
    dev.product = Some("handmocap base unit");
    dev.serial_number = Some(serial);
    dev.max_power = 500;
    dev.max_packet_size_0 = 64;
    dev.composite_with_iads = false;
    dev.device_class = 0x00;
    dev.device_sub_class = 0x00;
    dev.device_protocol = 0x00;
    let mut builder = Builder::new(
        driver,
        dev,
        CONFIG_DESC.init([0; 256]),
        BOS_DESC.init([0; 256]),
        MSOS_DESC.init([0; 256]),
        CONTROL_BUF.init([0; 64]),
    );
    let (ep_in, ep_out) = {
        let mut func = builder.function(0xFF, 0x00, 0x00);
        let mut iface = func.interface();
        let mut alt = iface.alt_setting(0xFF, 0x00, 0x00, None);
        // The endpoint addresses the host opens (handmocap-protocol).
        let out_addr = EndpointAddress::from_parts(usize::from(USB_EP_OUT & 0x0F), Direction::Out);
        let in_addr = EndpointAddress::from_parts(usize::from(USB_EP_IN & 0x0F), Direction::In);
        let ep_out = alt.endpoint_bulk_out(Some(out_addr), PACKET as u16);
        let ep_in = alt.endpoint_bulk_in(Some(in_addr), PACKET as u16);
        (ep_in, ep_out)
    };
    (builder.build(), ep_in, ep_out)
}

/// The 1 kHz service: the link as the host configures and leaves the device, the host's commands,
/// one firmware tick, the queue out to the IN endpoint, and the LED's heartbeat (1 Hz).
async fn serve(fw: &mut Firmware<Board>) -> ! {
    // Until the host configures the device nothing is sent.
    fw.set_link(false);
    let mut ticker = Ticker::every(Duration::from_hz(1000));
    let mut linked = false;
    let mut ticks: u32 = 0;
    loop {
        ticker.next().await;
        ticks = ticks.wrapping_add(1);
        let up = CONFIGURED.load(Ordering::Relaxed);
        if up != linked {
            if !up {
                // What was on its way to a host that is gone must not reach the next one.
                TO_HOST.clear();
                FROM_HOST.clear();
            }
            fw.set_link(up);
            linked = up;
        }
        fw.poll_usb_out();
        fw.tick();
        fw.pump_usb(usize::MAX);
        if ticks.is_multiple_of(500) {
            fw.board_mut().led.toggle();
        }
    }
}

#[embassy_executor::main]
async fn main(spawner: Spawner) {
    let p = embassy_stm32::init(clocks());
    let serial = serial();
    let (board, usb_parts) = board(p);
    let (usb, ep_in, ep_out) = usb_device_with_endpoints(usb_parts, serial);
    if let Ok(t) = usb_device(usb) {
        spawner.spawn(t);
    }
    if let Ok(t) = usb_out(ep_out) {
        spawner.spawn(t);
    }
    if let Ok(t) = usb_in(ep_in) {
        spawner.spawn(t);
    }
    // The firmware state (queue, buffers) lives in static memory, not on the stack.
    static FIRMWARE: StaticCell<Firmware<Board>> = StaticCell::new();
    let fw = FIRMWARE.init_with(|| {
        Firmware::new(
            board,
            Identity::new(serial, FIRMWARE_VERSION, HARDWARE_REVISION),
        )
    });
    serve(fw).await
}
