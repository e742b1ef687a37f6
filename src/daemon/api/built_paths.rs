//! Stored paths as `GET /api/paths/{id}` answers them — with the curve the
//! robot follows and the heading marks — built once and kept, within a
//! byte budget, oldest out first. A stored path never changes; a deleted
//! one is dropped (and its id is never given again).

use std::collections::{HashMap, VecDeque};
use std::sync::Mutex;

use bytes::Bytes;

/// The cache's budget: a 100,000-point path's answer is about 8 MB.
pub const BUDGET_BYTES: usize = 32 << 20;

/// Answers by path id.
#[derive(Default)]
pub struct BuiltPaths {
    inner: Mutex<Inner>,
}

#[derive(Default)]
struct Inner {
    order: VecDeque<i64>,
    answers: HashMap<i64, Bytes>,
    bytes: usize,
}

impl BuiltPaths {
    /// The answer for path `id`, if built.
    pub fn get(&self, id: i64) -> Option<Bytes> {
        self.with(|c| c.answers.get(&id).cloned())
    }

    /// Keeps `answer` for path `id` (not if it alone exceeds the budget),
    /// dropping the oldest answers to stay within it.
    pub fn insert(&self, id: i64, answer: Bytes) {
        if answer.len() > BUDGET_BYTES {
            return;
        }
        self.with(|c| {
            if let Some(old) = c.answers.insert(id, answer.clone()) {
                c.bytes -= old.len();
                c.order.retain(|x| *x != id);
            }
            c.bytes += answer.len();
            c.order.push_back(id);
            while c.bytes > BUDGET_BYTES {
                let Some(oldest) = c.order.pop_front() else { break };
                if let Some(a) = c.answers.remove(&oldest) {
                    c.bytes -= a.len();
                }
            }
        });
    }

    /// Forgets path `id`.
    pub fn remove(&self, id: i64) {
        self.with(|c| {
            if let Some(a) = c.answers.remove(&id) {
                c.bytes -= a.len();
                c.order.retain(|x| *x != id);
            }
        });
    }

    fn with<R>(&self, f: impl FnOnce(&mut Inner) -> R) -> R {
        match self.inner.lock() {
            Ok(mut g) => f(&mut g),
            Err(p) => f(&mut p.into_inner()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn answers_are_kept_within_the_budget_oldest_out_first() {
        let c = BuiltPaths::default();
        let big = Bytes::from(vec![b'x'; BUDGET_BYTES / 3 + 1]);
        for id in 1..=3 {
            c.insert(id, big.clone());
        }
        assert!(c.get(1).is_none(), "the oldest made room");
        assert!(c.get(2).is_some() && c.get(3).is_some());
        c.remove(3);
        assert!(c.get(3).is_none());
        c.insert(9, Bytes::from(vec![0; BUDGET_BYTES + 1]));
        assert!(c.get(9).is_none(), "too big to keep");
        assert!(c.get(2).is_some(), "and nothing was dropped for it");
    }
}
