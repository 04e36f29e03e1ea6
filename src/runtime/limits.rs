//! Abuse limits kept in memory: a token bucket of requests per caller, and windows of failed
//! logins per account and per client address. Both answer "wait this long" instead of
//! queueing, so a flood costs the server a hash-map lookup per request.

use std::collections::HashMap;
use std::hash::Hash;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::time::Instant;

/// Above this many keys, stale entries are swept on insert (bounds memory under a flood of
/// distinct addresses).
const SWEEP_ABOVE: usize = 10_000;

/// A token bucket per key: `rate` tokens a second, at most `burst` saved up.
#[derive(Debug, Clone)]
pub struct RateLimiter<K> {
    rate_per_s: f64,
    burst: f64,
    buckets: Arc<Mutex<HashMap<K, Bucket>>>,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    tokens: f64,
    at: Instant,
}

impl<K: Hash + Eq + Clone> RateLimiter<K> {
    /// `rate_per_s` requests a second on average, `burst` at once.
    pub fn new(rate_per_s: u32, burst: u32) -> Self {
        Self {
            rate_per_s: f64::from(rate_per_s.max(1)),
            burst: f64::from(burst.max(1)),
            buckets: Arc::default(),
        }
    }

    /// Takes one token for `key`; `Err(wait)` when the bucket is empty.
    pub fn check(&self, key: &K) -> Result<(), Duration> {
        let now = Instant::now();
        let mut map = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        if map.len() > SWEEP_ABOVE {
            let full = Duration::from_secs_f64(self.burst / self.rate_per_s);
            map.retain(|_, b| now.duration_since(b.at) < full);
        }
        let b = map.entry(key.clone()).or_insert(Bucket {
            tokens: self.burst,
            at: now,
        });
        let refill = now.duration_since(b.at).as_secs_f64() * self.rate_per_s;
        b.tokens = (b.tokens + refill).min(self.burst);
        b.at = now;
        if b.tokens >= 1.0 {
            b.tokens -= 1.0;
            Ok(())
        } else {
            Err(Duration::from_secs_f64((1.0 - b.tokens) / self.rate_per_s))
        }
    }
}

/// Failed attempts per key within a window that starts at the first failure.
#[derive(Debug, Clone)]
pub struct FailureWindows<K> {
    max: u32,
    window: Duration,
    seen: Arc<Mutex<HashMap<K, Window>>>,
}

#[derive(Debug, Clone, Copy)]
struct Window {
    failures: u32,
    since: Instant,
}

impl<K: Hash + Eq + Clone> FailureWindows<K> {
    /// At most `max` failures per `window`.
    pub fn new(max: u32, window: Duration) -> Self {
        Self {
            max: max.max(1),
            window,
            seen: Arc::default(),
        }
    }

    /// `Err(wait)` while `key` has used up its failures.
    pub fn check(&self, key: &K) -> Result<(), Duration> {
        let now = Instant::now();
        let mut map = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        match map.get(key) {
            Some(w) if now.duration_since(w.since) >= self.window => {
                map.remove(key);
                Ok(())
            }
            Some(w) if w.failures >= self.max => Err(self.window - now.duration_since(w.since)),
            _ => Ok(()),
        }
    }

    /// Counts a failure of `key`.
    pub fn fail(&self, key: &K) {
        let now = Instant::now();
        let mut map = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        if map.len() > SWEEP_ABOVE {
            let window = self.window;
            map.retain(|_, w| now.duration_since(w.since) < window);
        }
        let w = map.entry(key.clone()).or_insert(Window {
            failures: 0,
            since: now,
        });
        if now.duration_since(w.since) >= self.window {
            *w = Window {
                failures: 0,
                since: now,
            };
        }
        w.failures = w.failures.saturating_add(1);
    }

    /// Forgets the failures of `key` (and of no other key).
    pub fn clear(&self, key: &K) {
        self.seen
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(key);
    }
}

/// Whole seconds to put in `Retry-After`: rounded up, at least 1.
pub fn retry_after_secs(wait: Duration) -> u64 {
    let s = wait.as_secs() + u64::from(wait.subsec_nanos() > 0);
    s.max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(start_paused = true)]
    async fn the_bucket_allows_its_burst_then_refills_at_its_rate() {
        let r = RateLimiter::new(10, 20);
        for _ in 0..20 {
            assert!(r.check(&1).is_ok());
        }
        let wait = r.check(&1).unwrap_err();
        assert!(wait <= Duration::from_millis(100), "{wait:?}");
        assert!(r.check(&2).is_ok(), "another key has its own bucket");
        tokio::time::advance(Duration::from_millis(250)).await;
        let ok = (0..5).filter(|_| r.check(&1).is_ok()).count();
        assert_eq!(ok, 2, "2.5 tokens refilled in 250 ms at 10/s");
    }

    #[tokio::test(start_paused = true)]
    async fn failures_lock_a_key_for_the_rest_of_the_window() {
        let f = FailureWindows::new(3, Duration::from_secs(60));
        for _ in 0..3 {
            assert!(f.check(&"a").is_ok());
            f.fail(&"a");
        }
        let wait = f.check(&"a").unwrap_err();
        assert_eq!(wait, Duration::from_secs(60));
        assert!(f.check(&"b").is_ok());
        tokio::time::advance(Duration::from_secs(59)).await;
        assert_eq!(retry_after_secs(f.check(&"a").unwrap_err()), 1);
        tokio::time::advance(Duration::from_secs(1)).await;
        assert!(f.check(&"a").is_ok(), "the window is over");
        f.fail(&"a");
        assert!(f.check(&"a").is_ok(), "a new window starts at one failure");
    }

    #[tokio::test(start_paused = true)]
    async fn clearing_one_key_leaves_the_others() {
        let f = FailureWindows::new(1, Duration::from_secs(60));
        f.fail(&"x");
        f.fail(&"y");
        f.clear(&"x");
        assert!(f.check(&"x").is_ok());
        assert!(f.check(&"y").is_err());
    }

    #[test]
    fn retry_after_rounds_up() {
        assert_eq!(retry_after_secs(Duration::ZERO), 1);
        assert_eq!(retry_after_secs(Duration::from_millis(1001)), 2);
        assert_eq!(retry_after_secs(Duration::from_secs(3)), 3);
    }
}
