//! The main loop's wake-up: timer alarm 1 every 250 µs, re-armed in its
//! own interrupt so that one is always coming.
//!
//! The main loop sleeps in WFI between turns (less heat and current on the
//! robot; and an emulator skips the sleep instead of running it). Every
//! other duty of the loop is polled, so this tick bounds how long each
//! waits: 250 µs is 3 bytes at 115200 baud (UART0's FIFOs hold 32), a
//! tenth of a PS/2 bit's timeout, and 1/800 of the hardware watchdog.
//! Re-arming in the interrupt (not in the loop before WFI) means an alarm
//! that fires just before the WFI cannot leave the loop asleep.

use core::cell::RefCell;

use critical_section::Mutex;
use fugit::ExtU32;
use rp2040_hal::pac::{self, interrupt};
use rp2040_hal::timer::{Alarm, Alarm1};

/// How often the main loop wakes without any other interrupt, µs.
pub const PERIOD_US: u32 = 250;

static ALARM: Mutex<RefCell<Option<Alarm1>>> = Mutex::new(RefCell::new(None));

/// Starts the tick.
pub fn start(timer: &mut rp2040_hal::Timer) {
    let Some(mut alarm) = timer.alarm_1() else { return };
    alarm.enable_interrupt();
    let _ = alarm.schedule(PERIOD_US.micros());
    critical_section::with(|cs| ALARM.borrow(cs).replace(Some(alarm)));
    // SAFETY: the handler only touches `ALARM`, which is set up above.
    unsafe { pac::NVIC::unmask(pac::Interrupt::TIMER_IRQ_1) };
}

#[interrupt]
fn TIMER_IRQ_1() {
    critical_section::with(|cs| {
        if let Some(alarm) = ALARM.borrow(cs).borrow_mut().as_mut() {
            alarm.clear_interrupt();
            let _ = alarm.schedule(PERIOD_US.micros());
        }
    });
}
