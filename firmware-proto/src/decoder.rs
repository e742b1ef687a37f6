//! A byte-at-a-time frame decoder with a fixed buffer, for both ends.
//!
//! It never allocates and never panics: bytes accumulate until a `0x00`
//! delimiter, then the frame is decoded in place. Anything longer than
//! [`MAX_ENCODED_LEN`] is dropped up to the next delimiter and counted as
//! oversize; every rejected frame is counted by kind.

use serde::de::DeserializeOwned;

use crate::frame::{FrameError, MAX_ENCODED_LEN, decode_frame};

/// Running counts kept by a [`FrameDecoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Bytes pushed into the decoder.
    pub bytes: u64,
    /// Frames decoded into a message.
    pub frames_ok: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Frames with invalid COBS or too short to hold a message.
    pub cobs_errors: u64,
    /// Frames with a good CRC that are not a known message.
    pub decode_errors: u64,
    /// Runs of bytes longer than [`MAX_ENCODED_LEN`] without a delimiter.
    pub oversize: u64,
}

impl DecoderStats {
    /// Every rejected frame, whatever the reason.
    pub const fn frames_bad(&self) -> u64 {
        self.crc_errors + self.cobs_errors + self.decode_errors + self.oversize
    }

    fn count(&mut self, err: &FrameError) {
        match err {
            FrameError::Crc { .. } => self.crc_errors += 1,
            FrameError::Cobs | FrameError::TooShort(_) => self.cobs_errors += 1,
            FrameError::Decode | FrameError::TrailingBytes(_) => self.decode_errors += 1,
            FrameError::Oversize => self.oversize += 1,
        }
    }
}

/// Streaming frame decoder over a fixed `N`-byte buffer.
#[derive(Debug, Clone)]
pub struct FrameDecoder<const N: usize = MAX_ENCODED_LEN> {
    buf: [u8; N],
    len: usize,
    overflowed: bool,
    stats: DecoderStats,
}

impl<const N: usize> Default for FrameDecoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> FrameDecoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; N],
            len: 0,
            overflowed: false,
            stats: DecoderStats {
                bytes: 0,
                frames_ok: 0,
                crc_errors: 0,
                cobs_errors: 0,
                decode_errors: 0,
                oversize: 0,
            },
        }
    }

    /// Counts so far.
    pub const fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Forgets a partly received frame (after a reconnect, say); keeps the counts.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
    }

    /// Pushes one byte; at a delimiter that ends a non-empty frame, returns
    /// the decoded message or why it was rejected.
    pub fn push<T: DeserializeOwned>(&mut self, byte: u8) -> Option<Result<T, FrameError>> {
        self.stats.bytes += 1;
        if byte != 0 {
            if self.len < N {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let result = if self.overflowed {
            Err(FrameError::Oversize)
        } else if self.len == 0 {
            // Back-to-back delimiters (or the leading one of a frame).
            return None;
        } else {
            decode_frame(&mut self.buf[..self.len])
        };
        self.reset();
        match &result {
            Ok(_) => self.stats.frames_ok += 1,
            Err(e) => self.stats.count(e),
        }
        Some(result)
    }

    /// Pushes a chunk of bytes, handing every completed frame to `on_frame`.
    pub fn feed<T: DeserializeOwned>(
        &mut self,
        bytes: &[u8],
        mut on_frame: impl FnMut(Result<T, FrameError>),
    ) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                on_frame(r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{HostMsg, MAX_FRAME_LEN, encode_frame};

    fn frame(msg: &HostMsg) -> ([u8; MAX_FRAME_LEN], usize) {
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(msg, &mut out).unwrap();
        (out, n)
    }

    #[test]
    fn oversize_is_dropped_then_the_next_frame_decodes() {
        let mut dec = FrameDecoder::<MAX_ENCODED_LEN>::new();
        for _ in 0..MAX_ENCODED_LEN + 10 {
            assert!(dec.push::<HostMsg>(0x55).is_none());
        }
        let (f, n) = frame(&HostMsg::Ping { nonce: 3 });
        let mut got = [None, None];
        let mut i = 0;
        dec.feed::<HostMsg>(&f[..n], |r| {
            got[i] = Some(r);
            i += 1;
        });
        assert_eq!(got[0], Some(Err(FrameError::Oversize)));
        assert_eq!(got[1], Some(Ok(HostMsg::Ping { nonce: 3 })));
        assert_eq!(dec.stats().oversize, 1);
        assert_eq!(dec.stats().frames_ok, 1);
    }

    #[test]
    fn idle_delimiters_produce_nothing() {
        let mut dec = FrameDecoder::<MAX_ENCODED_LEN>::new();
        for _ in 0..10 {
            assert!(dec.push::<HostMsg>(0).is_none());
        }
        assert_eq!(dec.stats().frames_bad(), 0);
    }
}
