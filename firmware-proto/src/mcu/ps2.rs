//! PS/2 mouse packet decoding (the standard 3-byte packet).
//!
//! ```text
//! byte 0:  b7 Y overflow | b6 X overflow | b5 Y sign | b4 X sign | b3 always 1 | b2 M | b1 R | b0 L
//! byte 1:  X movement, low 8 bits of a 9-bit two's-complement value (sign in byte 0 b4)
//! byte 2:  Y movement, low 8 bits, sign in byte 0 b5; positive Y = away from the user
//! ```
//!
//! The host side of the protocol below it — bits, parity, Reset, remote
//! mode, the `0xFA` acknowledge of each Read Data poll — is
//! [`super::ps2_host`]; a board moves its bits and hands complete packets to
//! this decoder. Sync is kept by bit 3 of the first byte and
//! by a gap timeout: a byte arriving long after the previous one starts a
//! new packet, as Linux's psmouse driver does.

/// A byte more than this long after the previous one starts a new packet.
pub const PACKET_GAP_US: u32 = 3_000;

/// One decoded movement report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ps2Packet {
    /// X movement in counts, −256..=255.
    pub dx: i16,
    /// Y movement in counts, −256..=255 (positive = away from the user).
    pub dy: i16,
    /// The X counter overflowed: `dx` is meaningless.
    pub x_overflow: bool,
    /// The Y counter overflowed: `dy` is meaningless.
    pub y_overflow: bool,
    /// Button bits (b0 left, b1 right, b2 middle).
    pub buttons: u8,
}

impl Ps2Packet {
    /// Encodes the packet as the mouse would send it (used by the twin).
    /// `dx`, `dy` are clamped to the 9-bit range.
    pub const fn to_bytes(&self) -> [u8; 3] {
        let dx = clamp9(self.dx);
        let dy = clamp9(self.dy);
        let mut b0 = 0x08 | (self.buttons & 0x07);
        if dx < 0 {
            b0 |= 0x10;
        }
        if dy < 0 {
            b0 |= 0x20;
        }
        if self.x_overflow {
            b0 |= 0x40;
        }
        if self.y_overflow {
            b0 |= 0x80;
        }
        [b0, dx as u8, dy as u8]
    }
}

const fn clamp9(v: i16) -> i16 {
    if v < -256 {
        -256
    } else if v > 255 {
        255
    } else {
        v
    }
}

/// Why a byte did not fit a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ps2Error {
    /// A first byte without bit 3 set: the stream is out of sync; the byte is dropped.
    Sync,
}

/// Reassembles packets from a mouse's byte stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ps2Decoder {
    bytes: [u8; 3],
    idx: u8,
    last_byte_us: u32,
}

impl Ps2Decoder {
    /// A decoder waiting for the first byte of a packet.
    pub const fn new() -> Self {
        Self { bytes: [0; 3], idx: 0, last_byte_us: 0 }
    }

    /// Pushes one byte received at `now_us`; returns a packet when one completes.
    pub fn push(&mut self, byte: u8, now_us: u32) -> Option<Result<Ps2Packet, Ps2Error>> {
        if self.idx > 0 && now_us.wrapping_sub(self.last_byte_us) > PACKET_GAP_US {
            self.idx = 0;
        }
        self.last_byte_us = now_us;
        if self.idx == 0 && byte & 0x08 == 0 {
            return Some(Err(Ps2Error::Sync));
        }
        self.bytes[self.idx as usize] = byte;
        self.idx += 1;
        if self.idx < 3 {
            return None;
        }
        self.idx = 0;
        let [b0, x, y] = self.bytes;
        let nine = |low: u8, neg: bool| if neg { low as i16 - 256 } else { low as i16 };
        Some(Ok(Ps2Packet {
            dx: nine(x, b0 & 0x10 != 0),
            dy: nine(y, b0 & 0x20 != 0),
            x_overflow: b0 & 0x40 != 0,
            y_overflow: b0 & 0x80 != 0,
            buttons: b0 & 0x07,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: [u8; 3]) -> Ps2Packet {
        let mut d = Ps2Decoder::new();
        assert_eq!(d.push(bytes[0], 0), None);
        assert_eq!(d.push(bytes[1], 100), None);
        d.push(bytes[2], 200).unwrap().unwrap()
    }

    #[test]
    fn positive_negative_and_extremes() {
        let p = decode([0x08, 5, 7]);
        assert_eq!((p.dx, p.dy), (5, 7));
        // X = -1 (0x1FF), Y = -256 (0x100).
        let p = decode([0x08 | 0x10 | 0x20, 0xFF, 0x00]);
        assert_eq!((p.dx, p.dy), (-1, -256));
        let p = decode([0x08, 0xFF, 0x80]);
        assert_eq!((p.dx, p.dy), (255, 128));
    }

    #[test]
    fn overflow_bits() {
        let p = decode([0x08 | 0x40, 0xFF, 0]);
        assert!(p.x_overflow && !p.y_overflow);
        let p = decode([0x08 | 0x80 | 0x20, 0, 0x00]);
        assert!(p.y_overflow && !p.x_overflow);
        assert_eq!(p.dy, -256);
    }

    #[test]
    fn encode_decode_every_value() {
        for dx in -256..=255i16 {
            for dy in [-256i16, -1, 0, 1, 255] {
                let pkt = Ps2Packet { dx, dy, x_overflow: false, y_overflow: dy == 255, buttons: 1 };
                assert_eq!(decode(pkt.to_bytes()), pkt);
            }
        }
    }

    #[test]
    fn resyncs_on_bit3_and_on_gap() {
        let mut d = Ps2Decoder::new();
        assert_eq!(d.push(0x00, 0), Some(Err(Ps2Error::Sync)));
        // A lone first byte, then a long gap: the next byte starts a packet.
        assert_eq!(d.push(0x08, 10), None);
        assert_eq!(d.push(0x08 | 0x10, 10 + PACKET_GAP_US + 1), None);
        assert_eq!(d.push(0xFE, 10 + PACKET_GAP_US + 2), None);
        let p = d.push(3, 10 + PACKET_GAP_US + 3).unwrap().unwrap();
        assert_eq!((p.dx, p.dy), (-2, 3));
    }
}
