//! Rate-limited warnings: a robot that sends a bad message at 100 Hz gets one warning per
//! period, with a count of those held back, not 100 lines a second.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Rate-limited warnings: at most one per key per period, with the count of those held back.
pub struct Warner {
    /// At most one warning per key per this period.
    pub period: Duration,
    last: HashMap<String, (Instant, u64)>,
}

impl Warner {
    /// Warnings at most once per `period` per key.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            last: HashMap::new(),
        }
    }

    /// Logs `message` unless a warning of `key` was logged less than a period ago.
    pub fn warn(&mut self, key: &str, message: &str) {
        let now = Instant::now();
        match self.last.get_mut(key) {
            Some((at, held)) if now.duration_since(*at) < self.period => *held += 1,
            Some((at, held)) => {
                tracing::warn!("{message} ({} more like it not shown)", *held);
                *at = now;
                *held = 0;
            }
            None => {
                tracing::warn!("{message}");
                self.last.insert(key.to_string(), (now, 0));
            }
        }
    }
}
