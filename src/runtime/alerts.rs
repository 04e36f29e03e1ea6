//! The alerts that hold for a while, decided once on the server for every dashboard: which are
//! active now (for the dashboard's snapshot, so a dashboard opened later sees them too), and the
//! two alerts no trolley task raises, a stay too long: a bill left open at the till
//! (`bill_long`) and a trolley nobody collects at the pickup bay (`pickup_long`).
//!
//! A watcher task follows the fleet's events. A trolley whose phase becomes `at_till` (or
//! `ready_for_pickup`) starts a clock; once it has stood there longer than
//! `TILLWAY_BILL_LONG_MS` (default 5 min; `TILLWAY_PICKUP_LONG_MS`, default 10 min; wall time:
//! a cashier's minutes do not run faster with `TILLWAY_SIM_SPEED`) the watcher raises
//! `bill_long` (`pickup_long`) through [`Fleet::alert`], once per stay. Every alert is active
//! from its event until it is over:
//!
//! | kind          | over when                                                     |
//! |---------------|---------------------------------------------------------------|
//! | `stale_pose`  | `pose_recovered` for the trolley                              |
//! | `bill_long`   | the trolley leaves `at_till` (paid, or its trip ended)        |
//! | `pickup_long` | the trolley leaves `ready_for_pickup` (collected)             |
//! | `unreachable` | the trolley's phase changes (a new goal is planned afresh)    |
//! | `stuck`       | `unstuck` for the trolley, or its phase changes               |
//! | `off_plan`    | `on_plan` for the trolley                                     |
//! | `help`        | the trolley's phase changes (somebody dealt with its trip)    |
//!
//! | `abandoned`   | the trolley's bill changes (a scan, a checkout, a return)     |
//!
//! `abandoned` follows the bills, not the trips: [`watch_bills`] keeps the clock of every open
//! bill (`domain::abandoned`) from the bill writer's committed changes, and raises it for a bill
//! with no change for `TILLWAY_ABANDONED_MS` (default 30 min, wall time), once per quiet spell,
//! `since_ms` its latest change. At start and after a lag it reads the clocks from the bill log
//! (`db::bills::open_since`), so a restart keeps counting from the last scan.
//!
//! Dashboards apply the same rules to the live events, so an open page and one opened later
//! agree. On a lag the watcher rebuilds its clocks from a fleet snapshot; after a restart a
//! trolley found at its till (or the pickup bay) starts its clock at the restart (the arrival
//! time is not saved).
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

use crate::db::Db;
use crate::domain::abandoned::OpenBills;
use crate::domain::bill::BillState;
use crate::domain::trip::TripPhase;
use crate::runtime::events::{Event, EventHub};
use crate::runtime::fleet::{AlertKind, Fleet, FleetEvent, PhaseInfo};

/// One alert that is active now, as the dashboard's snapshot lists it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ActiveAlert {
    /// The trolley.
    pub trolley: u32,
    /// What.
    pub kind: AlertKind,
    /// Since when [ms since the Unix epoch]: for `bill_long` when the trolley reached its till,
    /// for `pickup_long` when it reached the pickup bay, else when the alert was raised.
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
            AlertKind::OnPlan => self.clear(trolley, &[AlertKind::OffPlan]),
            // Recorded by `watch_bills` as it raises it (it also ends it; taking the event here
            // too could bring back one it ended meanwhile).
            AlertKind::Abandoned => {}
            kind => self.raise(trolley, kind, now_ms()),
        }
    }
}

fn now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// How long a trolley may stand where a person must come to it before an alert says so.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StayLimits {
    /// At its till (`bill_long`, `TILLWAY_BILL_LONG_MS`).
    pub bill_long: Duration,
    /// At the pickup bay (`pickup_long`, `TILLWAY_PICKUP_LONG_MS`).
    pub pickup_long: Duration,
    /// With an open bill and no scan (`abandoned`, `TILLWAY_ABANDONED_MS`).
    pub abandoned: Duration,
}

impl StayLimits {
    /// The alert a stay in `phase` raises when it lasts too long, and after how long.
    fn of(&self, phase: Option<TripPhase>) -> Option<(AlertKind, Duration)> {
        match phase? {
            TripPhase::AtTill => Some((AlertKind::BillLong, self.bill_long)),
            TripPhase::ReadyForPickup => Some((AlertKind::PickupLong, self.pickup_long)),
            _ => None,
        }
    }
}

/// A trolley's stay where a stay can be too long.
#[derive(Debug, Clone, Copy)]
struct Stay {
    /// The alert it raises.
    kind: AlertKind,
    /// After how long.
    limit: Duration,
    /// Since when (monotonic, wall ms).
    since: Instant,
    since_ms: u64,
    /// Whether its alert was raised.
    raised: bool,
}

/// What the watcher knows of one trolley.
#[derive(Debug, Clone, Copy)]
struct Seen {
    phase: Option<TripPhase>,
    /// Its stay at the till or the pickup bay, while it lasts.
    stay: Option<Stay>,
}

/// The watcher's state: the trolleys' phases and stay clocks.
struct Watch {
    alerts: Alerts,
    limits: StayLimits,
    seen: BTreeMap<u32, Seen>,
}

impl Watch {
    fn phase(&mut self, trolley: u32, info: &PhaseInfo) {
        let s = self.seen.entry(trolley).or_insert(Seen {
            phase: None,
            stay: None,
        });
        if s.phase != info.phase {
            self.alerts.clear(
                trolley,
                &[AlertKind::Unreachable, AlertKind::Help, AlertKind::Stuck],
            );
        }
        s.phase = info.phase;
        let kind = self.limits.of(info.phase);
        if s.stay.map(|st| st.kind) == kind.map(|k| k.0) {
            return;
        }
        if let Some(old) = s.stay.take() {
            self.alerts.clear(trolley, &[old.kind]);
        }
        s.stay = kind.map(|(kind, limit)| Stay {
            kind,
            limit,
            since: Instant::now(),
            since_ms: now_ms(),
            raised: false,
        });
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

    /// Raises `bill_long` or `pickup_long` for every trolley that stayed longer than its limit.
    fn check(&mut self, fleet: &Fleet) {
        for (&n, s) in &mut self.seen {
            let Some(st) = s.stay.as_mut() else {
                continue;
            };
            if st.raised || st.since.elapsed() < st.limit {
                continue;
            }
            st.raised = true;
            // Recorded before it is sent: a dashboard that subscribes in between finds it in
            // its snapshot, or in the event, or both (the page keeps one per trolley and kind).
            self.alerts.raise(n, st.kind, st.since_ms);
            let stayed_ms = st.since.elapsed().as_millis() as u64;
            match st.kind {
                AlertKind::PickupLong => tracing::info!(
                    trolley.id = n,
                    at_pickup_ms = stayed_ms,
                    "trolley {n} waits at the pickup bay for long"
                ),
                _ => tracing::info!(
                    trolley.id = n,
                    at_till_ms = stayed_ms,
                    "trolley {n}'s bill is open at the till for long"
                ),
            }
            if fleet.alert(n, st.kind).is_err() {
                self.alerts.clear(n, &[st.kind]);
            }
        }
    }
}

/// How often the stay clocks are read: a tenth of the shorter limit, between 50 ms and 1 s (so
/// an alert comes at most 10 % or 1 s late).
fn check_every(limit: Duration) -> Duration {
    (limit / 10).clamp(Duration::from_millis(50), Duration::from_secs(1))
}

/// The watcher: follows `fleet` into `alerts` until `shutdown` (or the fleet's end).
pub async fn watch(fleet: Fleet, alerts: Alerts, limits: StayLimits, shutdown: CancellationToken) {
    let mut events = fleet.subscribe(); // before the snapshot: nothing falls in between
    let mut w = Watch {
        alerts,
        limits,
        seen: BTreeMap::new(),
    };
    w.resync(&fleet).await;
    let mut tick = interval(check_every(limits.bill_long.min(limits.pickup_long)));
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
            _ = tick.tick() => w.check(&fleet),
        }
    }
}

/// The abandoned watcher: follows the committed bill changes of `events` into the clocks of
/// `domain::abandoned` and raises `abandoned` through `fleet` (see the module doc), until
/// `shutdown`.
pub async fn watch_bills(
    fleet: Fleet,
    alerts: Alerts,
    events: EventHub,
    db: Db,
    limit: Duration,
    shutdown: CancellationToken,
) {
    let mut rx = events.subscribe(); // before reading the log: nothing falls in between
    let limit_ms = u64::try_from(limit.as_millis()).unwrap_or(u64::MAX);
    let mut open = OpenBills::new(limit_ms);
    resync_bills(&db, &mut open, &alerts).await;
    let mut tick = interval(check_every(limit));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            () = shutdown.cancelled() => return,
            ev = rx.recv() => match ev {
                Ok(Event::Bill { trolley, state, .. }) => {
                    let Ok(n) = u32::try_from(trolley) else { continue };
                    let over = if state == BillState::Open {
                        open.changed(n, now_ms())
                    } else {
                        open.closed(n)
                    };
                    if over {
                        alerts.clear(n, &[AlertKind::Abandoned]);
                    }
                }
                Err(RecvError::Lagged(missed)) => {
                    tracing::debug!(missed, "the abandoned watcher lagged; resyncing");
                    rx = rx.resubscribe();
                    resync_bills(&db, &mut open, &alerts).await;
                }
                Err(RecvError::Closed) => return,
            },
            _ = tick.tick() => {
                for (n, since_ms) in open.due(now_ms()) {
                    // Recorded before it is sent (see `Watch::check`).
                    alerts.raise(n, AlertKind::Abandoned, since_ms);
                    tracing::info!(
                        trolley.id = n,
                        quiet_ms = now_ms().saturating_sub(since_ms),
                        "trolley {n}'s open bill has had no scan for long"
                    );
                    if fleet.alert(n, AlertKind::Abandoned).is_err() {
                        alerts.clear(n, &[AlertKind::Abandoned]);
                    }
                }
            }
        }
    }
}

/// The clocks from the bill log; ends the alerts of bills that changed or closed unseen.
async fn resync_bills(db: &Db, open: &mut OpenBills, alerts: &Alerts) {
    match crate::db::bills::open_since(db).await {
        Ok(rows) => {
            let rows = rows.into_iter().filter_map(|(t, ms)| {
                Some((u32::try_from(t).ok()?, u64::try_from(ms).unwrap_or(0)))
            });
            for n in open.reset(rows) {
                alerts.clear(n, &[AlertKind::Abandoned]);
            }
        }
        // The clocks go on from the events; the next lag (or restart) reads them again.
        Err(e) => tracing::warn!(error = %e, "reading the open bills' clocks failed"),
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

    fn watch() -> Watch {
        Watch {
            alerts: Alerts::default(),
            limits: StayLimits {
                bill_long: Duration::from_secs(300),
                pickup_long: Duration::from_secs(600),
                abandoned: Duration::from_secs(1_800),
            },
            seen: BTreeMap::new(),
        }
    }

    #[test]
    fn issue_13_a_stay_at_the_pickup_bay_starts_its_own_clock_and_collecting_ends_it() {
        let mut w = watch();
        w.phase(4, &info(Some(TripPhase::AtTill)));
        w.alerts.raise(4, AlertKind::BillLong, 1);
        w.phase(4, &info(Some(TripPhase::ReadyForPickup)));
        let st = w.seen[&4].stay.unwrap();
        assert_eq!(
            (st.kind, st.limit, st.raised),
            (AlertKind::PickupLong, Duration::from_secs(600), false)
        );
        assert!(
            w.alerts.active().is_empty(),
            "leaving the till ends bill_long"
        );
        w.alerts.raise(4, AlertKind::PickupLong, 2);
        // A phase event that keeps it at the bay keeps the clock and the alert.
        w.phase(4, &info(Some(TripPhase::ReadyForPickup)));
        assert_eq!(w.seen[&4].stay.unwrap().since, st.since);
        assert_eq!(w.alerts.active().len(), 1);
        w.phase(4, &info(Some(TripPhase::Released)));
        assert!(w.seen[&4].stay.is_none());
        assert!(w.alerts.active().is_empty(), "collecting ends pickup_long");
        for p in [TripPhase::Returning, TripPhase::Parked, TripPhase::ToPickup] {
            assert_eq!(w.limits.of(Some(p)), None, "{p}");
        }
    }

    #[test]
    fn alerts_hold_until_their_end() {
        let mut w = watch();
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
