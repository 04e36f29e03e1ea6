//! A trolley device's clock as the server sees it (trolley-socket protocol 2): the offset
//! between the device's clock and the fleet's, estimated from the device's answers to the
//! server's `clock` messages, and the conversion of a pose's `t_ms` to the fleet's clock.
//!
//! PURE: plain data and arithmetic, no tokio, no clock of its own: every time is passed in.
//! The trolley socket keeps one [`DeviceClock`] per socket (a new socket may be a rebooted
//! device with another clock).
//!
//! # The estimate (NTP's on-wire method, one way of it)
//! The server sends `server_ms = s` (fleet clock); the device answers with its own clock
//! `device_ms = d` when it answered; the answer comes back at `r` (fleet clock). With
//! `θ = device clock − fleet clock`, the device answered somewhere between `s` and `r`:
//! ```text
//! rtt = r − s
//! θ̂   = d − (s + rtt/2)            (the answer taken to be half way)
//! |θ − θ̂| ≤ rtt/2                  (whatever the delays each way)
//! ```
//! so the sample with the smallest round trip is the one to trust: of the last
//! [`SAMPLES`] it is taken ([`estimate`]). Its bound also tells a clock that *stepped* (set by
//! hand, or by the device's own time service): a new sample whose interval
//! `[θ̂ − rtt/2, θ̂ + rtt/2]` misses the chosen one's by more than [`STEP_SLACK_MS`] cannot be
//! the same clock, and the older samples are dropped.
//!
//! Rejected: averaging the samples (one slow answer, a GC pause or a busy Wi-Fi, pulls the
//! mean by half its delay; the minimum is not moved by slow answers at all), and the device's
//! own method, the minimum of `t_receive − t_sent` over one-way messages (it is the offset plus
//! the quickest one-way delay, biased by that delay; the echo halves the round trip instead).
//!
//! # Stamps
//! A pose's `t_ms` on the device clock is `t_ms − θ̂` on the fleet's ([`to_server_ms`]). A
//! stamp a little after the pose arrived is the estimate's error and is clamped to the arrival;
//! one more than [`MAX_LEAD_MS`] after it, or more than [`MAX_AGE_MS`] before it, means the
//! clocks disagree by more than any estimate allows (a device clock that stepped since the last
//! answer): the pose counts as unstamped, measured when it came, until the next answer shows
//! the new offset. Rejected: clamping those to the limits, which would move a pose on by a
//! second at its velocity on the strength of a clock known to be wrong.

use std::collections::VecDeque;

/// Clock answers the estimate chooses from: at one `clock` every 5 s, the last 40 s (long
/// enough to meet a quick answer, short enough that a drifting clock, 100 ppm at worst, moves
/// by 4 ms over it).
pub const SAMPLES: usize = 8;
/// `clock` messages an answer may still echo (older ones are forgotten; their answers are
/// refused): 20 s at one every 5 s.
pub const OUTSTANDING: usize = 4;
/// Two samples whose bounds miss each other by more than this come from a clock that stepped
/// between them [ms] (integer milliseconds on both clocks, and drift, account for a few).
pub const STEP_SLACK_MS: f64 = 20.0;
/// A stamp at most this long after its pose arrived is the estimate's error: clamped to the
/// arrival [ms]; a later one is not taken.
pub const MAX_LEAD_MS: u64 = 250;
/// A stamp more than this long before its pose arrived is not taken [ms] (the default
/// `TILLWAY_POSE_STALE_MS`: a pose that old would have stopped the trolley).
pub const MAX_AGE_MS: u64 = 2_000;

/// One answer to a `clock` message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockSample {
    /// When the server sent its `clock` [ms, fleet clock].
    pub sent_ms: u64,
    /// The device clock when it answered [ms, device clock].
    pub device_ms: i64,
    /// When the answer came [ms, fleet clock]; not before `sent_ms`.
    pub received_ms: u64,
}

impl ClockSample {
    /// The round trip [ms].
    pub fn rtt_ms(&self) -> u64 {
        self.received_ms.saturating_sub(self.sent_ms)
    }

    /// Device clock − fleet clock, the answer taken to be half way through the round trip
    /// [ms]; the true offset is within `rtt/2` of it.
    pub fn offset_ms(&self) -> f64 {
        self.device_ms as f64 - (self.sent_ms as f64 + self.rtt_ms() as f64 / 2.0)
    }

    /// Whether this sample and `other` can come from the same clock (their bounds meet, within
    /// [`STEP_SLACK_MS`]).
    fn agrees_with(&self, other: &ClockSample) -> bool {
        let apart = (self.offset_ms() - other.offset_ms()).abs();
        apart <= (self.rtt_ms() + other.rtt_ms()) as f64 / 2.0 + STEP_SLACK_MS
    }
}

/// Device clock − fleet clock from `samples` [ms]: the offset of the sample with the smallest
/// round trip (the earliest of equals); `None` without samples.
///
/// ```
/// use tillway::runtime::fleet::clock::{ClockSample, estimate};
/// // A device clock 5000 ms ahead. Sent at 100, answered at 5104, back at 110: rtt 10,
/// // offset 5104 − 105 = 4999. Sent at 200, answered at 5201, back at 202: rtt 2, 5000.
/// let s = [
///     ClockSample { sent_ms: 100, device_ms: 5_104, received_ms: 110 },
///     ClockSample { sent_ms: 200, device_ms: 5_201, received_ms: 202 },
/// ];
/// assert_eq!(estimate(&s), Some(5_000.0));
/// ```
pub fn estimate(samples: &[ClockSample]) -> Option<f64> {
    best(samples.iter()).map(ClockSample::offset_ms)
}

fn best<'a>(samples: impl Iterator<Item = &'a ClockSample>) -> Option<&'a ClockSample> {
    // `min_by_key` keeps the first of equal keys.
    samples.min_by_key(|s| s.rtt_ms())
}

/// A pose stamped `t_ms` on the device clock, which arrived at `received_ms` (fleet clock):
/// when it was measured on the fleet clock, given `offset_ms` (device − fleet); `None` when
/// the stamp is not to be trusted (see the module doc).
///
/// ```
/// use tillway::runtime::fleet::clock::to_server_ms;
/// // Device clock 5000 ms ahead; stamped 5300 (fleet 300), arrived at 340: 40 ms old.
/// assert_eq!(to_server_ms(5_300, 5_000.0, 340), Some(300));
/// // 20 ms after its arrival: the estimate's error, clamped.
/// assert_eq!(to_server_ms(5_360, 5_000.0, 340), Some(340));
/// // 3 s old, or a second ahead: not taken.
/// assert_eq!(to_server_ms(2_340, 5_000.0, 3_340), None);
/// assert_eq!(to_server_ms(6_340, 5_000.0, 340), None);
/// ```
pub fn to_server_ms(t_ms: i64, offset_ms: f64, received_ms: u64) -> Option<u64> {
    let at = (t_ms as f64 - offset_ms).round();
    let received = received_ms as f64;
    if !at.is_finite() || at > received + MAX_LEAD_MS as f64 || at < received - MAX_AGE_MS as f64 {
        return None;
    }
    Some(at.clamp(0.0, received) as u64)
}

/// Why a `clock` answer was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClockError {
    /// It echoes no `clock` this socket sent lately (or one answered already).
    #[error(
        "clock: server_ms {0} is not one of the last {OUTSTANDING} clock messages of this socket"
    )]
    NotSent(u64),
}

/// One socket's view of its device's clock: the `clock` messages it sent that are still
/// unanswered, and the last answers.
#[derive(Debug, Clone, Default)]
pub struct DeviceClock {
    sent: VecDeque<u64>,
    samples: VecDeque<ClockSample>,
}

impl DeviceClock {
    /// A socket that has sent nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// A `clock` with `server_ms` went out.
    pub fn sent(&mut self, server_ms: u64) {
        if self.sent.len() == OUTSTANDING {
            self.sent.pop_front();
        }
        self.sent.push_back(server_ms);
    }

    /// The device answered the `clock` of `server_ms` with its clock `device_ms`; the answer
    /// came at `received_ms` (fleet clock). Refused unless it echoes an unanswered `clock`.
    pub fn answer(
        &mut self,
        server_ms: u64,
        device_ms: i64,
        received_ms: u64,
    ) -> Result<(), ClockError> {
        let Some(i) = self.sent.iter().position(|&s| s == server_ms) else {
            return Err(ClockError::NotSent(server_ms));
        };
        self.sent.remove(i);
        let sample = ClockSample {
            sent_ms: server_ms,
            device_ms,
            received_ms: received_ms.max(server_ms),
        };
        if best(self.samples.iter()).is_some_and(|b| !sample.agrees_with(b)) {
            // The clock stepped: what it said before is about another clock.
            self.samples.clear();
        }
        if self.samples.len() == SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(sample);
        Ok(())
    }

    /// Whether the device has answered a `clock` (it speaks protocol 2).
    pub fn answered(&self) -> bool {
        !self.samples.is_empty()
    }

    /// Device clock − fleet clock [ms]; `None` before the first answer.
    pub fn offset_ms(&self) -> Option<f64> {
        best(self.samples.iter()).map(ClockSample::offset_ms)
    }

    /// When a pose stamped `t_ms` (device clock) that arrived at `received_ms` was measured
    /// (fleet clock); `None` while the offset is unknown or the stamp is not to be trusted.
    pub fn measured_ms(&self, t_ms: i64, received_ms: u64) -> Option<u64> {
        to_server_ms(t_ms, self.offset_ms()?, received_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(sent_ms: u64, offset: i64, there_ms: u64, back_ms: u64) -> ClockSample {
        // The device answers `there_ms` after `sent_ms` (true time), on a clock `offset` ahead.
        ClockSample {
            sent_ms,
            device_ms: (sent_ms + there_ms) as i64 + offset,
            received_ms: sent_ms + there_ms + back_ms,
        }
    }

    #[test]
    fn the_quickest_round_trip_is_chosen() {
        assert_eq!(estimate(&[]), None);
        // Offset 987654; round trips 40, 6, 90 ms, each split unevenly.
        let s = [
            sample(1_000, 987_654, 30, 10),
            sample(6_000, 987_654, 4, 2),
            sample(11_000, 987_654, 10, 80),
        ];
        // 6000 + 4 + 987654 − (6000 + 3) = 987655: the offset within rtt/2 = 3 ms.
        assert_eq!(estimate(&s), Some(987_655.0));
        // The slow ones alone are farther off, but within their own rtt/2.
        let slow = estimate(&[s[0], s[2]]).unwrap();
        assert_eq!(slow, 987_664.0);
        assert!((slow - 987_654.0).abs() <= 20.0);
        // Of equal round trips, the first.
        let tie = [sample(0, 100, 1, 3), sample(50, 100, 3, 1)];
        assert_eq!(estimate(&tie), Some(99.0));
    }

    #[test]
    fn skewed_clocks_either_way_are_estimated() {
        for offset in [-3_600_000, -1, 0, 1, 987_654, 1_765_629_000_123] {
            let s = [sample(500, offset, 2, 2), sample(5_500, offset, 7, 1)];
            assert_eq!(estimate(&s), Some(offset as f64), "{offset}");
        }
    }

    #[test]
    fn jittery_answers_land_within_the_quickest_half_round_trip() {
        // A fixed pseudo-random jitter (an LCG): delays of 0–199 ms each way.
        let mut x = 12_345u64;
        let mut jitter = || {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (x >> 33) % 200
        };
        let mut c = DeviceClock::new();
        let offset = -42_000i64;
        let mut quickest = u64::MAX;
        for k in 0..SAMPLES as u64 {
            let s = sample(5_000 * k, offset, jitter(), jitter());
            quickest = quickest.min(s.rtt_ms());
            c.sent(s.sent_ms);
            c.answer(s.sent_ms, s.device_ms, s.received_ms).unwrap();
        }
        let e = c.offset_ms().unwrap();
        assert!(
            (e - offset as f64).abs() <= quickest as f64 / 2.0,
            "{e} vs {offset}, quickest round trip {quickest}"
        );
        // The jitter left a quick answer to find: the bound above means something.
        assert!(quickest < 100, "{quickest}");
    }

    #[test]
    fn answers_must_echo_a_clock_this_socket_sent() {
        let mut c = DeviceClock::new();
        assert!(!c.answered());
        assert_eq!(c.answer(4_242, 1, 4_250), Err(ClockError::NotSent(4_242)));
        c.sent(100);
        c.answer(100, 5_103, 106).unwrap();
        assert!(c.answered());
        assert_eq!(c.offset_ms(), Some(5_000.0));
        // Each once.
        assert_eq!(c.answer(100, 5_103, 106), Err(ClockError::NotSent(100)));
        // Only the last few are remembered.
        for s in 1..=(OUTSTANDING as u64 + 1) {
            c.sent(1_000 * s);
        }
        assert_eq!(
            c.answer(1_000, 6_000, 1_001),
            Err(ClockError::NotSent(1_000))
        );
        assert!(c.answer(2_000, 7_000, 2_001).is_ok());
    }

    #[test]
    fn a_clock_that_steps_is_followed_at_its_next_answer() {
        let mut c = DeviceClock::new();
        let mut answer = |sent: u64, offset: i64, rtt: u64| {
            c.sent(sent);
            c.answer(sent, (sent + rtt / 2) as i64 + offset, sent + rtt)
                .unwrap();
            c.offset_ms().unwrap()
        };
        assert_eq!(answer(0, 1_000, 2), 1_000.0);
        // Slower answers of the same clock do not move it.
        assert_eq!(answer(5_000, 1_000, 60), 1_000.0);
        // A slow answer a little off, within its bound: the same clock, not taken.
        assert_eq!(answer(10_000, 1_025, 60), 1_000.0);
        // Set back by 10 s: the next answer is believed at once, slow as it is.
        assert_eq!(answer(15_000, -9_000, 60), -9_000.0);
        assert_eq!(answer(20_000, -9_000, 4), -9_000.0);
    }

    #[test]
    fn stamps_are_converted_clamped_or_refused() {
        let offset = 987_654.0;
        let dev = |fleet_ms: i64| fleet_ms + 987_654;
        // 120 ms old.
        assert_eq!(to_server_ms(dev(10_000), offset, 10_120), Some(10_000));
        // Arrived the instant it was measured; a few ms "after": the estimate's error.
        assert_eq!(to_server_ms(dev(10_120), offset, 10_120), Some(10_120));
        assert_eq!(to_server_ms(dev(10_130), offset, 10_120), Some(10_120));
        // The limits, and just past them.
        let lead = MAX_LEAD_MS as i64;
        let age = MAX_AGE_MS as i64;
        assert_eq!(
            to_server_ms(dev(10_120 + lead), offset, 10_120),
            Some(10_120)
        );
        assert_eq!(to_server_ms(dev(10_121 + lead), offset, 10_120), None);
        assert_eq!(to_server_ms(dev(10_120 - age), offset, 10_120), Some(8_120));
        assert_eq!(to_server_ms(dev(10_119 - age), offset, 10_120), None);
        // Never before the fleet started.
        assert_eq!(to_server_ms(dev(-50), offset, 100), Some(0));
        // A fractional estimate rounds.
        assert_eq!(to_server_ms(1_000, 0.5, 2_000), Some(1_000));
        assert_eq!(to_server_ms(1_000, -0.5, 2_000), Some(1_001));
        // Without an answer the socket knows no offset: unstamped.
        let c = DeviceClock::new();
        assert_eq!(c.measured_ms(dev(10_000), 10_120), None);
    }
}
