//! The trip controller: one task that owns every trip and the till queues (`domain::trip`,
//! `domain::till_queue`) and turns them into goals for the trolley tasks.
//!
//! It reacts to commands (checkout, payment, pickup, tills opening and closing, restore) and to
//! arrivals reported by the trolley tasks, and ticks with them: each tick it advances every
//! queue slot by slot, sends waiting trolleys to waiting spots, and lets a head into its till only
//! when no other trolley is within the till's clear radius (the report's 2 m rule). Every change
//! of a phase or a queue goes out as events and as a [`Durable`] record, in order.
//!
//! # Back to the bay
//! A collected trolley (`released`) is given a spot of the trolley bay ([`BayClaims`]: one
//! trolley per spot) and drives there (`returning`), then stands on it (`parked`); a released
//! trolley finding every spot held waits where it is and asks again every tick. A free trolley
//! standing on a spot when it is added holds that spot. A spot is given up only when a new trip
//! takes its trolley (checkout, a shopper starting, a drive elsewhere), so a spot a trolley is
//! on its way to is never given to another. `returning` and `parked` are free for the next
//! customer like `released`: a checkout starts a new trip there.
//!
//! It never blocks on a trolley or a client: goals go out on `watch` channels, events on
//! `broadcast`, records on an unbounded channel the persister drains.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Duration;

use nalgebra::Point2;
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use tokio::time::{Instant, MissedTickBehavior, interval};
use tokio_util::sync::CancellationToken;

use super::config::FleetConfig;
use super::error::FleetError;
use super::events::{Durable, FleetEvent, PhaseInfo, Pose, TillView, TripRecord, TrolleyEvent};
use super::goal::Goal;
use super::world::{Board, MapState, People};
use crate::domain::bay::BayClaims;
use crate::domain::till_queue::{
    Assignment, QueueError, Reassignment, TillId, TillQueues, TillSpec, clear_of_others,
};
use crate::domain::trip::{Trip, TripError, TripEvent, TripPhase};
use crate::geometry::Real;
use crate::planner::route::route_length;

/// The controller's side of one trolley.
#[derive(Debug, Clone)]
pub struct CtlHandle {
    /// Orders to the trolley task.
    pub goal: watch::Sender<Goal>,
    /// The trolley's own feed.
    pub feed: broadcast::Sender<TrolleyEvent>,
    /// Its phase as last published.
    pub status: watch::Sender<PhaseInfo>,
    /// Its board slot.
    pub idx: usize,
}

/// What a checkout, a restore or a snapshot answers with.
pub type Reply<T> = oneshot::Sender<Result<T, FleetError>>;

/// A trolley's trip as the controller holds it (for snapshots).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TripState {
    /// Its number.
    pub trolley: u32,
    /// Phase, till, position.
    pub info: PhaseInfo,
    /// Lines on its bill.
    pub lines: u32,
}

/// Commands to the controller.
#[derive(Debug)]
pub enum Cmd {
    /// A trolley task was spawned.
    Register {
        /// Number.
        trolley: u32,
        /// Its channels.
        handle: CtlHandle,
    },
    /// A trolley reached the goal of order `seq`.
    Arrived {
        /// Number.
        trolley: u32,
        /// The order.
        seq: u64,
    },
    /// A customer starts shopping with a trolley.
    StartShopping(u32, Reply<()>),
    /// Checkout pressed with a bill of `lines`.
    Checkout(u32, u32, Reply<Assignment>),
    /// The bill of the trolley at a till is paid.
    Paid(u32, Reply<()>),
    /// A restart found the trolley's bill paid while its restored trip is still on the way
    /// to its till or at it (the records after the payment were lost): leave for pickup.
    Settled(u32, Reply<()>),
    /// The customer took the trolley at the pickup bay; answers how many records were sent to
    /// the persister by then (wait for that many to be handled: the release is durable).
    Taken(u32, Reply<u64>),
    /// A cashier reopened the bill: back to shopping, out of the queue.
    Reopen(u32, Reply<()>),
    /// The customer cancelled the checkout: out of the queue, back to shopping where checkout
    /// was pressed; answers how many records were sent to the persister by then.
    CancelCheckout(u32, Reply<u64>),
    /// A cashier returns a trolley left in the store: its trip ends (`released`) and it drives
    /// back to the bay; answers how many records were sent to the persister by then.
    /// `true`: its bill was just closed, so it was used since its trip ended and may stand
    /// anywhere (a returning or parked trip is sent home again).
    SendBack(u32, bool, Reply<u64>),
    /// Drive a free or shopping trolley somewhere (demo, or sending it to the bay).
    DriveTo(u32, Point2<Real>, Reply<()>),
    /// Open a till (and move the back of long queues over).
    Open(TillId, Reply<Vec<Reassignment>>),
    /// Close a till (its queue goes to the others).
    Close(TillId, Reply<Vec<Reassignment>>),
    /// Call the customer of the trolley at a till.
    Call(TillId, Reply<u32>),
    /// Restart trips and queues from persisted state.
    Restore(Vec<TripRecord>, Option<TillQueues>, Reply<()>),
    /// A new map version (already prepared).
    Map(Arc<MapState>, Reply<()>),
    /// Every trip and till.
    Snapshot(oneshot::Sender<(Vec<TripState>, Vec<TillView>, u64)>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    None,
    Free(Point2<Real>),
    Slot(TillId, u32),
    /// Waiting for a slot of this till where it stands (in an aisle: `MapState::holds_here`).
    Hold(TillId),
    Waiting(TillId, usize),
    Stop(TillId),
    Pickup(usize),
    /// A spot of the trolley bay (the one the trolley holds in `BayClaims`).
    Bay(usize),
}

#[derive(Debug)]
struct Unit {
    h: CtlHandle,
    trip: Option<Trip>,
    lines: u32,
    target: Target,
    seq: u64,
    /// Where checkout was pressed, for a cancel to drive back to (saved with every record).
    checkout_at: Option<Point2<Real>>,
}

/// The controller task's state.
pub struct Controller {
    cfg: Arc<FleetConfig>,
    map: Arc<MapState>,
    map_tx: watch::Sender<Arc<MapState>>,
    queues: TillQueues,
    units: BTreeMap<u32, Unit>,
    board: Arc<Board>,
    people: Arc<People>,
    events: broadcast::Sender<FleetEvent>,
    persist: mpsc::UnboundedSender<Durable>,
    last_views: Vec<TillView>,
    last_queues: Option<TillQueues>,
    record_seq: u64,
    /// Who holds which trolley-bay spot (`map.bay`).
    bay: BayClaims,
    /// Records sent to the persister so far.
    sent: u64,
}

fn phase_err(phase: Option<TripPhase>, action: &'static str) -> FleetError {
    FleetError::Trip(TripError::Transition {
        phase: phase.unwrap_or(TripPhase::Released),
        action,
    })
}

/// Till specs of a map: ids 1.., slots from the lane, all open.
pub fn till_specs(map: &MapState) -> Vec<TillSpec> {
    map.tills
        .iter()
        .map(|t| TillSpec {
            id: t.id,
            slots: t.slots.len() as u32,
            open: true,
        })
        .collect()
}

impl Controller {
    /// A controller over `map` with every till open and every queue empty.
    pub fn new(
        cfg: Arc<FleetConfig>,
        map_tx: watch::Sender<Arc<MapState>>,
        board: Arc<Board>,
        people: Arc<People>,
        events: broadcast::Sender<FleetEvent>,
        persist: mpsc::UnboundedSender<Durable>,
    ) -> Result<Self, FleetError> {
        let map = map_tx.borrow().clone();
        let queues = TillQueues::new(cfg.queue, till_specs(&map))?;
        let bay = BayClaims::new(spot_count(&map));
        Ok(Self {
            cfg,
            map,
            map_tx,
            queues,
            units: BTreeMap::new(),
            board,
            people,
            events,
            persist,
            last_views: Vec::new(),
            last_queues: None,
            record_seq: 0,
            bay,
            sent: 0,
        })
    }

    /// Runs until shutdown or until every handle is gone.
    pub async fn run(mut self, mut rx: mpsc::UnboundedReceiver<Cmd>, shutdown: CancellationToken) {
        let mut tick = interval(Duration::from_millis(self.cfg.tick_ms.max(1)));
        tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = shutdown.cancelled() => break,
                cmd = rx.recv() => match cmd {
                    Some(cmd) => self.command(cmd),
                    None => break,
                },
                _ = tick.tick() => self.tick(),
            }
            self.publish();
        }
    }

    fn command(&mut self, cmd: Cmd) {
        match cmd {
            Cmd::Register { trolley, handle } => {
                self.units.insert(
                    trolley,
                    Unit {
                        h: handle,
                        trip: None,
                        lines: 0,
                        target: Target::None,
                        seq: 0,
                        checkout_at: None,
                    },
                );
                // No record for a new, free trolley: at a restart it would overwrite the
                // saved trip before `restore` reads it back (the service loads first, but a
                // crash between adding and restoring would lose every trip).
                self.claim_standing(trolley);
            }
            Cmd::Arrived { trolley, seq } => self.arrived(trolley, seq),
            Cmd::StartShopping(n, r) => {
                let _ = r.send(self.start_shopping(n));
            }
            Cmd::Checkout(n, lines, r) => {
                let _ = r.send(self.checkout(n, lines));
            }
            Cmd::Paid(n, r) => {
                let _ = r.send(self.paid(n));
            }
            Cmd::Settled(n, r) => {
                let _ = r.send(self.settled(n));
            }
            Cmd::Taken(n, r) => {
                let _ = r.send(self.taken(n).map(|()| self.sent));
            }
            Cmd::Reopen(n, r) => {
                let _ = r.send(self.reopen(n));
            }
            Cmd::CancelCheckout(n, r) => {
                let _ = r.send(self.cancel_checkout(n).map(|()| self.sent));
            }
            Cmd::SendBack(n, used, r) => {
                let _ = r.send(self.send_back(n, used).map(|()| self.sent));
            }
            Cmd::DriveTo(n, p, r) => {
                let _ = r.send(self.drive_to(n, p));
            }
            Cmd::Open(t, r) => {
                let gain = self.cfg.rebalance_min_gain_ms;
                let res = self.queues.open(t).map_err(FleetError::from).map(|()| {
                    let moved = self.with_drive(|q, drive| q.rebalance(drive, gain));
                    self.reassigned(&moved);
                    moved
                });
                let _ = r.send(res);
            }
            Cmd::Close(t, r) => {
                let res = self.close(t);
                let _ = r.send(res);
            }
            Cmd::Call(t, r) => {
                let res = self
                    .queues
                    .till(t)
                    .ok_or(FleetError::Queue(QueueError::UnknownTill(t)))
                    .and_then(|till| till.serving.ok_or(FleetError::NobodyAtTill(t)))
                    .map(|s| {
                        if let Some(u) = self.units.get(&s.trolley) {
                            let _ = u.h.feed.send(TrolleyEvent::Call { till: t });
                        }
                        let _ = self.events.send(FleetEvent::Call {
                            till: t,
                            trolley: s.trolley,
                        });
                        s.trolley
                    });
                let _ = r.send(res);
            }
            Cmd::Restore(records, queues, r) => {
                let _ = r.send(self.restore(records, queues));
            }
            Cmd::Map(state, r) => {
                let _ = r.send(self.set_map(state));
            }
            Cmd::Snapshot(r) => {
                let trips = self
                    .units
                    .iter()
                    .map(|(&n, u)| TripState {
                        trolley: n,
                        info: self.info(n),
                        lines: u.lines,
                    })
                    .collect();
                let _ = r.send((trips, self.till_views(), self.map.version));
            }
        }
    }

    fn unit(&mut self, n: u32) -> Result<&mut Unit, FleetError> {
        self.units.get_mut(&n).ok_or(FleetError::UnknownTrolley(n))
    }

    fn apply(&mut self, n: u32, e: TripEvent) -> Result<(), FleetError> {
        let u = self.unit(n)?;
        let trip = u.trip.get_or_insert_with(|| Trip::new(n));
        trip.apply(&e)?;
        self.publish_one(n);
        Ok(())
    }

    fn phase(&self, n: u32) -> Option<TripPhase> {
        self.units.get(&n).and_then(|u| u.trip).map(|t| t.phase)
    }

    fn start_shopping(&mut self, n: u32) -> Result<(), FleetError> {
        let u = self.unit(n)?;
        if u.trip.is_none_or(|t| t.phase.is_over()) {
            u.checkout_at = None;
        }
        match u.trip.map(|t| t.phase) {
            None => {
                u.trip = Some(Trip::new(n));
                self.bay.release(n);
                Ok(())
            }
            Some(p) if p.is_over() => {
                u.trip = Some(Trip::new(n));
                self.bay.release(n);
                Ok(())
            }
            Some(TripPhase::Shopping) => Ok(()),
            p => Err(phase_err(p, "start shopping")),
        }
    }

    fn checkout(&mut self, n: u32, lines: u32) -> Result<Assignment, FleetError> {
        let phase = self.unit(n)?.trip.map(|t| t.phase);
        if !free_or_shopping(phase) {
            return Err(phase_err(phase, "check out"));
        }
        let a = self.with_drive(|q, drive| q.checkout(n, lines, |t| drive(n, t)))?;
        self.bay.release(n);
        let at = self
            .units
            .get(&n)
            .and_then(|u| self.board.get(u.h.idx))
            .map(|e| e.pos);
        let u = self.unit(n)?;
        if phase != Some(TripPhase::Shopping) {
            u.trip = Some(Trip::new(n));
        }
        u.lines = lines;
        u.checkout_at = at;
        self.apply(n, TripEvent::Checkout { till: a.till })?;
        self.target_for_queue(n, a.till, a.slot);
        Ok(a)
    }

    fn target_for_queue(&mut self, n: u32, till: TillId, slot: Option<u32>) {
        let target = match slot {
            Some(s) => Target::Slot(till, s),
            None => self.wait_target(n, till),
        };
        self.set_target(n, target);
    }

    /// Where trolley `n` waits for a slot of `till`: where it stands if it may
    /// (`holds_here`), else at the lowest waiting spot of the till no other trolley is given.
    fn wait_target(&self, n: u32, till: TillId) -> Target {
        if self.holds_here(n) {
            return Target::Hold(till);
        }
        let spot = self.free_index(
            |t| matches!(t, Target::Waiting(w, _) if *w == till),
            |t| match t {
                Target::Waiting(_, i) => Some(*i),
                _ => None,
            },
        );
        Target::Waiting(till, spot)
    }

    /// Whether trolley `n` waits for a slot where it stands: in an aisle, where its customer
    /// shopped, off the ways to and from the tills. Trolleys waiting at spots round the tills
    /// stood in those ways however the spots were laid out (measured: 300 s jams in front of
    /// lane 2 and in the exit from till 1 with 30 trolleys in tests/api/ws.rs).
    fn holds_here(&self, n: u32) -> bool {
        self.units
            .get(&n)
            .and_then(|u| self.board.get(u.h.idx))
            .is_some_and(|e| self.map.holds_here(e.pos))
    }

    /// The lowest spot index no trolley with a `kind` target uses.
    fn free_index(
        &self,
        kind: impl Fn(&Target) -> bool,
        index: impl Fn(&Target) -> Option<usize>,
    ) -> usize {
        let used: std::collections::BTreeSet<usize> = self
            .units
            .values()
            .filter(|u| kind(&u.target))
            .filter_map(|u| index(&u.target))
            .collect();
        (0..).find(|i| !used.contains(i)).unwrap_or(0)
    }

    fn paid(&mut self, n: u32) -> Result<(), FleetError> {
        let trip = self.unit(n)?.trip.ok_or(phase_err(None, "be paid"))?;
        self.apply(n, TripEvent::Paid)?;
        if let Some(t) = trip.till
            && let Err(e) = self.queues.leave(t, n)
        {
            tracing::warn!(trolley.id = n, error = %e, "paid trolley was not at its till");
        }
        self.apply(n, TripEvent::LeftForPickup)?;
        let spot = self.free_index(
            |t| matches!(t, Target::Pickup(_)),
            |t| match t {
                Target::Pickup(i) => Some(*i),
                _ => None,
            },
        );
        self.set_target(n, Target::Pickup(spot));
        Ok(())
    }

    fn settled(&mut self, n: u32) -> Result<(), FleetError> {
        let trip = self.unit(n)?.trip;
        match trip.map(|t| (t.phase, t.till)) {
            Some((TripPhase::AtTill, _)) => self.paid(n),
            Some((TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill, Some(till))) => {
                // A payment is taken only at the till: the trolley had arrived there.
                self.queues.remove(n);
                let u = self.unit(n)?;
                u.trip = Some(Trip {
                    trolley: n,
                    phase: TripPhase::AtTill,
                    till: Some(till),
                    slot: None,
                    spot: None,
                });
                self.paid(n)
            }
            Some((TripPhase::Paid | TripPhase::ToPickup | TripPhase::ReadyForPickup, _)) => Ok(()),
            p => Err(phase_err(p.map(|(p, _)| p), "leave a paid till")),
        }
    }

    fn taken(&mut self, n: u32) -> Result<(), FleetError> {
        self.apply(n, TripEvent::Released)?;
        if let Some(u) = self.units.get_mut(&n) {
            u.lines = 0;
            u.checkout_at = None;
        }
        self.set_target(n, Target::None);
        self.send_home(n);
        Ok(())
    }

    /// Sends released trolley `n` back to the bay: it claims a spot and drives there
    /// (`returning`). With every spot held or blocked it stays `released` where it is (the next
    /// tick asks again); with `return_to_bay` off it always does.
    fn send_home(&mut self, n: u32) {
        if !self.cfg.return_to_bay || self.phase(n) != Some(TripPhase::Released) {
            return;
        }
        let Some(spot) = self.claim_spot(n, None) else {
            return;
        };
        match self.apply(n, TripEvent::Returning { spot }) {
            Ok(()) => self.set_target(n, Target::Bay(spot as usize)),
            Err(e) => {
                tracing::warn!(trolley.id = n, error = %e, "return to the bay refused by the trip");
                self.bay.release(n);
            }
        }
    }

    /// Claims a bay spot for trolley `n` (`prefer` if it is free): one no other trolley holds
    /// and none that holds no spot stands on.
    fn claim_spot(&mut self, n: u32, prefer: Option<u32>) -> Option<u32> {
        let map = self.map.clone();
        let board = self.board.all();
        let me = self.units.get(&n).map(|u| u.h.idx);
        let near = 2.0 * map.world.radius_m();
        let holders: Vec<u32> = self.bay.claims().map(|(_, t)| t).collect();
        let blocked = |s: u32| {
            let Some(p) = map.bay.get(s as usize) else {
                return true;
            };
            board.iter().enumerate().any(|(i, e)| {
                Some(i) != me && !holders.contains(&e.trolley) && (e.pos - p).norm() < near
            })
        };
        self.bay.claim(n, prefer, blocked)
    }

    /// A free trolley standing on a bay spot (as it is added) holds that spot.
    fn claim_standing(&mut self, n: u32) {
        let Some(pos) = self
            .units
            .get(&n)
            .and_then(|u| self.board.get(u.h.idx))
            .map(|e| e.pos)
        else {
            return;
        };
        let tolerance = self.cfg.spot_tolerance_m;
        let on = self
            .map
            .bay
            .iter()
            .position(|s| (s - pos).norm() <= tolerance);
        if let Some(s) = on.and_then(|s| u32::try_from(s).ok())
            && self.bay.holder(s).is_none()
        {
            self.bay.claim(n, Some(s), |x| x != s);
        }
    }

    fn reopen(&mut self, n: u32) -> Result<(), FleetError> {
        let phase = self.phase(n);
        if !matches!(
            phase,
            Some(TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill)
        ) {
            return Err(phase_err(phase, "reopen"));
        }
        self.queues.remove(n);
        self.apply(n, TripEvent::Reopened)?;
        self.set_target(n, Target::None);
        Ok(())
    }

    /// The customer cancelled the checkout (see `Fleet::cancel_checkout`): only while the
    /// trolley drives to its queue or waits in it; it leaves the queue (everyone behind moves
    /// up as slots free) and drives back to where checkout was pressed, `shopping`.
    fn cancel_checkout(&mut self, n: u32) -> Result<(), FleetError> {
        let phase = self.unit(n)?.trip.map(|t| t.phase);
        if !matches!(phase, Some(TripPhase::ToQueue | TripPhase::Queued)) {
            return Err(phase_err(phase, "cancel the checkout"));
        }
        if let Err(e) = self.queues.withdraw(n) {
            // A queued trip is always in a queue (restore reconciles the two); go on anyway.
            tracing::warn!(trolley.id = n, error = %e, "a cancelled trolley was in no queue");
        }
        self.apply(n, TripEvent::CheckoutCancelled)?;
        let back = self.units.get(&n).and_then(|u| u.checkout_at);
        self.set_target(n, back.map_or(Target::None, Target::Free));
        Ok(())
    }

    /// A trolley left in the store goes back to the bay (see `Fleet::send_back`): a shopping
    /// (or free) trolley's trip ends `abandoned` → `released`, then it is sent home like a
    /// collected one; one already released waits for a spot as before; one returning or
    /// parked is left as it is, unless it was `used` since (a customer scanned into it where it
    /// stood and pushed it away): then it is released and sent home afresh. Any trip under way
    /// is refused.
    fn send_back(&mut self, n: u32, used: bool) -> Result<(), FleetError> {
        let phase = self.unit(n)?.trip.map(|t| t.phase);
        match phase {
            None | Some(TripPhase::Shopping) => self.apply(n, TripEvent::Abandoned)?,
            Some(TripPhase::Released) => {}
            Some(TripPhase::Returning | TripPhase::Parked) if used => {
                if let Some(u) = self.units.get_mut(&n) {
                    u.trip = Some(Trip {
                        phase: TripPhase::Released,
                        ..Trip::new(n)
                    });
                }
                self.publish_one(n);
            }
            Some(TripPhase::Returning | TripPhase::Parked) => return Ok(()),
            p => return Err(phase_err(p, "be returned to the bay")),
        }
        if let Some(u) = self.units.get_mut(&n) {
            u.lines = 0;
            u.checkout_at = None;
        }
        // A free trolley may hold the spot it stood on: it gives it up and takes one anew.
        self.bay.release(n);
        self.set_target(n, Target::None);
        self.send_home(n);
        Ok(())
    }

    fn drive_to(&mut self, n: u32, p: Point2<Real>) -> Result<(), FleetError> {
        let phase = self.unit(n)?.trip.map(|t| t.phase);
        if !free_or_shopping(phase) {
            return Err(phase_err(phase, "be driven"));
        }
        if phase.is_some_and(TripPhase::is_over) {
            // Driven away from the bay: its return is over, it is simply free.
            if let Some(u) = self.units.get_mut(&n) {
                u.trip = None;
            }
        }
        self.bay.release(n);
        // Driven elsewhere: a cancelled checkout's way back is over.
        if let Some(u) = self.units.get_mut(&n) {
            u.checkout_at = None;
        }
        self.set_target(n, Target::Free(p));
        Ok(())
    }

    fn close(&mut self, t: TillId) -> Result<Vec<Reassignment>, FleetError> {
        let moved = self.with_drive(|q, drive| q.close(t, drive))?;
        self.reassigned(&moved);
        Ok(moved)
    }

    fn reassigned(&mut self, moved: &[Reassignment]) {
        for r in moved {
            if let Err(e) = self.apply(r.trolley, TripEvent::Reassigned { till: r.to.till }) {
                tracing::warn!(trolley.id = r.trolley, error = %e, "reassignment refused by the trip");
            }
            self.target_for_queue(r.trolley, r.to.till, r.to.slot);
        }
    }

    /// Runs `f` on the queues with the drive-time estimate of trolley `n` to till `t`
    /// [ms, simulated] (queue lengths as they were before `f`).
    fn with_drive<R>(
        &mut self,
        f: impl FnOnce(&mut TillQueues, &dyn Fn(u32, TillId) -> Option<u64>) -> R,
    ) -> R {
        let before = self.queues.clone();
        let (units, board, map) = (&self.units, &self.board, &self.map);
        let drive = |n: u32, t: TillId| drive_ms_of(units, board, map, &before, n, t);
        f(&mut self.queues, &drive)
    }

    fn target_point(&self, t: Target) -> Option<(Point2<Real>, Real)> {
        let m = &self.map;
        let c = &self.cfg;
        let pick = |v: &[Point2<Real>], i: usize| (!v.is_empty()).then(|| v[i % v.len()]);
        match t {
            Target::None => None,
            Target::Free(p) => Some((p, c.spot_tolerance_m)),
            Target::Slot(till, s) => m
                .till(till)
                .and_then(|g| g.slots.get(s as usize))
                .map(|&p| (p, c.slot_tolerance_m)),
            Target::Hold(_) => None,
            Target::Waiting(till, i) => m
                .till(till)
                .and_then(|g| pick(&g.waiting, i))
                .map(|p| (p, c.spot_tolerance_m)),
            Target::Stop(till) => m.till(till).map(|g| (g.stop, c.stop_tolerance_m)),
            Target::Pickup(i) => pick(&m.pickup, i).map(|p| (p, c.spot_tolerance_m)),
            Target::Bay(i) => pick(&m.bay, i).map(|p| (p, c.spot_tolerance_m)),
        }
    }

    fn set_target(&mut self, n: u32, t: Target) {
        self.send_goal(n, t, None);
    }

    fn send_goal(&mut self, n: u32, t: Target, place_at: Option<Point2<Real>>) {
        let target = self.target_point(t);
        let Some(u) = self.units.get_mut(&n) else {
            return;
        };
        u.target = t;
        u.seq += 1;
        let seq = u.seq;
        u.h.goal.send_replace(Goal {
            seq,
            target,
            place_at,
            lanes: matches!(t, Target::Slot(..) | Target::Waiting(..) | Target::Stop(_)),
        });
    }

    fn arrived(&mut self, n: u32, seq: u64) {
        let Some(u) = self.units.get(&n) else { return };
        if u.seq != seq {
            return;
        }
        let res = match u.target {
            Target::Slot(..) => match self.queues.arrived(n) {
                Ok(a) => {
                    let trip = u.trip;
                    let already = trip
                        .is_some_and(|t| t.phase == TripPhase::Queued && t.slot == Some(a.slot));
                    if already {
                        Ok(())
                    } else if a.joined {
                        self.apply(n, TripEvent::JoinedQueue { slot: a.slot })
                    } else {
                        self.apply(n, TripEvent::Advanced { slot: a.slot })
                    }
                }
                Err(e) => Err(e.into()),
            },
            Target::Stop(_) if u.trip.is_some_and(|t| t.phase == TripPhase::ToTill) => {
                self.apply(n, TripEvent::ArrivedAtTill)
            }
            Target::Pickup(_) if u.trip.is_some_and(|t| t.phase == TripPhase::ToPickup) => {
                self.apply(n, TripEvent::ArrivedAtPickup)
            }
            Target::Bay(_) if u.trip.is_some_and(|t| t.phase == TripPhase::Returning) => {
                self.apply(n, TripEvent::Parked)
            }
            // A cancelled checkout is back where checkout was pressed: its way back is over,
            // durably, so a restart does not drive it there again from wherever its customer
            // has pushed it since.
            Target::Free(_)
                if u.checkout_at.is_some()
                    && u.trip.is_some_and(|t| t.phase == TripPhase::Shopping) =>
            {
                if let Some(u) = self.units.get_mut(&n) {
                    u.checkout_at = None;
                }
                self.record(n);
                Ok(())
            }
            _ => Ok(()),
        };
        if let Err(e) = res {
            tracing::debug!(trolley.id = n, error = %e, "arrival ignored");
        }
    }

    fn tick(&mut self) {
        self.people.prune(Instant::now());
        // Released trolleys that found no free bay spot ask again.
        let waiting: Vec<u32> = self
            .units
            .iter()
            .filter(|(_, u)| u.trip.is_some_and(|t| t.phase == TripPhase::Released))
            .map(|(&n, _)| n)
            .collect();
        for n in waiting {
            self.send_home(n);
        }
        let ids: Vec<TillId> = self.queues.tills().map(|t| t.id).collect();
        let board = self.board.all();
        for t in ids {
            // Trolleys standing in the lane go before those still on their way to it.
            if let Some(g) = self.map.till(t) {
                let units = &self.units;
                let at = |n: u32| {
                    let idx = units.get(&n)?.h.idx;
                    board.get(idx).map(|e| e.pos)
                };
                if let Ok(moves) = self
                    .queues
                    .reorder(t, |n, slot| at(n).is_some_and(|p| g.behind(p, slot)))
                {
                    for m in moves {
                        self.set_target(m.trolley, Target::Slot(m.till, m.slot));
                    }
                }
            }
            let moves = match self.queues.advance(t) {
                Ok(m) => m,
                Err(_) => continue,
            };
            for m in moves {
                self.set_target(m.trolley, Target::Slot(m.till, m.slot));
            }
            // Trolleys without a slot wait at a waiting spot of this till.
            let unslotted: Vec<u32> = self
                .queues
                .till(t)
                .map(|q| {
                    q.queue
                        .iter()
                        .filter(|e| e.slot.is_none())
                        .map(|e| e.trolley)
                        .collect()
                })
                .unwrap_or_default();
            for n in unslotted {
                let ok = self.units.get(&n).is_some_and(
                    |u| matches!(u.target, Target::Waiting(w, _) | Target::Hold(w) if w == t),
                );
                if !ok {
                    self.target_for_queue(n, t, None);
                }
            }
            // The 2 m rule.
            let Some(g) = self.map.till(t) else { continue };
            let Some(head) = self
                .queues
                .till(t)
                .and_then(|q| q.queue.front())
                .map(|e| e.trolley)
            else {
                continue;
            };
            let stop = (f64::from(g.stop.x), f64::from(g.stop.y));
            let others = self.units.iter().filter_map(|(&n, u)| {
                board
                    .get(u.h.idx)
                    .map(|e| (n, (f64::from(e.pos.x), f64::from(e.pos.y))))
            });
            let clear = clear_of_others(stop, head, others, f64::from(g.clear_radius_m));
            if let Ok(Some(n)) = self.queues.try_enter(t, clear) {
                match self.apply(n, TripEvent::CalledToTill) {
                    Ok(()) => self.set_target(n, Target::Stop(t)),
                    Err(e) => {
                        tracing::warn!(trolley.id = n, error = %e, "entry refused by the trip")
                    }
                }
            }
        }
    }

    fn info(&self, n: u32) -> PhaseInfo {
        let trip = self.units.get(&n).and_then(|u| u.trip);
        let phase = trip.map(|t| t.phase);
        let queue_position = match phase {
            Some(
                TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill | TripPhase::AtTill,
            ) => self.queues.position_of(n).map(|(_, p)| p),
            _ => None,
        };
        PhaseInfo {
            phase,
            till: trip.and_then(|t| t.till),
            queue_position,
            slot: trip.and_then(|t| t.slot),
        }
    }

    fn till_views(&self) -> Vec<TillView> {
        self.queues
            .tills()
            .map(|t| TillView {
                id: t.id,
                name: self
                    .map
                    .till(t.id)
                    .map(|g| g.name.clone())
                    .unwrap_or_default(),
                open: t.open,
                serving: t.serving.map(|s| s.trolley),
                queue: t.queue.iter().map(|e| e.trolley).collect(),
            })
            .collect()
    }

    fn record(&mut self, n: u32) {
        let Some(u) = self.units.get(&n) else { return };
        let pos = self.board.get(u.h.idx).map(|e| e.pos);
        self.record_seq += 1;
        let rec = TripRecord {
            trolley: n,
            trip: u.trip,
            lines: u.lines,
            pose: pos.map_or(Pose::default(), |p| Pose {
                x: p.x,
                y: p.y,
                ..Pose::default()
            }),
            checkout_at: u.checkout_at.map(|p| [p.x, p.y]),
            seq: self.record_seq,
        };
        self.save(Durable::Trip(rec));
    }

    /// Hands `record` to the persister, counted.
    fn save(&mut self, record: Durable) {
        self.sent += 1;
        let _ = self.persist.send(record);
    }

    /// Publishes trolley `n`'s phase if it changed: its status, its feed, the dashboard, the
    /// store.
    fn publish_one(&mut self, n: u32) {
        let info = self.info(n);
        let Some(u) = self.units.get(&n) else { return };
        if *u.h.status.borrow() == info {
            return;
        }
        u.h.status.send_replace(info);
        let _ = u.h.feed.send(TrolleyEvent::Phase(info));
        let _ = self.events.send(FleetEvent::Phase { trolley: n, info });
        if info.phase.is_some() {
            self.record(n);
        }
    }

    /// Publishes every phase and queue that changed since the last call.
    fn publish(&mut self) {
        let numbers: Vec<u32> = self.units.keys().copied().collect();
        for n in numbers {
            self.publish_one(n);
        }
        let views = self.till_views();
        if views != self.last_views {
            for v in &views {
                if !self.last_views.contains(v) {
                    let _ = self.events.send(FleetEvent::Queue(v.clone()));
                }
            }
            self.last_views = views;
        }
        if self.last_queues.as_ref() != Some(&self.queues) {
            self.last_queues = Some(self.queues.clone());
            self.save(Durable::Queues(self.queues.clone()));
        }
    }

    fn set_map(&mut self, state: Arc<MapState>) -> Result<(), FleetError> {
        let old: Vec<usize> = self.map.tills.iter().map(|t| t.slots.len()).collect();
        let new: Vec<usize> = state.tills.iter().map(|t| t.slots.len()).collect();
        if old != new {
            return Err(FleetError::TillsChanged(format!(
                "slots per till {old:?} → {new:?}"
            )));
        }
        self.map = state.clone();
        self.map_tx.send_replace(state);
        // Spots beyond the new bay are gone: their trolleys are sent home again.
        for n in self.bay.resize(spot_count(&self.map)) {
            if let Some(u) = self.units.get_mut(&n)
                && let Some(t) = u.trip.as_mut()
                && matches!(t.phase, TripPhase::Returning | TripPhase::Parked)
            {
                *t = Trip {
                    phase: TripPhase::Released,
                    spot: None,
                    ..Trip::new(n)
                };
                u.target = Target::None;
            }
        }
        // Symbolic targets (slot k of till t) may sit elsewhere now: order them again.
        let targets: Vec<(u32, Target)> = self.units.iter().map(|(&n, u)| (n, u.target)).collect();
        for (n, t) in targets {
            if t != Target::None {
                self.set_target(n, t);
            }
        }
        let _ = self.events.send(FleetEvent::Map {
            version: self.map.version,
        });
        Ok(())
    }

    fn restore(
        &mut self,
        records: Vec<TripRecord>,
        queues: Option<TillQueues>,
    ) -> Result<(), FleetError> {
        // The latest record per trolley wins.
        let mut latest: BTreeMap<u32, TripRecord> = BTreeMap::new();
        for r in records {
            if latest.get(&r.trolley).is_none_or(|o| o.seq <= r.seq) {
                latest.insert(r.trolley, r);
            }
        }
        for &n in latest.keys() {
            if !self.units.contains_key(&n) {
                return Err(FleetError::UnknownTrolley(n));
            }
        }
        if let Some(mut q) = queues {
            let same = q
                .tills()
                .map(|t| (t.id, t.slots))
                .eq(self.queues.tills().map(|t| (t.id, t.slots)));
            if same {
                q.config = self.cfg.queue;
                self.queues = q;
            } else {
                tracing::warn!("persisted queues do not match the map's tills; rebuilding them");
            }
        }
        self.record_seq = latest
            .values()
            .map(|r| r.seq)
            .max()
            .unwrap_or(0)
            .max(self.record_seq);
        for (n, r) in &latest {
            let u = self.unit(*n)?;
            u.trip = r.trip;
            u.lines = r.lines;
            u.checkout_at = r
                .checkout_at
                .filter(|p| p.iter().all(|v| v.is_finite()))
                .map(|[x, y]| Point2::new(x, y));
        }
        self.restore_spots(&latest);
        // Reconcile: queued trips must be in a queue, queue entries must have a queued trip.
        let queued: Vec<(u32, Trip)> = self
            .units
            .iter()
            .filter_map(|(&n, u)| u.trip.map(|t| (n, t)))
            .filter(|(_, t)| matches!(t.phase, TripPhase::ToQueue | TripPhase::Queued))
            .collect();
        for (n, trip) in &queued {
            if self.queues.entry(*n).is_none() {
                let lines = self.units.get(n).map_or(0, |u| u.lines);
                let till = trip.till.unwrap_or(1);
                let placed = self
                    .queues
                    .assign(*n, till, lines, 0)
                    .or_else(|_| self.queues.checkout(*n, lines, |_| Some(0)));
                if let Ok(a) = placed
                    && let Some(u) = self.units.get_mut(n)
                {
                    let mut t = Trip::new(*n);
                    let _ = t.apply(&TripEvent::Checkout { till: a.till });
                    u.trip = Some(t);
                }
            }
        }
        let in_queues: Vec<u32> = self
            .queues
            .tills()
            .flat_map(|t| t.queue.iter().map(|e| e.trolley))
            .collect();
        for n in in_queues {
            let ok = matches!(self.phase(n), Some(TripPhase::ToQueue | TripPhase::Queued));
            if !ok {
                self.queues.remove(n);
            }
        }
        // Put every trolley where it was and give it its goal again.
        let numbers: Vec<u32> = latest.keys().copied().collect();
        for n in numbers {
            let rec = &latest[&n];
            let at = Point2::new(rec.pose.x, rec.pose.y);
            if let Some(u) = self.units.get(&n) {
                self.board.set(u.h.idx, at, nalgebra::Vector2::zeros());
            }
            let trip = self.units.get(&n).and_then(|u| u.trip);
            let target = match trip.map(|t| (t.phase, t.till)) {
                Some((TripPhase::ToQueue | TripPhase::Queued, Some(till))) => {
                    match self.queues.entry(n).map(|(t, e)| (t, e.slot)) {
                        Some((t, Some(s))) => Target::Slot(t, s),
                        Some((t, None)) => Target::Waiting(t, 0),
                        None => Target::Waiting(till, 0),
                    }
                }
                Some((TripPhase::ToTill | TripPhase::AtTill | TripPhase::Paid, Some(till))) => {
                    Target::Stop(till)
                }
                Some((TripPhase::ToPickup | TripPhase::ReadyForPickup, _)) => {
                    Target::Pickup(n as usize)
                }
                Some((TripPhase::Returning | TripPhase::Parked, _)) => trip
                    .and_then(|t| t.spot)
                    .map_or(Target::None, |s| Target::Bay(s as usize)),
                // A cancelled checkout on its way back to where checkout was pressed.
                Some((TripPhase::Shopping, _)) => self
                    .units
                    .get(&n)
                    .and_then(|u| u.checkout_at)
                    .map_or(Target::None, Target::Free),
                _ => Target::None,
            };
            let target = match target {
                Target::Waiting(t, _) => self.wait_target(n, t),
                Target::Pickup(_) => {
                    let i = self.free_index(
                        |x| matches!(x, Target::Pickup(_)),
                        |x| match x {
                            Target::Pickup(i) => Some(*i),
                            _ => None,
                        },
                    );
                    Target::Pickup(i)
                }
                t => t,
            };
            self.send_goal(n, target, Some(at));
            // A trip persisted just after payment leaves for pickup now.
            if self.phase(n) == Some(TripPhase::Paid) {
                let _ = self.apply(n, TripEvent::LeftForPickup);
                let i = self.free_index(
                    |x| matches!(x, Target::Pickup(_)),
                    |x| match x {
                        Target::Pickup(i) => Some(*i),
                        _ => None,
                    },
                );
                self.set_target(n, Target::Pickup(i));
            }
        }
        Ok(())
    }
}

impl Controller {
    /// After a restore: every returning or parked trolley holds its saved spot again (another
    /// free one if that one is taken, `released` if none is: it asks again each tick); a
    /// trolley in a trip that is not over holds none.
    fn restore_spots(&mut self, latest: &BTreeMap<u32, TripRecord>) {
        for &n in latest.keys() {
            let Some(trip) = self.units.get(&n).and_then(|u| u.trip) else {
                continue;
            };
            match trip.phase {
                TripPhase::Returning | TripPhase::Parked => {
                    // A spot claimed as it was added (where it stood) gives way to its own.
                    let held = self.bay.spot_of(n);
                    if held.is_some() && held != trip.spot {
                        self.bay.release(n);
                    }
                    let got = self.claim_spot(n, trip.spot);
                    let Some(u) = self.units.get_mut(&n) else {
                        continue;
                    };
                    u.trip = Some(match got {
                        Some(s) if Some(s) == trip.spot => trip,
                        Some(s) => Trip {
                            phase: TripPhase::Returning,
                            spot: Some(s),
                            ..trip
                        },
                        None => Trip {
                            phase: TripPhase::Released,
                            spot: None,
                            ..trip
                        },
                    });
                }
                // Released (it asks for a spot at the next tick) or still under way.
                _ => {
                    self.bay.release(n);
                }
            }
        }
    }
}

/// How many spots the bay of `map` has.
fn spot_count(map: &MapState) -> u32 {
    u32::try_from(map.bay.len()).unwrap_or(u32::MAX)
}

/// Whether a trolley in `phase` may start a new trip or go on shopping: free, shopping, or its
/// trip is over (released, returning to the bay, parked).
fn free_or_shopping(phase: Option<TripPhase>) -> bool {
    phase.is_none_or(|p| p == TripPhase::Shopping || p.is_over())
}

/// Drive time of trolley `n` to the end of till `t`'s queue, from the route length at the
/// trolley speed [ms, simulated]; `None` when no route reaches it.
fn drive_ms_of(
    units: &BTreeMap<u32, Unit>,
    board: &Board,
    map: &MapState,
    queues: &TillQueues,
    n: u32,
    t: TillId,
) -> Option<u64> {
    let idx = units.get(&n)?.h.idx;
    let from = board.get(idx)?.pos;
    let g = map.till(t)?;
    let len = queues.till(t).map_or(0, |q| q.queue.len());
    let end = if len < g.slots.len() {
        g.slots[len]
    } else {
        *g.waiting.first().unwrap_or(&g.slots[g.slots.len() - 1])
    };
    let route = map.world.route().route(&map.world, from, end)?;
    let m = route_length(from, &route) / map.profile.max_speed_mps.max(1e-3);
    Some((f64::from(m) * 1_000.0) as u64)
}
