//! The alerts that hold for a while, decided once on the server for every dashboard: which are
//! active now (for the dashboard's snapshot, so a dashboard opened later sees them too), and the
//! one alert no trolley task raises, a bill left open at the till for long (`bill_long`).
//!
//! A watcher task follows the fleet's events. A trolley whose phase becomes `at_till` starts a
//! clock; once it has stood there longer than `TILLWAY_BILL_LONG_MS` (default 5 min, wall time:
//! a cashier's minutes do not run faster with `TILLWAY_SIM_SPEED`) the watcher raises
//! `bill_long` through [`Fleet::alert`], once per stay. Every alert is active from its event
//! until it is over:
//!
//! | kind          | over when                                                     |
//! |---------------|---------------------------------------------------------------|
//! | `stale_pose`  | `pose_recovered` for the trolley                              |
//! | `bill_long`   | the trolley leaves `at_till` (paid, or its trip ended)        |
//! | `unreachable` | the trolley's phase changes (a new goal is planned afresh)    |
//! | `stuck`       | `unstuck` for the trolley, or its phase changes               |
//! | `help`        | the trolley's phase changes (somebody dealt with its trip)    |
//!
//! Dashboards apply the same rules to the live events, so an open page and one opened later
//! agree. On a lag the watcher rebuilds its clocks from a fleet snapshot; after a restart a
//! trolley found at its till starts its clock at the restart (the arrival time is not saved).
//!
//! Rejected: deciding `bill_long` in the page (each dashboard counted from when *it* saw the
//! trolley arrive, so two dashboards disagreed and a reloaded one forgot) and a timer per
//! trolley (one clock check per tick over at most a few dozen trolleys is simpler).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::Serialize;
use tokio::sync::broadcast::error::RecvError;
use tokio::time::{MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;

use crate::domain::trip::TripPhase;
use crate::runtime::fleet::{AlertKind, Fleet, FleetEvent, PhaseInfo};

/// One alert that is active now, as the dashboard's snapshot lists it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ActiveAlert {
    /// The trolley.
    pub trolley: u32,
    /// What.
    pub kind: AlertKind,
    /// Since when [ms since the Unix epoch]: for `bill_long` when the trolley reached its till,
    /// else when the alert was raised.
    pub since_ms: u64,
}

/// The active alerts. Cheap to clone; the lock is held only to copy or change the short list.
#[derive(Debug, Clone, Default)]
pub struct Alerts {
    /// At most a few per trolley: a list is enough.
    active: Arc<Mutex<Vec<ActiveAlert>>>,
}

impl Alerts {
    /// Every active alert, oldest first.
    pub fn active(&self) -> Vec<ActiveAlert> {
        let mut all = self.lock().clone();
        all.sort_by_key(|a| (a.since_ms, a.trolley));
        all
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<ActiveAlert>> {
        // A panic elsewhere cannot leave the list half-changed: every change is one push or
        // one retain.
        self.active.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Records `kind` for `trolley` unless it is active already.
    fn raise(&self, trolley: u32, kind: AlertKind, since_ms: u64) {
        let mut all = self.lock();
        if !all.iter().any(|a| a.trolley == trolley && a.kind == kind) {
            all.push(ActiveAlert {
                trolley,
                kind,
                since_ms,
            });
        }
    }

    fn clear(&self, trolley: u32, kinds: &[AlertKind]) {
        self.lock()
            .retain(|a| a.trolley != trolley || !kinds.contains(&a.kind));
    }

    /// An alert event from the fleet.
    fn on_alert(&self, trolley: u32, kind: AlertKind) {
        match kind {
            AlertKind::PoseRecovered => self.clear(trolley, &[AlertKind::StalePose]),
            AlertKind::Unstuck => self.clear(trolley, &[AlertKind::Stuck]),
            kind => self.raise(trolley, kind, now_ms()),
        }
    }
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// What the watcher knows of one trolley.
#[derive(Debug, Clone, Copy)]
struct Seen {
    phase: Option<TripPhase>,
    /// Since when it stands at its till (monotonic, wall ms), while it does.
    at_till: Option<(Instant, u64)>,
    /// Whether `bill_long` was raised for this stay.
    raised: bool,
}

/// The watcher's state: the trolleys' phases and till clocks.
struct Watch {
    alerts: Alerts,
    seen: BTreeMap<u32, Seen>,
}

impl Watch {
    fn phase(&mut self, trolley: u32, info: &PhaseInfo) {
        let now = (Instant::now(), now_ms());
        let s = self.seen.entry(trolley).or_insert(Seen {
            phase: None,
            at_till: None,
            raised: false,
        });
        if s.phase != info.phase {
            self.alerts.clear(
                trolley,
                &[AlertKind::Unreachable, AlertKind::Help, AlertKind::Stuck],
            );
        }
        s.phase = info.phase;
        if info.phase == Some(TripPhase::AtTill) {
            s.at_till.get_or_insert(now);
        } else {
            s.at_till = None;
            s.raised = false;
            self.alerts.clear(trolley, &[AlertKind::BillLong]);
        }
    }

    /// Starts again from the fleet as it is now (at start, and after a lag).
    async fn resync(&mut self, fleet: &Fleet) {
        let Ok(snap) = fleet.snapshot().await else {
            return;
        };
        let numbers: Vec<u32> = snap.trolleys.iter().map(|t| t.number).collect();
        self.seen.retain(|n, _| numbers.contains(n));
        for t in &snap.trolleys {
            self.phase(t.number, &t.phase);
        }
    }

    /// Raises `bill_long` for every trolley at its till longer than `limit`.
    fn check(&mut self, fleet: &Fleet, limit: Duration) {
        for (&n, s) in &mut self.seen {
            let Some((since, since_ms)) = s.at_till else {
                continue;
            };
            if s.raised || since.elapsed() < limit {
                continue;
            }
            s.raised = true;
            // Recorded before it is sent: a dashboard that subscribes in between finds it in
            // its snapshot, or in the event, or both (the page keeps one per trolley and kind).
            self.alerts.raise(n, AlertKind::BillLong, since_ms);
            tracing::info!(
                trolley.id = n,
                at_till_ms = since.elapsed().as_millis() as u64,
                "trolley {n}'s bill is open at the till for long"
            );
            if fleet.alert(n, AlertKind::BillLong).is_err() {
                self.alerts.clear(n, &[AlertKind::BillLong]);
            }
        }
    }
}

/// How often the till clocks are read: a tenth of the limit, between 50 ms and 1 s (so an alert
/// comes at most 10 % or 1 s late).
fn check_every(limit: Duration) -> Duration {
    (limit / 10).clamp(Duration::from_millis(50), Duration::from_secs(1))
}

/// The watcher: follows `fleet` into `alerts` until `shutdown` (or the fleet's end).
pub async fn watch(fleet: Fleet, alerts: Alerts, bill_long: Duration, shutdown: CancellationToken) {
    let mut events = fleet.subscribe(); // before the snapshot: nothing falls in between
    let mut w = Watch {
        alerts,
        seen: BTreeMap::new(),
    };
    w.resync(&fleet).await;
    let mut tick = interval(check_every(bill_long));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            () = shutdown.cancelled() => return,
            ev = events.recv() => match ev {
                Ok(FleetEvent::Phase { trolley, info }) => w.phase(trolley, &info),
                Ok(FleetEvent::Alert { trolley, kind }) => w.alerts.on_alert(trolley, kind),
                Ok(_) => {}
                Err(RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "the alert watcher lagged; resyncing");
                    events = events.resubscribe();
                    w.resync(&fleet).await;
                }
                Err(RecvError::Closed) => return,
            },
            _ = tick.tick() => w.check(&fleet, bill_long),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(phase: Option<TripPhase>) -> PhaseInfo {
        PhaseInfo {
            phase,
            till: phase.map(|_| 1),
            queue_position: None,
            slot: None,
        }
    }

    #[test]
    fn alerts_hold_until_their_end() {
        let mut w = Watch {
            alerts: Alerts::default(),
            seen: BTreeMap::new(),
        };
        w.phase(4, &info(Some(TripPhase::Queued)));
        w.phase(5, &info(Some(TripPhase::ToQueue)));
        w.alerts.on_alert(3, AlertKind::StalePose);
        w.alerts.on_alert(3, AlertKind::StalePose);
        w.alerts.on_alert(4, AlertKind::Help);
        w.alerts.on_alert(5, AlertKind::Unreachable);
        w.alerts.on_alert(6, AlertKind::Stuck);
        w.alerts.on_alert(7, AlertKind::Stuck);
        assert_eq!(w.alerts.active().len(), 5, "a repeat is one alert");
        w.alerts.on_alert(3, AlertKind::PoseRecovered);
        // `unstuck` ends `stuck`, and so does a new phase.
        w.alerts.on_alert(6, AlertKind::Unstuck);
        w.phase(7, &info(Some(TripPhase::Queued)));
        // A phase event that changes nothing (a queue move) keeps help; a new phase ends it.
        w.phase(4, &info(Some(TripPhase::Queued)));
        w.phase(5, &info(None));
        let kinds: Vec<_> = w.alerts.active().iter().map(|a| a.kind).collect();
        assert_eq!(kinds, vec![AlertKind::Help], "{:?}", w.alerts.active());
        w.phase(4, &info(Some(TripPhase::ToTill)));
        assert!(w.alerts.active().is_empty());
    }

    #[test]
    fn the_check_interval_is_bounded() {
        assert_eq!(
            check_every(Duration::from_millis(300_000)),
            Duration::from_secs(1)
        );
        assert_eq!(
            check_every(Duration::from_millis(2_000)),
            Duration::from_millis(200)
        );
        assert_eq!(
            check_every(Duration::from_millis(1)),
            Duration::from_millis(50)
        );
    }
}
