//! One direction of the UART: byte timing at the configured baud, and line faults.
//!
//! A pseudo-terminal delivers bytes instantly and a lockstep run has no wire
//! at all, so the twin adds the line itself: each write occupies the line for
//! 10 bits per byte (8N1) after whatever is still being sent, and is delivered
//! when its last byte has arrived — a receiver cannot act on half a frame, so
//! frame-level delivery loses nothing and keeps lockstep fast.

use std::collections::VecDeque;

use super::rng::Rng;

/// One direction of a serial line.
#[derive(Debug, Clone)]
pub struct Line {
    byte_us: f64,
    free_at_us: f64,
    bytes: Vec<u8>,
    read_pos: usize,
    chunks: VecDeque<(u64, usize)>,
    rng: Rng,
    corrupt_rate: f64,
    drop_rate: f64,
    /// While set, everything sent is lost.
    pub cut: bool,
    /// Bytes corrupted so far.
    pub corrupted: u64,
    /// Bytes lost so far (drops and cuts).
    pub lost: u64,
}

impl Line {
    /// A line at `baud` with per-byte corruption and drop probabilities.
    pub fn new(baud: u32, corrupt_rate: f64, drop_rate: f64, rng: Rng) -> Self {
        Self {
            byte_us: 10.0 * 1e6 / baud.max(1) as f64,
            free_at_us: 0.0,
            bytes: Vec::new(),
            read_pos: 0,
            chunks: VecDeque::new(),
            rng,
            corrupt_rate,
            drop_rate,
            cut: false,
            corrupted: 0,
            lost: 0,
        }
    }

    /// Sends `data` at time `now_us`.
    pub fn send(&mut self, data: &[u8], now_us: u64) {
        if data.is_empty() {
            return;
        }
        if self.cut {
            self.lost += data.len() as u64;
            return;
        }
        let before = self.bytes.len();
        if self.corrupt_rate > 0.0 || self.drop_rate > 0.0 {
            for &b in data {
                if self.rng.chance(self.drop_rate) {
                    self.lost += 1;
                    continue;
                }
                let mut b = b;
                if self.rng.chance(self.corrupt_rate) {
                    b ^= 1 << (self.rng.next_u64() % 8);
                    self.corrupted += 1;
                }
                self.bytes.push(b);
            }
        } else {
            self.bytes.extend_from_slice(data);
        }
        let n = self.bytes.len() - before;
        let start = self.free_at_us.max(now_us as f64);
        self.free_at_us = start + n as f64 * self.byte_us;
        self.chunks.push_back((self.free_at_us.ceil() as u64, n));
    }

    /// Appends to `out` every byte that has arrived by `now_us`.
    #[inline]
    pub fn receive(&mut self, now_us: u64, out: &mut Vec<u8>) {
        while let Some(&(due, n)) = self.chunks.front() {
            if due > now_us {
                break;
            }
            self.chunks.pop_front();
            out.extend_from_slice(&self.bytes[self.read_pos..self.read_pos + n]);
            self.read_pos += n;
        }
        if self.read_pos == self.bytes.len() {
            self.bytes.clear();
            self.read_pos = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_take_ten_bits_each_and_queue_behind_each_other() {
        let mut l = Line::new(115_200, 0.0, 0.0, Rng::new(1));
        l.send(&[1; 23], 1000);
        l.send(&[2; 10], 1000);
        let mut out = Vec::new();
        l.receive(1000 + 1996, &mut out);
        assert!(out.is_empty(), "23 bytes need 1997 µs at 115200 baud");
        l.receive(1000 + 1997, &mut out);
        assert_eq!(out.len(), 23);
        l.receive(1000 + 1997 + 868, &mut out);
        assert_eq!(out.len(), 33);
    }

    #[test]
    fn cut_and_corruption() {
        let mut l = Line::new(115_200, 1.0, 0.0, Rng::new(1));
        l.send(&[0u8; 100], 0);
        let mut out = Vec::new();
        l.receive(u64::MAX, &mut out);
        assert!(out.iter().all(|b| b.count_ones() == 1), "every byte has one bit flipped");
        l.cut = true;
        l.send(&[1, 2, 3], 0);
        out.clear();
        l.receive(u64::MAX, &mut out);
        assert!(out.is_empty());
        assert_eq!(l.lost, 3);
    }
}
