//! Battery voltage on ADC0 (GP26) through a 100 kΩ / 22 kΩ divider: up to
//! 18.3 V reads within the ADC's 3.3 V (a 3S Li-ion pack is 9–12.6 V).

use rp2040_hal::adc::{Adc, AdcPin};
use rp2040_hal::gpio::bank0::Gpio26;
use rp2040_hal::gpio::{FunctionNull, FunctionSioInput, Pin, PullDown, PullNone};
use rp2040_hal::pac::{ADC, RESETS};

/// Divider ratio numerator and denominator: (100 k + 22 k) / 22 k.
const DIVIDER: (u32, u32) = (122, 22);
/// The ADC's reference, mV, and full scale.
const VREF_MV: u32 = 3300;
const FULL_SCALE: u32 = 4095;

/// The ADC and its pin.
pub struct Battery {
    adc: Adc,
    pin: AdcPin<Pin<Gpio26, FunctionSioInput, PullNone>>,
}

impl Battery {
    /// Takes the ADC and GP26.
    pub fn new(adc: ADC, pin: Pin<Gpio26, FunctionNull, PullDown>, resets: &mut RESETS) -> Self {
        let adc = Adc::new(adc, resets);
        let pin = AdcPin::new(pin.into_floating_input()).expect("GP26 is an ADC pin");
        Self { adc, pin }
    }
}

impl firmware_proto::mcu::hal::Battery for Battery {
    fn millivolts(&mut self) -> u16 {
        let raw: u16 = self.adc.read(&mut self.pin).unwrap_or(0);
        (raw as u32 * VREF_MV * DIVIDER.0 / (FULL_SCALE * DIVIDER.1)).min(u16::MAX as u32) as u16
    }
}
