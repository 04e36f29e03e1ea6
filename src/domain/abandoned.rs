//! The abandoned clock: which open bills have gone quiet for too long.
//!
//! Owns: [`OpenBills`]. Pure: the caller brings every time (wall clock, ms since the Unix epoch,
//! the clock the bill log's `created_ms` is on) and carries out what it answers; the runtime
//! (`runtime::alerts`) raises and ends the `abandoned` alert from it.
//!
//! A trolley's open bill (one that has something in its log) starts its clock at its latest
//! change (a scan, a void, a cancelled checkout). When no change comes for the limit
//! (`TILLWAY_ABANDONED_MS`), the trolley is due, once per quiet spell: [`OpenBills::due`] answers
//! it one time. A new change starts the clock again and ends the spell; a bill that is no longer
//! open (checked out, paid, closed as abandoned) has no clock.
//!
//! Rejected: counting from the bill's first scan (a slow, careful customer would be "abandoned"
//! while scanning) and from the trip's phase (a trolley shopping with an empty bill was never
//! used: nothing to return).

use std::collections::BTreeMap;

/// One open bill's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Clock {
    /// Its latest change [ms since the Unix epoch].
    since_ms: u64,
    /// Whether it was answered due in this quiet spell.
    raised: bool,
}

/// The clocks of every open bill, by trolley.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OpenBills {
    limit_ms: u64,
    clocks: BTreeMap<u32, Clock>,
}

impl OpenBills {
    /// No open bill yet; a bill quiet for `limit_ms` [ms] is due.
    pub fn new(limit_ms: u64) -> OpenBills {
        OpenBills {
            limit_ms,
            clocks: BTreeMap::new(),
        }
    }

    /// Trolley `trolley`'s open bill changed at `at_ms`: its clock starts again. Answers whether
    /// it had been due (its alert is over).
    pub fn changed(&mut self, trolley: u32, at_ms: u64) -> bool {
        let old = self.clocks.insert(
            trolley,
            Clock {
                since_ms: at_ms,
                raised: false,
            },
        );
        old.is_some_and(|c| c.raised)
    }

    /// Trolley `trolley`'s bill is not open any more (or it has none). Answers whether it had
    /// been due.
    pub fn closed(&mut self, trolley: u32) -> bool {
        self.clocks.remove(&trolley).is_some_and(|c| c.raised)
    }

    /// Starts again from what is stored: each open bill and its latest change. A bill whose
    /// latest change is the one already known keeps whether it was due (a resync raises nothing
    /// twice); the trolleys whose alert is over (their bill closed or changed) are answered.
    pub fn reset(&mut self, open: impl IntoIterator<Item = (u32, u64)>) -> Vec<u32> {
        let open: BTreeMap<u32, u64> = open.into_iter().collect();
        let mut over = Vec::new();
        let mut next = BTreeMap::new();
        for (&trolley, &since_ms) in &open {
            let known = self.clocks.get(&trolley);
            let raised = match known {
                Some(c) if c.since_ms == since_ms => c.raised,
                Some(c) => {
                    if c.raised {
                        over.push(trolley);
                    }
                    false
                }
                None => false,
            };
            next.insert(trolley, Clock { since_ms, raised });
        }
        for (&trolley, c) in &self.clocks {
            if c.raised && !open.contains_key(&trolley) {
                over.push(trolley);
            }
        }
        over.sort_unstable();
        self.clocks = next;
        over
    }

    /// The trolleys whose open bill has had no change for the limit at `now_ms`, each with the
    /// time of its latest change; each is answered once per quiet spell.
    pub fn due(&mut self, now_ms: u64) -> Vec<(u32, u64)> {
        let limit = self.limit_ms;
        self.clocks
            .iter_mut()
            .filter(|(_, c)| !c.raised && now_ms.saturating_sub(c.since_ms) >= limit)
            .map(|(&trolley, c)| {
                c.raised = true;
                (trolley, c.since_ms)
            })
            .collect()
    }

    /// Whether trolley `trolley`'s open bill is due now (answered by [`OpenBills::due`]).
    pub fn is_due(&self, trolley: u32) -> bool {
        self.clocks.get(&trolley).is_some_and(|c| c.raised)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const MIN: u64 = 60_000;

    #[test]
    fn issue_13_a_quiet_open_bill_is_due_once_and_a_scan_starts_its_clock_again() {
        let mut b = OpenBills::new(30 * MIN);
        assert!(!b.changed(4, 1_000));
        b.changed(5, 1_000 + 10 * MIN);
        assert_eq!(b.due(1_000 + 30 * MIN - 1), []);
        assert_eq!(b.due(1_000 + 30 * MIN), [(4, 1_000)]);
        // Once per quiet spell.
        assert_eq!(b.due(1_000 + 35 * MIN), []);
        assert!(b.is_due(4) && !b.is_due(5));
        // A scan ends it and starts the clock again.
        assert!(b.changed(4, 1_000 + 36 * MIN));
        assert!(!b.is_due(4));
        assert_eq!(b.due(1_000 + 40 * MIN), [(5, 1_000 + 10 * MIN)]);
        assert_eq!(b.due(1_000 + 66 * MIN), [(4, 1_000 + 36 * MIN)]);
        // Checked out (or returned): no clock; it had been due.
        assert!(b.closed(4));
        assert!(!b.closed(4));
        assert!(!b.closed(9), "a trolley without an open bill");
        assert_eq!(b.due(u64::MAX), []);
    }

    #[test]
    fn issue_13_a_resync_from_the_store_raises_nothing_twice() {
        let mut b = OpenBills::new(10);
        b.changed(1, 0);
        b.changed(2, 0);
        b.changed(3, 0);
        assert_eq!(b.due(10).len(), 3);
        // Stored: 1 unchanged, 2 scanned since, 3 no longer open, 4 new.
        assert_eq!(b.reset([(1, 0), (2, 15), (4, 0)]), [2, 3]);
        assert!(b.is_due(1) && !b.is_due(2) && !b.is_due(3));
        assert_eq!(b.due(20), [(4, 0)]);
        assert_eq!(b.due(25), [(2, 15)]);
        // A clock that runs backwards (the stored time is later than now) is never due early.
        let mut b = OpenBills::new(10);
        b.changed(1, 1_000);
        assert_eq!(b.due(5), []);
    }

    proptest! {
        /// Whatever happens: a trolley is answered due at most once between two changes, only
        /// once its bill has been quiet for the limit, and never after its bill closed.
        #[test]
        fn due_once_per_quiet_spell(
            ops in proptest::collection::vec((0u8..3, 1u32..4, 0u64..50), 0..80),
        ) {
            let limit = 20;
            let mut b = OpenBills::new(limit);
            let mut now = 0u64;
            let mut last: BTreeMap<u32, (u64, bool)> = BTreeMap::new();
            for (kind, n, dt) in ops {
                now += dt;
                match kind {
                    0 => { b.changed(n, now); last.insert(n, (now, false)); }
                    1 => { b.closed(n); last.remove(&n); }
                    _ => {
                        for (t, since) in b.due(now) {
                            let seen = last.get_mut(&t);
                            prop_assert!(seen.is_some(), "trolley {} due without an open bill", t);
                            let (s, raised) = seen.unwrap();
                            prop_assert_eq!(*s, since);
                            prop_assert!(!*raised, "trolley {} due twice", t);
                            prop_assert!(now - since >= limit);
                            *raised = true;
                        }
                        for (t, (since, raised)) in &last {
                            prop_assert_eq!(*raised, now - since >= limit, "trolley {}", t);
                        }
                    }
                }
            }
        }
    }
}
