//! Four motor channels for sign-magnitude H-bridge drivers (PWM + DIR, e.g.
//! Cytron MDD10A): the magnitude on a PWM slice's channel A at 20 kHz
//! (above hearing), the sign on the next GPIO.

use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;
use firmware_proto::mcu::hal::Pwm;
use rp2040_hal::gpio::bank0::{Gpio2, Gpio3, Gpio4, Gpio5, Gpio6, Gpio7, Gpio8, Gpio9};
use rp2040_hal::gpio::{DynPinId, FunctionNull, FunctionSioOutput, Pin, PullDown};
use rp2040_hal::pwm::{FreeRunning, Pwm1, Pwm2, Pwm3, Pwm4, Slice, Slices};

/// Counter top: duty 0..=255 maps to compare level 0..=255, and 255 is
/// fully on (level > top).
const TOP: u16 = 254;
/// 125 MHz / (24.5 × 255) = 20.0 kHz.
const DIV_INT: u8 = 24;
const DIV_FRAC: u8 = 8;

type Unused<I> = Pin<I, FunctionNull, PullDown>;
type Dir = Pin<DynPinId, FunctionSioOutput, PullDown>;

/// The four channels, index = the MCU's motor channel.
pub struct Motors {
    pwm1: Slice<Pwm1, FreeRunning>,
    pwm2: Slice<Pwm2, FreeRunning>,
    pwm3: Slice<Pwm3, FreeRunning>,
    pwm4: Slice<Pwm4, FreeRunning>,
    dir: [Dir; 4],
}

fn setup<I: rp2040_hal::pwm::SliceId>(s: &mut Slice<I, FreeRunning>) {
    s.set_top(TOP);
    s.set_div_int(DIV_INT);
    s.set_div_frac(DIV_FRAC);
    s.channel_a.set_duty_cycle(0).ok();
    s.enable();
}

impl Motors {
    /// Channels 0..3 on (PWM, DIR) = (GP2, GP3), (GP4, GP5), (GP6, GP7), (GP8, GP9).
    pub fn new(
        slices: Slices,
        m0: (Unused<Gpio2>, Unused<Gpio3>),
        m1: (Unused<Gpio4>, Unused<Gpio5>),
        m2: (Unused<Gpio6>, Unused<Gpio7>),
        m3: (Unused<Gpio8>, Unused<Gpio9>),
    ) -> Self {
        let (mut pwm1, mut pwm2, mut pwm3, mut pwm4) = (slices.pwm1, slices.pwm2, slices.pwm3, slices.pwm4);
        setup(&mut pwm1);
        setup(&mut pwm2);
        setup(&mut pwm3);
        setup(&mut pwm4);
        pwm1.channel_a.output_to(m0.0);
        pwm2.channel_a.output_to(m1.0);
        pwm3.channel_a.output_to(m2.0);
        pwm4.channel_a.output_to(m3.0);
        let dir = [
            m0.1.into_push_pull_output().into_dyn_pin(),
            m1.1.into_push_pull_output().into_dyn_pin(),
            m2.1.into_push_pull_output().into_dyn_pin(),
            m3.1.into_push_pull_output().into_dyn_pin(),
        ];
        Self { pwm1, pwm2, pwm3, pwm4, dir }
    }
}

impl Pwm for Motors {
    fn set_duty(&mut self, duty: [i16; 4]) {
        for (i, d) in duty.iter().enumerate() {
            // Direction before magnitude: a reversal never runs full the old way.
            let level = d.unsigned_abs().min(255);
            let _ = self.dir[i].set_state((*d < 0).into());
            let _ = match i {
                0 => self.pwm1.channel_a.set_duty_cycle(level),
                1 => self.pwm2.channel_a.set_duty_cycle(level),
                2 => self.pwm3.channel_a.set_duty_cycle(level),
                _ => self.pwm4.channel_a.set_duty_cycle(level),
            };
        }
    }
}
