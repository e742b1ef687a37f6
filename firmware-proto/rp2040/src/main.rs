//! mwr firmware for the Raspberry Pi Pico: the firmware core of
//! `firmware-proto` (protocol, command watchdog, PS/2 packet decoding,
//! sampling) on the RP2040's peripherals.
//!
//! - [`motors`]: four sign-magnitude channels (PWM + direction) at 20 kHz.
//! - [`mice`]: two PS/2 mice in remote mode, bit-banged on GPIO with the
//!   clock lines' falling edges in an interrupt.
//! - [`uart`]: the host link at 115200 baud, never blocking.
//! - [`battery`]: the battery voltage through a divider on ADC0.
//!
//! The main loop feeds the hardware watchdog (a hung core resets the chip,
//! and a reset boots with the motors off), moves UART bytes, polls the
//! mice and the core, then sleeps (WFI) until the next interrupt: a clock
//! edge of a mouse, or the [`tick`] every 250 µs. The pin map is in
//! `README.md`.
#![no_std]
#![no_main]
#![warn(missing_docs)]

mod battery;
mod mice;
mod motors;
mod tick;
mod uart;

use firmware_proto::mcu::Firmware;
use firmware_proto::mcu::hal::Clock;
use fugit::{ExtU32, RateExtU32};
use panic_halt as _;
use rp2040_hal as hal;
use rp2040_hal::Clock as _;

/// The second-stage bootloader for the Pico's W25Q080 flash.
#[unsafe(link_section = ".boot2")]
#[used]
pub static BOOT2: [u8; 256] = rp2040_boot2::BOOT_LOADER_W25Q080;

/// The Pico's crystal.
const XTAL_FREQ_HZ: u32 = 12_000_000;

/// The hardware watchdog resets the chip if the main loop stops for this
/// long (the loop runs at least every [`tick::PERIOD_US`]).
const HARDWARE_WATCHDOG_MS: u32 = 200;

/// The RP2040's 1 MHz timer as the core's clock.
#[derive(Clone, Copy)]
pub struct TimerClock(pub hal::Timer);

impl Clock for TimerClock {
    fn now_us(&self) -> u32 {
        self.0.get_counter_low()
    }
}

#[hal::entry]
fn main() -> ! {
    let mut pac = hal::pac::Peripherals::take().expect("taken once, at boot");
    let mut watchdog = hal::Watchdog::new(pac.WATCHDOG);
    let clocks = hal::clocks::init_clocks_and_plls(
        XTAL_FREQ_HZ,
        pac.XOSC,
        pac.CLOCKS,
        pac.PLL_SYS,
        pac.PLL_USB,
        &mut pac.RESETS,
        &mut watchdog,
    )
    .expect("the Pico's clocks start");
    let mut timer = hal::Timer::new(pac.TIMER, &mut pac.RESETS, &clocks);
    let sio = hal::Sio::new(pac.SIO);
    let pins = hal::gpio::Pins::new(pac.IO_BANK0, pac.PADS_BANK0, sio.gpio_bank0, &mut pac.RESETS);

    // Motors first, so every output is defined (off) as early as possible.
    let slices = hal::pwm::Slices::new(pac.PWM, &mut pac.RESETS);
    let motors = motors::Motors::new(
        slices,
        (pins.gpio2, pins.gpio3),
        (pins.gpio4, pins.gpio5),
        (pins.gpio6, pins.gpio7),
        (pins.gpio8, pins.gpio9),
    );
    let mut link = uart::Link::new(
        pac.UART0,
        pins.gpio0,
        pins.gpio1,
        firmware_proto::BAUD.Hz(),
        clocks.peripheral_clock.freq(),
        &mut pac.RESETS,
    );
    let battery = battery::Battery::new(pac.ADC, pins.gpio26, &mut pac.RESETS);
    mice::start(timer, (pins.gpio10, pins.gpio11), (pins.gpio12, pins.gpio13));
    let mut led = hal::gpio::Pin::into_push_pull_output(pins.gpio25);

    let mut fw = Firmware::new(TimerClock(timer), motors, uart::TxQueue::new(), battery);
    fw.set_um_per_count(firmware_proto::mcu::ps2_host::UM_PER_COUNT);
    watchdog.start(HARDWARE_WATCHDOG_MS.millis());

    tick::start(&mut timer);
    let mut rx = [0u8; 32];
    loop {
        watchdog.feed();
        for &b in link.read(&mut rx) {
            fw.on_uart_byte(b);
        }
        let now = timer.get_counter_low();
        let (packets, ready) = mice::poll();
        for (m, packet) in packets.iter() {
            for b in packet {
                fw.on_mouse_byte(m, b);
            }
        }
        fw.poll();
        link.write(fw.tx_mut());
        // Lit: both mice initialised. Blinking at 2 Hz: waiting for them.
        let on = ready || (now / 250_000).is_multiple_of(2);
        let _ = embedded_hal::digital::OutputPin::set_state(&mut led, on.into());
        cortex_m::asm::wfi();
    }
}
