//! Host-side streaming decoder over arbitrary chunks (needs `std`).
//!
//! Serial reads return whatever the driver had: half a frame, three frames,
//! line noise. [`StreamDecoder`] takes those chunks and hands back whole
//! results in order, so the host's read loop stays a plain loop.

use std::collections::VecDeque;

use serde::de::DeserializeOwned;

use crate::decoder::{DecoderStats, FrameDecoder};
use crate::frame::FrameError;

/// Decodes `T` messages from a byte stream of any chunking.
#[derive(Debug)]
pub struct StreamDecoder<T> {
    inner: FrameDecoder,
    ready: VecDeque<Result<T, FrameError>>,
}

impl<T: DeserializeOwned> Default for StreamDecoder<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: DeserializeOwned> StreamDecoder<T> {
    /// An empty decoder.
    pub fn new() -> Self {
        Self { inner: FrameDecoder::new(), ready: VecDeque::new() }
    }

    /// Appends received bytes; completed frames become available to [`Self::next_frame`].
    pub fn extend(&mut self, bytes: &[u8]) {
        let ready = &mut self.ready;
        self.inner.feed(bytes, |r| ready.push_back(r));
    }

    /// The next completed frame: a message or why it was dropped.
    pub fn next_frame(&mut self) -> Option<Result<T, FrameError>> {
        self.ready.pop_front()
    }

    /// The next good message, skipping (but counting) rejected frames.
    pub fn next_message(&mut self) -> Option<T> {
        while let Some(r) = self.ready.pop_front() {
            if let Ok(m) = r {
                return Some(m);
            }
        }
        None
    }

    /// Counts so far.
    pub fn stats(&self) -> &DecoderStats {
        self.inner.stats()
    }

    /// Drops any partial frame and undelivered results (after a reconnect).
    pub fn reset(&mut self) {
        self.inner.reset();
        self.ready.clear();
    }
}
