//! The trip of one trolley use, as a state machine.
//!
//! Owns: [`TripPhase`], [`Trip`], [`TripEvent`] and [`Trip::apply`]. Pure: the runtime decides
//! *when* (the trolley reached its slot, the till is clear — see `till_queue`), this module only
//! says whether the step is legal and what the trip looks like after it.
//!
//! ```text
//! shopping ─Checkout─▶ to_queue ─JoinedQueue─▶ queued(k) ─Advanced─▶ queued(k−1) …
//!    │  ▲                 ▲  │                    │
//!    │  ├───Reopened──────┼──┴────────────────────┤  (also from to_till)
//!    │  └───CheckoutCancelled (from to_queue, queued; never once called to the till)
//!    │                    └──Reassigned───────────┘  (its till closed)
//!    │                                  queued(0) ─CalledToTill─▶ to_till ─ArrivedAtTill─▶ at_till
//!    └─Abandoned─▶ released   at_till ─Paid─▶ paid ─LeftForPickup─▶ to_pickup
//!                             to_pickup ─ArrivedAtPickup─▶ ready_for_pickup ─Released─▶ released
//!                             released ─Returning(spot)─▶ returning ─Parked─▶ parked
//! ```
//! A trip ends at `released` (the trolley is free): the trolley then drives itself back to a
//! spot of the trolley bay (`returning`, its spot named) and stands there (`parked`). All three
//! are free for the next customer: the runtime starts a new trip there (`Trip::new`), it does
//! not step this one on.
//! Slots are physical places along the queue lane, numbered from 0 at the head (next to the
//! till). The customer-facing queue position (place in the FIFO) comes from
//! `till_queue::TillQueues::position_of`, not from the slot.

use crate::domain::till_queue::TillId;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Where a trip is. Serialises in snake case (`shopping`, `to_queue`, `queued`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TripPhase {
    /// The customer is filling the trolley.
    Shopping,
    /// Checkout pressed; driving to the end of its till's queue.
    ToQueue,
    /// Waiting in a queue slot.
    Queued,
    /// Entering the till.
    ToTill,
    /// At the till; the cashier has the bill.
    AtTill,
    /// Paid.
    Paid,
    /// Driving to the pickup bay.
    ToPickup,
    /// Waiting at the pickup bay for the customer.
    ReadyForPickup,
    /// Taken by the customer (or abandoned); the trolley is free. It waits here for a free
    /// spot of the trolley bay when it has none.
    Released,
    /// Released and driving itself back to its spot of the trolley bay; free.
    Returning,
    /// Standing on its spot of the trolley bay; free for the next customer.
    Parked,
}

impl TripPhase {
    /// Whether the trip is over and the trolley free for the next customer (released,
    /// returning to the bay, parked there): a checkout starts a new trip.
    pub fn is_over(self) -> bool {
        matches!(
            self,
            TripPhase::Released | TripPhase::Returning | TripPhase::Parked
        )
    }
}

impl fmt::Display for TripPhase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            TripPhase::Shopping => "shopping",
            TripPhase::ToQueue => "to_queue",
            TripPhase::Queued => "queued",
            TripPhase::ToTill => "to_till",
            TripPhase::AtTill => "at_till",
            TripPhase::Paid => "paid",
            TripPhase::ToPickup => "to_pickup",
            TripPhase::ReadyForPickup => "ready_for_pickup",
            TripPhase::Released => "released",
            TripPhase::Returning => "returning",
            TripPhase::Parked => "parked",
        };
        f.write_str(s)
    }
}

/// A step of the trip. JSON: tagged by `type` in snake case, e.g.
/// `{"type":"checkout","till":2}`, `{"type":"advanced","slot":1}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum TripEvent {
    /// Checkout pressed and a till assigned: `shopping` → `to_queue`.
    Checkout {
        /// The assigned till.
        till: TillId,
    },
    /// Reached its first slot: `to_queue` → `queued(slot)`.
    JoinedQueue {
        /// The slot reached (0 = head).
        slot: u32,
    },
    /// Moved up one slot: `queued(k)` → `queued(k − 1)`.
    Advanced {
        /// The new slot; must be the old one minus 1.
        slot: u32,
    },
    /// The head was let into the till: `queued(0)` → `to_till`.
    CalledToTill,
    /// Inside the till: `to_till` → `at_till`.
    ArrivedAtTill,
    /// The bill is paid: `at_till` → `paid`.
    Paid,
    /// Leaving for the pickup bay: `paid` → `to_pickup`.
    LeftForPickup,
    /// At the pickup bay: `to_pickup` → `ready_for_pickup`.
    ArrivedAtPickup,
    /// Taken by the customer: `ready_for_pickup` → `released`.
    Released,
    /// Its till closed and it was sent to another: `to_queue` | `queued` → `to_queue`.
    Reassigned {
        /// The new till.
        till: TillId,
    },
    /// A cashier reopened the bill: `to_queue` | `queued` | `to_till` → `shopping`.
    Reopened,
    /// The customer cancelled the checkout: `to_queue` | `queued` → `shopping` (not once the
    /// trolley has been let into its till).
    CheckoutCancelled,
    /// Returned without checking out: `shopping` → `released`.
    Abandoned,
    /// Given a spot of the trolley bay to drive back to: `released` | `returning` →
    /// `returning(spot)` (again from `returning`: its spot changed, e.g. after a restart).
    Returning {
        /// The bay spot (an index into the map's bay spots).
        spot: u32,
    },
    /// On its bay spot: `returning(spot)` → `parked(spot)`.
    Parked,
}

impl TripEvent {
    fn name(&self) -> &'static str {
        match self {
            TripEvent::Checkout { .. } => "check out",
            TripEvent::JoinedQueue { .. } => "join the queue",
            TripEvent::Advanced { .. } => "advance",
            TripEvent::CalledToTill => "enter the till",
            TripEvent::ArrivedAtTill => "arrive at the till",
            TripEvent::Paid => "be paid",
            TripEvent::LeftForPickup => "leave for pickup",
            TripEvent::ArrivedAtPickup => "arrive at pickup",
            TripEvent::Released => "be released",
            TripEvent::Reassigned { .. } => "be reassigned",
            TripEvent::Reopened => "reopen",
            TripEvent::CheckoutCancelled => "cancel the checkout",
            TripEvent::Abandoned => "be abandoned",
            TripEvent::Returning { .. } => "return to the bay",
            TripEvent::Parked => "park",
        }
    }
}

/// An illegal trip step (HTTP 409 where a request caused it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TripError {
    /// The event is not allowed in this phase.
    #[error("trolley is {phase}: cannot {action}")]
    Transition {
        /// The trip's phase.
        phase: TripPhase,
        /// What was tried.
        action: &'static str,
    },
    /// An advance that is not exactly one slot forward.
    #[error("trolley is in slot {from}: cannot move to slot {to}")]
    Slot {
        /// Current slot.
        from: u32,
        /// Requested slot.
        to: u32,
    },
}

/// One trolley use. JSON: `{"trolley","phase","till"?,"slot"?}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Trip {
    /// The trolley's number.
    pub trolley: u32,
    /// Where the trip is.
    pub phase: TripPhase,
    /// The assigned till, from checkout until it leaves the till.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub till: Option<TillId>,
    /// The queue slot while `queued` (0 = head).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slot: Option<u32>,
    /// Its trolley-bay spot while `returning` or `parked` (an index into the map's bay spots).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spot: Option<u32>,
}

impl Trip {
    /// A new trip, `shopping`.
    pub fn new(trolley: u32) -> Trip {
        Trip {
            trolley,
            phase: TripPhase::Shopping,
            till: None,
            slot: None,
            spot: None,
        }
    }

    /// Replays a trip's events.
    pub fn from_events<'a>(
        trolley: u32,
        events: impl IntoIterator<Item = &'a TripEvent>,
    ) -> Result<Trip, TripError> {
        let mut t = Trip::new(trolley);
        for e in events {
            t.apply(e)?;
        }
        Ok(t)
    }

    /// Applies one step; on error the trip is unchanged.
    pub fn apply(&mut self, event: &TripEvent) -> Result<(), TripError> {
        use TripEvent as E;
        use TripPhase as P;
        let q = |phase, till, slot| (phase, till, slot, None);
        let next = match (*event, self.phase, self.slot) {
            (E::Checkout { till }, P::Shopping, _) => q(P::ToQueue, Some(till), None),
            (E::JoinedQueue { slot }, P::ToQueue, _) => q(P::Queued, self.till, Some(slot)),
            (E::Advanced { slot }, P::Queued, Some(from)) => {
                if slot + 1 != from {
                    return Err(TripError::Slot { from, to: slot });
                }
                q(P::Queued, self.till, Some(slot))
            }
            (E::CalledToTill, P::Queued, Some(0)) => q(P::ToTill, self.till, None),
            (E::CalledToTill, P::Queued, Some(from)) => {
                return Err(TripError::Slot { from, to: 0 });
            }
            (E::ArrivedAtTill, P::ToTill, _) => q(P::AtTill, self.till, None),
            (E::Paid, P::AtTill, _) => q(P::Paid, self.till, None),
            (E::LeftForPickup, P::Paid, _) => q(P::ToPickup, None, None),
            (E::ArrivedAtPickup, P::ToPickup, _) => q(P::ReadyForPickup, None, None),
            (E::Released, P::ReadyForPickup, _) => q(P::Released, None, None),
            (E::Reassigned { till }, P::ToQueue | P::Queued, _) => q(P::ToQueue, Some(till), None),
            (E::Reopened, P::ToQueue | P::Queued | P::ToTill, _) => q(P::Shopping, None, None),
            (E::CheckoutCancelled, P::ToQueue | P::Queued, _) => q(P::Shopping, None, None),
            (E::Abandoned, P::Shopping, _) => q(P::Released, None, None),
            (E::Returning { spot }, P::Released | P::Returning, _) => {
                (P::Returning, None, None, Some(spot))
            }
            (E::Parked, P::Returning, _) => (P::Parked, None, None, self.spot),
            (e, phase, _) => {
                return Err(TripError::Transition {
                    phase,
                    action: e.name(),
                });
            }
        };
        (self.phase, self.till, self.slot, self.spot) = next;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn happy_path() -> Vec<TripEvent> {
        use TripEvent::*;
        vec![
            Checkout { till: 2 },
            JoinedQueue { slot: 2 },
            Advanced { slot: 1 },
            Advanced { slot: 0 },
            CalledToTill,
            ArrivedAtTill,
            Paid,
            LeftForPickup,
            ArrivedAtPickup,
            Released,
            Returning { spot: 3 },
            Parked,
        ]
    }

    #[test]
    fn happy_path_visits_every_phase_in_order() {
        let mut t = Trip::new(17);
        let mut phases = vec![t.phase];
        for e in happy_path() {
            t.apply(&e).unwrap();
            if phases.last() != Some(&t.phase) {
                phases.push(t.phase);
            }
        }
        use TripPhase::*;
        assert_eq!(
            phases,
            [
                Shopping,
                ToQueue,
                Queued,
                ToTill,
                AtTill,
                Paid,
                ToPickup,
                ReadyForPickup,
                Released,
                Returning,
                Parked
            ]
        );
        assert_eq!((t.till, t.spot), (None, Some(3)));
        assert!(t.phase.is_over());
    }

    #[test]
    fn a_released_trolley_returns_to_its_spot_and_parks() {
        let mut t = Trip::new(5);
        t.apply(&TripEvent::Abandoned).unwrap();
        assert_eq!(t.phase, TripPhase::Released);
        // No parking before it has a spot to drive to.
        assert_eq!(
            t.apply(&TripEvent::Parked).unwrap_err().to_string(),
            "trolley is released: cannot park"
        );
        t.apply(&TripEvent::Returning { spot: 1 }).unwrap();
        // Its spot may change on the way (another spot after a restart).
        t.apply(&TripEvent::Returning { spot: 4 }).unwrap();
        assert_eq!((t.phase, t.spot), (TripPhase::Returning, Some(4)));
        t.apply(&TripEvent::Parked).unwrap();
        assert_eq!((t.phase, t.spot), (TripPhase::Parked, Some(4)));
        // Parked is the end: nothing steps it on (a new trip starts afresh).
        for e in [
            TripEvent::Returning { spot: 2 },
            TripEvent::Parked,
            TripEvent::Released,
            TripEvent::Checkout { till: 1 },
        ] {
            assert!(t.apply(&e).is_err(), "{e:?}");
        }
        assert_eq!(
            serde_json::to_value(t).unwrap(),
            serde_json::json!({"trolley": 5, "phase": "parked", "spot": 4})
        );
        // A trip saved before trips had spots reads back without one.
        let old: Trip = serde_json::from_str(r#"{"trolley":5,"phase":"released"}"#).unwrap();
        assert_eq!(old.spot, None);
        for p in [
            TripPhase::Shopping,
            TripPhase::ReadyForPickup,
            TripPhase::Queued,
        ] {
            assert!(!p.is_over(), "{p}");
        }
    }

    #[test]
    fn queue_fields_follow_the_phase() {
        let mut t = Trip::new(1);
        t.apply(&TripEvent::Checkout { till: 3 }).unwrap();
        assert_eq!((t.till, t.slot), (Some(3), None));
        t.apply(&TripEvent::JoinedQueue { slot: 4 }).unwrap();
        assert_eq!(t.slot, Some(4));
        assert_eq!(
            t.apply(&TripEvent::Advanced { slot: 2 }),
            Err(TripError::Slot { from: 4, to: 2 })
        );
        assert_eq!(
            t.apply(&TripEvent::CalledToTill),
            Err(TripError::Slot { from: 4, to: 0 })
        );
        t.apply(&TripEvent::Reassigned { till: 1 }).unwrap();
        assert_eq!(
            (t.phase, t.till, t.slot),
            (TripPhase::ToQueue, Some(1), None)
        );
        t.apply(&TripEvent::Reopened).unwrap();
        assert_eq!(t, Trip::new(1));
    }

    #[test]
    fn issue_13_a_checkout_is_cancelled_only_before_the_till() {
        let mut t = Trip::new(3);
        t.apply(&TripEvent::Checkout { till: 2 }).unwrap();
        t.apply(&TripEvent::CheckoutCancelled).unwrap();
        assert_eq!(t, Trip::new(3), "shopping again, no till, no slot");
        for slot in [2, 0] {
            t.apply(&TripEvent::Checkout { till: 1 }).unwrap();
            t.apply(&TripEvent::JoinedQueue { slot }).unwrap();
            t.apply(&TripEvent::CheckoutCancelled).unwrap();
            assert_eq!(t, Trip::new(3));
        }
        assert_eq!(
            t.apply(&TripEvent::CheckoutCancelled)
                .unwrap_err()
                .to_string(),
            "trolley is shopping: cannot cancel the checkout"
        );
        let at_till = Trip::from_events(
            3,
            &[
                TripEvent::Checkout { till: 1 },
                TripEvent::JoinedQueue { slot: 0 },
                TripEvent::CalledToTill,
            ],
        )
        .unwrap();
        for later in [
            vec![],
            vec![TripEvent::ArrivedAtTill],
            vec![TripEvent::ArrivedAtTill, TripEvent::Paid],
        ] {
            let mut t = at_till;
            for e in &later {
                t.apply(e).unwrap();
            }
            let before = t;
            let e = t.apply(&TripEvent::CheckoutCancelled).unwrap_err();
            assert!(e.to_string().ends_with("cannot cancel the checkout"), "{e}");
            assert_eq!(t, before);
        }
    }

    #[test]
    fn illegal_steps_are_typed_errors() {
        let mut t = Trip::new(1);
        let e = t.apply(&TripEvent::Paid).unwrap_err();
        assert_eq!(e.to_string(), "trolley is shopping: cannot be paid");
        t.apply(&TripEvent::Abandoned).unwrap();
        assert!(t.apply(&TripEvent::Checkout { till: 1 }).is_err());
        let json = serde_json::to_string(&TripEvent::Checkout { till: 2 }).unwrap();
        assert_eq!(json, r#"{"type":"checkout","till":2}"#);
        let trip = Trip::from_events(4, &happy_path()[..3]).unwrap();
        let v = serde_json::to_value(trip).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"trolley":4,"phase":"queued","till":2,"slot":1})
        );
    }

    fn any_event() -> impl Strategy<Value = TripEvent> {
        use TripEvent::*;
        prop_oneof![
            (1u32..4).prop_map(|till| Checkout { till }),
            (0u32..4).prop_map(|slot| JoinedQueue { slot }),
            (0u32..4).prop_map(|slot| Advanced { slot }),
            Just(CalledToTill),
            Just(ArrivedAtTill),
            Just(Paid),
            Just(LeftForPickup),
            Just(ArrivedAtPickup),
            Just(Released),
            (1u32..4).prop_map(|till| Reassigned { till }),
            Just(Reopened),
            Just(CheckoutCancelled),
            Just(Abandoned),
            (0u32..4).prop_map(|spot| Returning { spot }),
            Just(Parked),
        ]
    }

    proptest! {
        /// Whatever arrives: refused steps change nothing, a queued trip always has a till and a
        /// slot, only queued trips have a slot, only returning and parked ones a spot, a trip
        /// that is over stays over, and a parked trip stays parked.
        #[test]
        fn invariants_hold(events in proptest::collection::vec(any_event(), 0..60)) {
            let mut t = Trip::new(9);
            for e in &events {
                let before = t;
                if t.apply(e).is_err() { prop_assert_eq!(t, before); }
                if before.phase.is_over() { prop_assert!(t.phase.is_over()); }
                if before.phase == TripPhase::Parked { prop_assert_eq!(t, before); }
                prop_assert_eq!(t.slot.is_some(), t.phase == TripPhase::Queued);
                prop_assert_eq!(
                    t.spot.is_some(),
                    matches!(t.phase, TripPhase::Returning | TripPhase::Parked)
                );
                let has_till = matches!(t.phase,
                    TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill
                    | TripPhase::AtTill | TripPhase::Paid);
                prop_assert_eq!(t.till.is_some(), has_till);
            }
        }
    }
}
