//! Till queues: one FIFO of trolleys per till, slots along each till's queue lane, the 2 m
//! entry rule, opening and closing tills, and the choice of till at checkout.
//!
//! Owns: [`TillQueues`] (all tills and their queues), [`QueueConfig`] (timing constants),
//! [`clear_of_others`] (the report's 2 m rule) and the estimate formula. Pure: the runtime
//! supplies drive times and trolley positions, and turns the returned [`Move`]s, [`Arrival`]s
//! and [`Reassignment`]s into planner goals and trip events (`trip::TripEvent`).
//!
//! # Lane model
//! Till `t` has `slots` places along its queue lane, numbered from 0 at the head (next to the
//! till). Each queued trolley has a *target* slot (where it is, or is driving to) or none (the
//! lane is full: it waits at the lane entrance). Along the FIFO the targets strictly increase,
//! and trolleys without a slot come last. [`TillQueues::advance`] moves each trolley that has
//! arrived in its slot one slot forward when that slot is free and not still being left by the
//! trolley ahead; a trolley without a slot gets the first free one. The head (slot 0, arrived)
//! enters the till through [`TillQueues::try_enter`] only when the till is free, the till is
//! open, and no other trolley is within [`QueueConfig::clearance_m`] (2 m) of the till.
//!
//! # Estimates
//! ```text
//! work(lines)       = lines × ms_per_line + ms_per_payment                       [ms]
//! ahead(t)          = Σ work(bill) over the trolley at till t and its whole queue [ms]
//! wait(t)           = max(0, ahead(t) − drive(t))                                [ms]
//! finish(t, lines)  = max(drive(t), ahead(t)) + work(lines)                      [ms from now]
//! ```
//! `drive(t)` is the trolley's drive time to the end of till `t`'s queue \[ms\], from the
//! runtime's route guide. Checkout picks the open till with the earliest `finish`; ties go to
//! the shorter queue, then the lower till id. Bills ahead count in full (no partial progress):
//! a conservative estimate that needs no clock.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};

/// A till's number (1, 2, 3 in the demo store).
pub type TillId = u32;

/// Timing constants of the estimate, and the entry clearance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct QueueConfig {
    /// Cashier time per bill line \[ms\] (checking, bagging).
    pub ms_per_line: u64,
    /// Cashier time per payment \[ms\].
    pub ms_per_payment: u64,
    /// No other trolley may be this close to the till when the head enters \[m\] (the report: 2).
    pub clearance_m: f64,
}

impl Default for QueueConfig {
    /// 4 s per line, 40 s per payment, 2 m clearance.
    fn default() -> Self {
        QueueConfig {
            ms_per_line: 4_000,
            ms_per_payment: 40_000,
            clearance_m: 2.0,
        }
    }
}

impl QueueConfig {
    /// `lines × ms_per_line + ms_per_payment` \[ms\], saturating.
    pub fn work_ms(&self, lines: u32) -> u64 {
        u64::from(lines)
            .saturating_mul(self.ms_per_line)
            .saturating_add(self.ms_per_payment)
    }

    /// Each queued trolley's estimated wait \[ms\], head first: the cashier's work left on the
    /// bill being served (`serving`: its lines, and how long it has been at the till \[ms\]; the
    /// work left is never below zero), then on every bill ahead of it (`queue`: the lines of
    /// each queued bill, head first).
    pub fn waits_ms(&self, serving: Option<(u32, u64)>, queue: &[u32]) -> Vec<u64> {
        let mut ahead = serving.map_or(0, |(lines, served_ms)| {
            self.work_ms(lines).saturating_sub(served_ms)
        });
        queue
            .iter()
            .map(|&lines| {
                let wait = ahead;
                ahead = ahead.saturating_add(self.work_ms(lines));
                wait
            })
            .collect()
    }
}

/// Why a queue operation is refused (HTTP 404 for unknown ids, else 409).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum QueueError {
    /// No till with this id.
    #[error("till {0} does not exist")]
    UnknownTill(TillId),
    /// The till is closed.
    #[error("till {0} is closed")]
    Closed(TillId),
    /// No open till at all.
    #[error("no till is open")]
    NoOpenTill,
    /// Closing the last open till while trolleys queue for it.
    #[error("till {0} is the last open till and has a queue")]
    LastOpenTill(TillId),
    /// The trolley is already queued or at a till.
    #[error("trolley {0} is already in a till queue")]
    AlreadyQueued(u32),
    /// The trolley is in no queue.
    #[error("trolley {0} is not in a till queue")]
    NotQueued(u32),
    /// The trolley waits for a free slot and has none to arrive in.
    #[error("trolley {0} has no queue slot yet")]
    NoSlot(u32),
    /// Two tills with one id.
    #[error("till {0} is listed twice")]
    DuplicateTill(TillId),
    /// A till without queue slots.
    #[error("till {0} needs at least one queue slot")]
    NoSlots(TillId),
}

/// A till as configured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TillSpec {
    /// Its number.
    pub id: TillId,
    /// Slots along its queue lane (at least 1: the head waits in slot 0).
    pub slots: u32,
    /// Open at start.
    pub open: bool,
}

/// A trolley in a queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct QueueEntry {
    /// Trolley number.
    pub trolley: u32,
    /// Lines on its bill (for the estimate).
    pub lines: u32,
    /// Target slot (0 = head), or `None` while the lane is full.
    pub slot: Option<u32>,
    /// Whether it has arrived in its target slot.
    pub in_slot: bool,
    /// Whether it has been in a slot of this queue before (its next arrival is an advance).
    pub joined: bool,
}

/// The trolley being served at a till.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Serving {
    /// Trolley number.
    pub trolley: u32,
    /// Lines on its bill.
    pub lines: u32,
}

/// One till: open or not, who is at it, who queues for it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Till {
    /// Its number.
    pub id: TillId,
    /// Slots along its queue lane.
    pub slots: u32,
    /// Whether new trolleys may be sent here.
    pub open: bool,
    /// The trolley let in (driving in, or at the till), until it leaves.
    pub serving: Option<Serving>,
    /// The FIFO, head first.
    pub queue: VecDeque<QueueEntry>,
}

/// Where a checkout sent a trolley.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Assignment {
    /// The till.
    pub till: TillId,
    /// Place in the FIFO, 1 = next to enter.
    pub queue_position: u32,
    /// The slot to drive to, or `None` if the lane is full (wait at its entrance).
    pub slot: Option<u32>,
    /// Estimated wait from reaching the queue to entering the till \[ms\].
    pub estimated_wait_ms: u64,
    /// Estimated time from now until its own bill is done \[ms\].
    pub estimated_finish_ms: u64,
}

/// The estimate for one till (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Estimate {
    /// The till.
    pub till: TillId,
    /// Drive time to its queue \[ms\].
    pub drive_ms: u64,
    /// Work ahead \[ms\].
    pub ahead_ms: u64,
    /// `max(0, ahead − drive)` \[ms\].
    pub wait_ms: u64,
    /// `max(drive, ahead) + work(lines)` \[ms\].
    pub finish_ms: u64,
}

/// A trolley told to drive to a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Move {
    /// Trolley number.
    pub trolley: u32,
    /// Its till.
    pub till: TillId,
    /// The slot to drive to.
    pub slot: u32,
}

/// A trolley that reached its slot; the trip event is `JoinedQueue { slot }` if `joined`,
/// else `Advanced { slot }`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Arrival {
    /// Trolley number.
    pub trolley: u32,
    /// Its till.
    pub till: TillId,
    /// The slot reached.
    pub slot: u32,
    /// First slot in this queue.
    pub joined: bool,
}

/// A trolley sent from a closing till to another (trip event `Reassigned { till }`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Reassignment {
    /// Trolley number.
    pub trolley: u32,
    /// The closed till.
    pub from: TillId,
    /// Where it goes now.
    pub to: Assignment,
}

/// Whether no trolley other than `head` is within `clearance_m` of the till's entry point
/// `till_xy` (store frame, metres). Positions are trolley centres.
///
/// ```
/// use tillway::domain::till_queue::clear_of_others;
/// let others = [(1, (0.0, 0.0)), (2, (1.5, 0.0)), (3, (3.0, 0.0))];
/// assert!(!clear_of_others((0.0, 0.0), 1, others, 2.0)); // trolley 2 is 1.5 m away
/// assert!(clear_of_others((0.0, 0.0), 2, [(2, (0.5, 0.0)), (3, (2.5, 0.0))], 2.0));
/// ```
pub fn clear_of_others(
    till_xy: (f64, f64),
    head: u32,
    trolleys: impl IntoIterator<Item = (u32, (f64, f64))>,
    clearance_m: f64,
) -> bool {
    trolleys.into_iter().all(|(n, (x, y))| {
        // A NaN position compares false: it counts as near (safety first).
        n == head || (x - till_xy.0).hypot(y - till_xy.1) > clearance_m
    })
}

/// Every till with its queue. Serde-able, so the runtime can persist and restore it whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TillQueues {
    /// Timing constants.
    pub config: QueueConfig,
    tills: BTreeMap<TillId, Till>,
}

impl TillQueues {
    /// Tills as configured, all queues empty.
    pub fn new(
        config: QueueConfig,
        tills: impl IntoIterator<Item = TillSpec>,
    ) -> Result<TillQueues, QueueError> {
        let mut map = BTreeMap::new();
        for t in tills {
            if t.slots == 0 {
                return Err(QueueError::NoSlots(t.id));
            }
            let till = Till {
                id: t.id,
                slots: t.slots,
                open: t.open,
                serving: None,
                queue: VecDeque::new(),
            };
            if map.insert(t.id, till).is_some() {
                return Err(QueueError::DuplicateTill(t.id));
            }
        }
        Ok(TillQueues { config, tills: map })
    }

    /// All tills, by id.
    pub fn tills(&self) -> impl Iterator<Item = &Till> {
        self.tills.values()
    }

    /// One till.
    pub fn till(&self, id: TillId) -> Option<&Till> {
        self.tills.get(&id)
    }

    fn till_mut(&mut self, id: TillId) -> Result<&mut Till, QueueError> {
        self.tills.get_mut(&id).ok_or(QueueError::UnknownTill(id))
    }

    /// Where a trolley is: its till and FIFO position (1 = next), or `0` when it is being
    /// served at the till.
    pub fn position_of(&self, trolley: u32) -> Option<(TillId, u32)> {
        self.tills.values().find_map(|t| {
            if t.serving.is_some_and(|s| s.trolley == trolley) {
                return Some((t.id, 0));
            }
            t.queue
                .iter()
                .position(|e| e.trolley == trolley)
                .map(|i| (t.id, i as u32 + 1))
        })
    }

    /// The queue entry of a trolley.
    pub fn entry(&self, trolley: u32) -> Option<(TillId, &QueueEntry)> {
        self.tills.values().find_map(|t| {
            t.queue
                .iter()
                .find(|e| e.trolley == trolley)
                .map(|e| (t.id, e))
        })
    }

    /// Work ahead at a till \[ms\]: the trolley being served and everyone queued.
    pub fn ahead_ms(&self, till: &Till) -> u64 {
        let serving = till.serving.map_or(0, |s| self.config.work_ms(s.lines));
        till.queue.iter().fold(serving, |acc, e| {
            acc.saturating_add(self.config.work_ms(e.lines))
        })
    }

    /// The estimate for a bill of `lines` at every open till reachable by `drive_ms`
    /// (`None` = unreachable), in till order.
    pub fn estimates(&self, lines: u32, drive_ms: impl Fn(TillId) -> Option<u64>) -> Vec<Estimate> {
        self.tills
            .values()
            .filter(|t| t.open)
            .filter_map(|t| {
                let drive = drive_ms(t.id)?;
                let ahead = self.ahead_ms(t);
                Some(Estimate {
                    till: t.id,
                    drive_ms: drive,
                    ahead_ms: ahead,
                    wait_ms: ahead.saturating_sub(drive),
                    finish_ms: drive.max(ahead).saturating_add(self.config.work_ms(lines)),
                })
            })
            .collect()
    }

    /// The open till with the earliest estimated finish (ties: shorter queue, then lower id).
    pub fn choose(&self, lines: u32, drive_ms: impl Fn(TillId) -> Option<u64>) -> Option<Estimate> {
        self.estimates(lines, drive_ms).into_iter().min_by_key(|e| {
            let queued = self.tills.get(&e.till).map_or(0, |t| t.queue.len());
            (e.finish_ms, queued, e.till)
        })
    }

    /// Checkout: picks the till ([`TillQueues::choose`]) and puts the trolley at the back of
    /// its queue.
    pub fn checkout(
        &mut self,
        trolley: u32,
        lines: u32,
        drive_ms: impl Fn(TillId) -> Option<u64>,
    ) -> Result<Assignment, QueueError> {
        if self.position_of(trolley).is_some() {
            return Err(QueueError::AlreadyQueued(trolley));
        }
        let e = self.choose(lines, drive_ms).ok_or(QueueError::NoOpenTill)?;
        self.assign(trolley, e.till, lines, e.drive_ms)
    }

    /// Puts a trolley at the back of a given open till's queue; `drive_ms` is its drive time
    /// there (for the estimate only).
    pub fn assign(
        &mut self,
        trolley: u32,
        till: TillId,
        lines: u32,
        drive_ms: u64,
    ) -> Result<Assignment, QueueError> {
        if self.position_of(trolley).is_some() {
            return Err(QueueError::AlreadyQueued(trolley));
        }
        let t = self.tills.get(&till).ok_or(QueueError::UnknownTill(till))?;
        if !t.open {
            return Err(QueueError::Closed(till));
        }
        let ahead = self.ahead_ms(t);
        let work = self.config.work_ms(lines);
        let t = self.till_mut(till)?;
        let slot = match t.queue.back() {
            None => Some(0),
            Some(last) => last.slot.map(|s| s + 1),
        }
        .filter(|&s| s < t.slots);
        t.queue.push_back(QueueEntry {
            trolley,
            lines,
            slot,
            in_slot: false,
            joined: false,
        });
        Ok(Assignment {
            till,
            queue_position: t.queue.len() as u32,
            slot,
            estimated_wait_ms: ahead.saturating_sub(drive_ms),
            estimated_finish_ms: drive_ms.max(ahead).saturating_add(work),
        })
    }

    /// The trolley reached its target slot.
    pub fn arrived(&mut self, trolley: u32) -> Result<Arrival, QueueError> {
        for t in self.tills.values_mut() {
            if let Some(e) = t.queue.iter_mut().find(|e| e.trolley == trolley) {
                let slot = e.slot.ok_or(QueueError::NoSlot(trolley))?;
                let joined = !e.joined;
                e.in_slot = true;
                e.joined = true;
                return Ok(Arrival {
                    trolley,
                    till: t.id,
                    slot,
                    joined,
                });
            }
        }
        Err(QueueError::NotQueued(trolley))
    }

    /// Moves every trolley of `till` that can move one slot forward (or into the lane), head
    /// first, and returns the moves for the runtime to drive.
    pub fn advance(&mut self, till: TillId) -> Result<Vec<Move>, QueueError> {
        let t = self.till_mut(till)?;
        let slots = t.slots;
        let mut moves = Vec::new();
        let mut prev: Option<QueueEntry> = None;
        for e in t.queue.iter_mut() {
            // The slot this trolley would move to, if it may move at all.
            let wanted = match (e.slot, e.in_slot) {
                (Some(k), true) if k > 0 => Some(k - 1),
                (None, _) => Some(prev.map_or(Some(0), |p| p.slot.map(|s| s + 1))).flatten(),
                _ => None,
            };
            if let Some(w) = wanted.filter(|&w| w < slots) {
                let free = match prev {
                    None => true,
                    Some(p) => match p.slot {
                        None => false,
                        // Taken by the one ahead, or it is still pulling out of it.
                        Some(ps) => ps < w && !(ps + 1 == w && !p.in_slot && p.joined),
                    },
                };
                if free {
                    e.slot = Some(w);
                    e.in_slot = false;
                    moves.push(Move {
                        trolley: e.trolley,
                        till,
                        slot: w,
                    });
                }
            }
            prev = Some(*e);
        }
        Ok(moves)
    }

    /// Puts `till`'s queue in the order its trolleys stand in the lane. A trolley that has not
    /// been in a slot of this queue yet gives its place to the one right behind it in the FIFO
    /// when that one stands in the next slot and `behind(trolley, slot)` says the first is not
    /// ahead of that slot's place (it is outside the lane, level with the slot, or further
    /// out). A trolley that checked out far away would otherwise keep a slot ahead of trolleys
    /// already standing in the lane, to be reached only by overtaking them inside it (measured:
    /// a 300 s jam in a 30-trolley run). One pass from the front, so a trolley can drop back
    /// several places at once. Returns the new targets of the trolleys that swapped.
    pub fn reorder(
        &mut self,
        till: TillId,
        behind: impl Fn(u32, u32) -> bool,
    ) -> Result<Vec<Move>, QueueError> {
        let t = self.till_mut(till)?;
        let mut moves: Vec<Move> = Vec::new();
        for i in 1..t.queue.len() {
            let (a, b) = (t.queue[i - 1], t.queue[i]);
            let swap = match (a.slot, b.slot) {
                (Some(k), Some(next)) => {
                    next == k + 1 && !a.joined && !a.in_slot && b.in_slot && behind(a.trolley, next)
                }
                _ => false,
            };
            if !swap {
                continue;
            }
            let (k, next) = (a.slot.unwrap_or(0), b.slot.unwrap_or(0));
            t.queue[i - 1] = QueueEntry {
                slot: Some(k),
                in_slot: false,
                ..b
            };
            t.queue[i] = QueueEntry {
                slot: Some(next),
                in_slot: false,
                ..a
            };
            for (trolley, slot) in [(b.trolley, k), (a.trolley, next)] {
                moves.retain(|m| m.trolley != trolley);
                moves.push(Move {
                    trolley,
                    till,
                    slot,
                });
            }
        }
        Ok(moves)
    }

    /// Lets the head into the till if it is in slot 0, the till is open and free, and `clear`
    /// (no other trolley within 2 m of the till: see [`clear_of_others`]). Returns the trolley
    /// let in (trip event `CalledToTill`).
    pub fn try_enter(&mut self, till: TillId, clear: bool) -> Result<Option<u32>, QueueError> {
        let t = self.till_mut(till)?;
        let ready = t.open
            && t.serving.is_none()
            && clear
            && t.queue
                .front()
                .is_some_and(|h| h.slot == Some(0) && h.in_slot);
        if !ready {
            return Ok(None);
        }
        let Some(head) = t.queue.pop_front() else {
            return Ok(None);
        };
        t.serving = Some(Serving {
            trolley: head.trolley,
            lines: head.lines,
        });
        Ok(Some(head.trolley))
    }

    /// The trolley being served has left the till (paid, off to pickup): the till is free.
    pub fn leave(&mut self, till: TillId, trolley: u32) -> Result<(), QueueError> {
        let t = self.till_mut(till)?;
        match t.serving {
            Some(s) if s.trolley == trolley => {
                t.serving = None;
                Ok(())
            }
            _ => Err(QueueError::NotQueued(trolley)),
        }
    }

    /// Takes a trolley out of its queue, never out of a till (its customer cancelled the
    /// checkout, which only works before the till). Everyone behind it keeps its place in the
    /// FIFO, one nearer the head; their slots move up one at a time as [`TillQueues::advance`]
    /// frees them, as after the head enters the till. Returns the till it queued for.
    pub fn withdraw(&mut self, trolley: u32) -> Result<TillId, QueueError> {
        for t in self.tills.values_mut() {
            if let Some(i) = t.queue.iter().position(|e| e.trolley == trolley) {
                t.queue.remove(i);
                return Ok(t.id);
            }
        }
        Err(QueueError::NotQueued(trolley))
    }

    /// Takes a trolley out of whatever queue or till it is in (its bill was reopened).
    /// Returns the till it was at.
    pub fn remove(&mut self, trolley: u32) -> Option<TillId> {
        for t in self.tills.values_mut() {
            if t.serving.is_some_and(|s| s.trolley == trolley) {
                t.serving = None;
                return Some(t.id);
            }
            if let Some(i) = t.queue.iter().position(|e| e.trolley == trolley) {
                t.queue.remove(i);
                return Some(t.id);
            }
        }
        None
    }

    /// Opens a till: new checkouts may choose it. Queues elsewhere stay as they are until
    /// [`TillQueues::rebalance`] moves their backs over.
    pub fn open(&mut self, till: TillId) -> Result<(), QueueError> {
        self.till_mut(till)?.open = true;
        Ok(())
    }

    /// After a till opens (or whenever the runtime likes): moves the last trolley of a queue to
    /// another open till while that saves it at least `min_gain_ms`, one trolley at a time,
    /// best saving first. A trolley's finish where it is: the work ahead of it plus its own;
    /// elsewhere: `max(drive_ms(trolley, till), ahead) + own work`. Only the back of each queue
    /// moves, so nobody is overtaken by a trolley from behind in the same queue.
    pub fn rebalance(
        &mut self,
        drive_ms: impl Fn(u32, TillId) -> Option<u64>,
        min_gain_ms: u64,
    ) -> Vec<Reassignment> {
        let mut out = Vec::new();
        let bound: usize = self.tills.values().map(|t| t.queue.len()).sum();
        for _ in 0..bound {
            let mut best: Option<(u64, TillId, Estimate)> = None;
            for t in self.tills.values() {
                let Some(last) = t.queue.back() else { continue };
                // It is last, so the work ahead of the till includes everyone before it and itself.
                let here = self.ahead_ms(t);
                for e in self.estimates(last.lines, |to| {
                    (to != t.id).then(|| drive_ms(last.trolley, to)).flatten()
                }) {
                    let gain = here.saturating_sub(e.finish_ms);
                    if gain >= min_gain_ms.max(1) && best.is_none_or(|(g, ..)| gain > g) {
                        best = Some((gain, t.id, e));
                    }
                }
            }
            let Some((_, from, e)) = best else { break };
            let Some(last) = self.tills.get_mut(&from).and_then(|t| t.queue.pop_back()) else {
                break;
            };
            match self.assign(last.trolley, e.till, last.lines, e.drive_ms) {
                Ok(to) => out.push(Reassignment {
                    trolley: last.trolley,
                    from,
                    to,
                }),
                Err(_) => {
                    // Cannot happen (the till is open and the trolley was just taken out);
                    // put it back rather than lose it.
                    if let Some(t) = self.tills.get_mut(&from) {
                        t.queue.push_back(last);
                    }
                    break;
                }
            }
        }
        out
    }

    /// Closes a till and sends its queue, in FIFO order, to the other open tills (each to the
    /// earliest finish, `drive_ms(trolley, till)` being its drive time there). The trolley
    /// being served stays and finishes. Refused if the queue has nowhere to go.
    pub fn close(
        &mut self,
        till: TillId,
        drive_ms: impl Fn(u32, TillId) -> Option<u64>,
    ) -> Result<Vec<Reassignment>, QueueError> {
        let t = self.tills.get(&till).ok_or(QueueError::UnknownTill(till))?;
        let others_open = self.tills.values().any(|o| o.open && o.id != till);
        if !t.queue.is_empty() && !others_open {
            return Err(QueueError::LastOpenTill(till));
        }
        let t = self.till_mut(till)?;
        t.open = false;
        let queue = std::mem::take(&mut t.queue);
        let mut out = Vec::with_capacity(queue.len());
        for e in queue {
            let choice = self
                .choose(e.lines, |to| drive_ms(e.trolley, to))
                // Unreachable from everywhere by the route guide: fall back to any open till.
                .or_else(|| self.choose(e.lines, |_| Some(0)));
            let Some(choice) = choice else {
                return Err(QueueError::NoOpenTill); // excluded by the check above
            };
            let to = self.assign(e.trolley, choice.till, e.lines, choice.drive_ms)?;
            out.push(Reassignment {
                trolley: e.trolley,
                from: till,
                to,
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn three(slots: u32) -> TillQueues {
        TillQueues::new(
            QueueConfig::default(),
            (1..=3).map(|id| TillSpec {
                id,
                slots,
                open: true,
            }),
        )
        .unwrap()
    }

    /// Drives every pending move to completion.
    fn settle(q: &mut TillQueues, till: TillId) -> Vec<Arrival> {
        let mut arrivals = Vec::new();
        loop {
            for e in q.till(till).unwrap().queue.clone() {
                if e.slot.is_some() && !e.in_slot {
                    arrivals.push(q.arrived(e.trolley).unwrap());
                }
            }
            if q.advance(till).unwrap().is_empty() {
                let pending = q
                    .till(till)
                    .unwrap()
                    .queue
                    .iter()
                    .any(|e| e.slot.is_some() && !e.in_slot);
                if !pending {
                    return arrivals;
                }
            }
        }
    }

    #[test]
    fn a_queue_waits_for_the_work_left_at_the_till_and_every_bill_ahead() {
        let q = QueueConfig::default(); // 4 s a line, 40 s a payment
        // Serving 10 lines (80 s of work), 30 s of it done; then bills of 5 and 20 lines.
        assert_eq!(
            q.waits_ms(Some((10, 30_000)), &[5, 20, 1]),
            vec![50_000, 50_000 + 60_000, 50_000 + 60_000 + 120_000]
        );
        // Longer at the till than the estimate: nothing left, never less.
        assert_eq!(q.waits_ms(Some((10, 500_000)), &[5]), vec![0]);
        // Nobody served: the head waits for nobody.
        assert_eq!(q.waits_ms(None, &[5, 5]), vec![0, 60_000]);
        assert!(q.waits_ms(None, &[]).is_empty());
    }

    #[test]
    fn checkout_picks_the_earliest_finish() {
        let mut q = three(4);
        let c = q.config;
        // Till 1 is nearest; the first trolley goes there.
        let drive = |t: TillId| Some(u64::from(t) * 10_000);
        let a = q.checkout(1, 30, drive).unwrap();
        assert_eq!((a.till, a.queue_position, a.slot), (1, 1, Some(0)));
        assert_eq!(a.estimated_wait_ms, 0);
        assert_eq!(a.estimated_finish_ms, 10_000 + c.work_ms(30));
        // Till 1 now has 30 lines ahead (160 s); till 2 is 10 s further: the next goes to 2.
        let b = q.checkout(2, 5, drive).unwrap();
        assert_eq!(b.till, 2);
        // A closed till is never chosen; an unreachable one neither.
        let mut q = three(4);
        q.close(2, |_, _| Some(0)).unwrap();
        let e = q.estimates(1, |t| (t != 3).then_some(0));
        assert_eq!(e.iter().map(|e| e.till).collect::<Vec<_>>(), [1]);
        assert_eq!(q.checkout(9, 1, |_| None), Err(QueueError::NoOpenTill));
        assert_eq!(q.checkout(9, 1, |t| Some(u64::from(t))).unwrap().till, 1);
        assert_eq!(
            q.checkout(9, 1, |_| Some(0)),
            Err(QueueError::AlreadyQueued(9))
        );
    }

    #[test]
    fn trolleys_advance_slot_by_slot_and_enter_only_when_clear() {
        let mut q = three(3);
        for n in 1..=5 {
            q.assign(n, 1, 3, 0).unwrap();
        }
        // Slots 0, 1, 2 taken; 4 and 5 wait at the lane entrance.
        let slots: Vec<_> = q.till(1).unwrap().queue.iter().map(|e| e.slot).collect();
        assert_eq!(slots, [Some(0), Some(1), Some(2), None, None]);
        assert_eq!(q.arrived(4), Err(QueueError::NoSlot(4)));
        let arrivals = settle(&mut q, 1);
        assert!(arrivals.iter().all(|a| a.joined));
        // Not clear: nobody enters.
        assert_eq!(q.try_enter(1, false).unwrap(), None);
        assert_eq!(q.try_enter(1, true).unwrap(), Some(1));
        // The till is busy until trolley 1 leaves.
        let moves = q.advance(1).unwrap();
        assert_eq!(
            moves,
            [Move {
                trolley: 2,
                till: 1,
                slot: 0
            }]
        );
        // Trolley 3 must wait until 2 has actually left slot 1.
        assert_eq!(q.advance(1).unwrap(), []);
        let a = q.arrived(2).unwrap();
        assert_eq!((a.slot, a.joined), (0, false));
        assert_eq!(q.advance(1).unwrap()[0].trolley, 3);
        assert_eq!(q.try_enter(1, true).unwrap(), None); // till 1 still serving trolley 1
        q.leave(1, 1).unwrap();
        assert_eq!(q.try_enter(1, true).unwrap(), Some(2));
        assert_eq!(q.position_of(2), Some((1, 0)));
        assert_eq!(q.position_of(3), Some((1, 1)));
        assert_eq!(q.position_of(5), Some((1, 3)));
        settle(&mut q, 1);
        let slots: Vec<_> = q.till(1).unwrap().queue.iter().map(|e| e.slot).collect();
        assert_eq!(slots, [Some(0), Some(1), Some(2)]);
    }

    #[test]
    fn issue_13_a_withdrawn_trolley_lets_everyone_behind_it_move_up() {
        let mut q = three(3);
        for n in 1..=4 {
            q.assign(n, 1, 3, 0).unwrap();
        }
        settle(&mut q, 1);
        // 1, 2, 3 in slots 0, 1, 2; 4 waits for a slot. Trolley 2 cancels its checkout.
        assert_eq!(q.withdraw(2), Ok(1));
        assert_eq!(q.withdraw(2), Err(QueueError::NotQueued(2)));
        assert_eq!(q.position_of(2), None);
        assert_eq!(q.position_of(3), Some((1, 2)));
        assert_eq!(q.position_of(4), Some((1, 3)));
        settle(&mut q, 1);
        let slots: Vec<_> = q
            .till(1)
            .unwrap()
            .queue
            .iter()
            .map(|e| (e.trolley, e.slot, e.in_slot))
            .collect();
        assert_eq!(
            slots,
            [(1, Some(0), true), (3, Some(1), true), (4, Some(2), true)]
        );
        // The trolley at the till cannot withdraw (it is past cancelling), nor one queued
        // nowhere.
        assert_eq!(q.try_enter(1, true).unwrap(), Some(1));
        assert_eq!(q.withdraw(1), Err(QueueError::NotQueued(1)));
        assert_eq!(q.position_of(1), Some((1, 0)));
        assert_eq!(q.withdraw(9), Err(QueueError::NotQueued(9)));
    }

    #[test]
    fn closing_a_till_redistributes_its_queue_in_order() {
        let mut q = three(4);
        for n in 1..=4 {
            q.assign(n, 2, 10, 0).unwrap();
        }
        settle(&mut q, 2);
        q.try_enter(2, true).unwrap();
        q.assign(9, 3, 50, 0).unwrap();
        let r = q.close(2, |_, _| Some(5_000)).unwrap();
        assert_eq!(r.iter().map(|r| r.trolley).collect::<Vec<_>>(), [2, 3, 4]);
        assert!(r.iter().all(|r| r.from == 2 && r.to.till != 2));
        // Till 3 has a 50-line bill ahead: the first two go to till 1.
        assert_eq!(r[0].to.till, 1);
        assert_eq!(q.till(2).unwrap().serving.unwrap().trolley, 1);
        assert!(q.till(2).unwrap().queue.is_empty());
        assert!(!q.till(2).unwrap().open);
        assert!(q.assign(7, 2, 1, 0).is_err());
        // The last open till with a queue cannot close; an empty one can.
        q.close(1, |_, _| Some(0)).unwrap();
        assert_eq!(q.close(3, |_, _| Some(0)), Err(QueueError::LastOpenTill(3)));
        q.open(2).unwrap();
        assert!(q.close(3, |_, _| Some(0)).is_ok());
    }

    #[test]
    fn opening_a_till_takes_over_the_back_of_long_queues() {
        let mut q = TillQueues::new(
            QueueConfig::default(),
            [
                TillSpec {
                    id: 1,
                    slots: 6,
                    open: true,
                },
                TillSpec {
                    id: 2,
                    slots: 6,
                    open: false,
                },
            ],
        )
        .unwrap();
        for n in 1..=6 {
            q.assign(n, 1, 10, 0).unwrap();
        }
        settle(&mut q, 1);
        // Nothing to gain while till 2 is closed.
        assert!(q.rebalance(|_, _| Some(10_000), 1).is_empty());
        q.open(2).unwrap();
        let r = q.rebalance(|_, _| Some(10_000), 30_000);
        // Each bill is 80 s of work. Moves go back-first until the queues are even:
        // 6 behind till 1 becomes 3 + 3.
        assert_eq!(r.iter().map(|r| r.trolley).collect::<Vec<_>>(), [6, 5, 4]);
        assert!(r.iter().all(|r| r.from == 1 && r.to.till == 2));
        let order: Vec<u32> = q.till(2).unwrap().queue.iter().map(|e| e.trolley).collect();
        assert_eq!(order, [6, 5, 4]);
        assert_eq!(q.till(1).unwrap().queue.len(), 3);
        // Balanced now: a second call moves nobody.
        assert!(q.rebalance(|_, _| Some(10_000), 30_000).is_empty());
    }

    #[test]
    fn remove_and_serde() {
        let mut q = three(4);
        q.assign(1, 1, 1, 0).unwrap();
        q.assign(2, 1, 1, 0).unwrap();
        assert_eq!(q.remove(1), Some(1));
        assert_eq!(q.remove(1), None);
        let json = serde_json::to_string(&q).unwrap();
        let back: TillQueues = serde_json::from_str(&json).unwrap();
        assert_eq!(back, q);
        assert!(
            TillQueues::new(
                QueueConfig::default(),
                [TillSpec {
                    id: 1,
                    slots: 1,
                    open: true
                }; 2]
            )
            .is_err()
        );
        assert_eq!(
            TillQueues::new(
                QueueConfig::default(),
                [TillSpec {
                    id: 4,
                    slots: 0,
                    open: true
                }]
            ),
            Err(QueueError::NoSlots(4))
        );
    }

    #[test]
    fn a_trolley_not_yet_in_the_lane_drops_behind_those_standing_in_it() {
        let mut q = three(6);
        // 25 checks out first but is far away; 27 and 29 arrive in slots 1 and 2.
        for n in [25, 27, 29] {
            q.assign(n, 1, 2, 0).unwrap();
        }
        q.arrived(27).unwrap();
        q.arrived(29).unwrap();
        // Nobody moves while the rule says 25 is ahead of them.
        assert!(q.reorder(1, |_, _| false).unwrap().is_empty());
        let moves = q.reorder(1, |n, _| n == 25).unwrap();
        let order: Vec<(u32, Option<u32>, bool)> = q
            .till(1)
            .unwrap()
            .queue
            .iter()
            .map(|e| (e.trolley, e.slot, e.in_slot))
            .collect();
        assert_eq!(
            order,
            vec![
                (27, Some(0), false),
                (29, Some(1), false),
                (25, Some(2), false)
            ]
        );
        let m = |trolley, slot| Move {
            trolley,
            till: 1,
            slot,
        };
        assert_eq!(moves, vec![m(27, 0), m(29, 1), m(25, 2)]);
        // Their next arrivals are one slot forward, and 25's its first.
        assert!(!q.arrived(27).unwrap().joined && !q.arrived(29).unwrap().joined);
        assert!(q.arrived(25).unwrap().joined);
        assert_eq!(q.position_of(25), Some((1, 3)));
    }

    #[test]
    fn reorder_leaves_alone_who_has_queued_or_is_not_yet_standing() {
        let mut q = three(6);
        for n in [1, 2, 3] {
            q.assign(n, 1, 2, 0).unwrap();
        }
        // 2 is still driving to its slot: 1 keeps its place.
        assert!(q.reorder(1, |_, _| true).unwrap().is_empty());
        // 1 has been in its slot (it is moving up): it keeps its place too.
        for n in [1, 2, 3] {
            q.arrived(n).unwrap();
        }
        assert!(q.reorder(1, |_, _| true).unwrap().is_empty());
        // Without slots (the lane is full) nobody swaps either.
        let mut q = three(1);
        for n in [1, 2, 3] {
            q.assign(n, 1, 2, 0).unwrap();
        }
        assert!(q.reorder(1, |_, _| true).unwrap().is_empty());
        assert_eq!(q.reorder(9, |_, _| true), Err(QueueError::UnknownTill(9)));
    }

    /// Queue invariants: targets strictly increase along each FIFO and stay inside the lane,
    /// trolleys without a slot come last, and no trolley is in two places.
    fn check_invariants(q: &TillQueues) -> Result<(), TestCaseError> {
        let mut seen = std::collections::HashSet::new();
        for t in q.tills() {
            if let Some(s) = t.serving {
                prop_assert!(seen.insert(s.trolley));
            }
            let mut last: Option<u32> = None;
            let mut unslotted = false;
            for e in &t.queue {
                prop_assert!(seen.insert(e.trolley));
                match e.slot {
                    Some(s) => {
                        prop_assert!(!unslotted, "slotted after unslotted");
                        prop_assert!(s < t.slots);
                        prop_assert!(last.is_none_or(|l| l < s));
                        last = Some(s);
                    }
                    None => unslotted = true,
                }
            }
        }
        Ok(())
    }

    #[derive(Debug, Clone)]
    enum Op {
        Checkout(u32, u32),
        ArriveAll(TillId),
        Advance(TillId),
        Enter(TillId, bool),
        Leave(TillId),
        Remove(u32),
        Withdraw(u32),
        Open(TillId),
        Close(TillId),
        Reorder(TillId, u32),
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (1u32..25, 0u32..40).prop_map(|(n, l)| Op::Checkout(n, l)),
            3 => (1u32..4).prop_map(Op::ArriveAll),
            3 => (1u32..4).prop_map(Op::Advance),
            2 => (1u32..4, any::<bool>()).prop_map(|(t, c)| Op::Enter(t, c)),
            2 => (1u32..4).prop_map(Op::Leave),
            1 => (1u32..25).prop_map(Op::Remove),
            1 => (1u32..25).prop_map(Op::Withdraw),
            1 => (1u32..4).prop_map(Op::Open),
            1 => (1u32..4).prop_map(Op::Close),
            2 => (1u32..4, 0u32..25).prop_map(|(t, n)| Op::Reorder(t, n)),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]

        /// Random operations keep the invariants, lose no trolley and keep FIFO order; and once
        /// operations stop, advancing, arriving, entering and leaving always empties every queue
        /// (no deadlock).
        #[test]
        fn queues_stay_consistent_and_drain(ops in proptest::collection::vec(op(), 0..120), slots in 1u32..4) {
            let mut q = three(slots);
            let mut present = std::collections::BTreeSet::new();
            for o in ops {
                let before: Vec<Vec<u32>> =
                    q.tills().map(|t| t.queue.iter().map(|e| e.trolley).collect()).collect();
                match o {
                    Op::Checkout(n, l) => { if q.checkout(n, l, |t| Some(u64::from(t) * 1000)).is_ok() { present.insert(n); } }
                    Op::ArriveAll(t) => {
                        for e in q.till(t).unwrap().queue.clone() {
                            if e.slot.is_some() && !e.in_slot { q.arrived(e.trolley).unwrap(); }
                        }
                    }
                    Op::Advance(t) => {
                        q.advance(t).unwrap();
                        let after: Vec<Vec<u32>> =
                            q.tills().map(|t| t.queue.iter().map(|e| e.trolley).collect()).collect();
                        prop_assert_eq!(before, after, "advance keeps FIFO order");
                    }
                    Op::Enter(t, clear) => { q.try_enter(t, clear).unwrap(); }
                    Op::Leave(t) => {
                        if let Some(s) = q.till(t).unwrap().serving {
                            q.leave(t, s.trolley).unwrap();
                            present.remove(&s.trolley);
                        }
                    }
                    Op::Remove(n) => { if q.remove(n).is_some() { present.remove(&n); } }
                    Op::Withdraw(n) => {
                        let serving = q.tills().any(|t| t.serving.is_some_and(|s| s.trolley == n));
                        match q.withdraw(n) {
                            Ok(t) => {
                                present.remove(&n);
                                // The rest of its queue keeps its order; nobody else moves.
                                let mut want = before[t as usize - 1].clone();
                                want.retain(|&m| m != n);
                                let now: Vec<u32> = q.till(t).unwrap().queue.iter().map(|e| e.trolley).collect();
                                prop_assert_eq!(want, now);
                            }
                            Err(_) => prop_assert!(
                                serving || !present.contains(&n),
                                "trolley {} queued but not withdrawn", n
                            ),
                        }
                    }
                    Op::Open(t) => {
                        q.open(t).unwrap();
                        q.rebalance(|n, to| Some(u64::from(n * to) * 500), 1);
                    }
                    Op::Close(t) => { let _ = q.close(t, |n, to| Some(u64::from(n + to) * 100)); }
                    // Trolleys numbered above `far` are "behind".
                    Op::Reorder(t, far) => {
                        let mut was: Vec<u32> = before[t as usize - 1].clone();
                        q.reorder(t, |n, _| n > far).unwrap();
                        let mut now: Vec<u32> = q.till(t).unwrap().queue.iter().map(|e| e.trolley).collect();
                        was.sort_unstable();
                        now.sort_unstable();
                        prop_assert_eq!(was, now, "reorder keeps the same trolleys");
                    }
                }
                check_invariants(&q)?;
                for &n in &present { prop_assert!(q.position_of(n).is_some(), "lost trolley {}", n); }
            }
            // Drain: with everything clear, all queued trolleys get through a till.
            for t in 1..=3 { q.open(t).unwrap(); }
            for _ in 0..2_000 {
                for t in 1..=3 {
                    for e in q.till(t).unwrap().queue.clone() {
                        if e.slot.is_some() && !e.in_slot { q.arrived(e.trolley).unwrap(); }
                    }
                    q.advance(t).unwrap();
                    if let Some(s) = q.till(t).unwrap().serving { q.leave(t, s.trolley).unwrap(); }
                    q.try_enter(t, true).unwrap();
                }
                if q.tills().all(|t| t.queue.is_empty()) { break; }
            }
            prop_assert!(q.tills().all(|t| t.queue.is_empty()), "deadlock: {:?}", q);
        }

        /// The contract with the runtime: translating every queue result into its trip event
        /// (checkout → `Checkout`, arrival → `JoinedQueue`/`Advanced`, entry → `CalledToTill`,
        /// close/rebalance → `Reassigned`, removal → `Reopened`, withdrawal → `CheckoutCancelled`) is always a legal trip step, and
        /// every trolley that checks out ends `released`.
        #[test]
        fn queue_results_are_legal_trip_steps(
            ops in proptest::collection::vec((0u8..8, 1u32..9, 1u32..4), 0..150),
            slots in 1u32..4,
        ) {
            use crate::domain::trip::{Trip, TripEvent as T, TripPhase};
            let mut q = three(slots);
            let mut trips: std::collections::BTreeMap<u32, Trip> = Default::default();
            let step = |trips: &mut std::collections::BTreeMap<u32, Trip>, n: u32, e: T| {
                trips.entry(n).or_insert_with(|| Trip::new(n)).apply(&e)
            };
            // Serve whoever is at a till: at_till, paid, off to pickup, released.
            let serve = |q: &mut TillQueues, trips: &mut std::collections::BTreeMap<u32, Trip>, t: TillId|
                -> Result<(), TestCaseError> {
                if let Some(s) = q.till(t).unwrap().serving {
                    for e in [T::ArrivedAtTill, T::Paid] {
                        prop_assert!(step(trips, s.trolley, e).is_ok());
                    }
                    q.leave(t, s.trolley).unwrap();
                    for e in [T::LeftForPickup, T::ArrivedAtPickup, T::Released] {
                        prop_assert!(step(trips, s.trolley, e).is_ok());
                    }
                }
                Ok(())
            };
            for (kind, n, t) in ops {
                match kind {
                    0 => {
                        let shopping = trips.get(&n).is_none_or(|tr| tr.phase == TripPhase::Shopping);
                        if shopping && let Ok(a) = q.checkout(n, n * 3, |t| Some(u64::from(t) * 7_000)) {
                            let ev = T::Checkout { till: a.till };
                            prop_assert!(step(&mut trips, n, ev).is_ok(), "{:?}", ev);
                        }
                    }
                    1 => {
                        for e in q.till(t).unwrap().queue.clone() {
                            if e.slot.is_some() && !e.in_slot {
                                let a = q.arrived(e.trolley).unwrap();
                                let ev = if a.joined { T::JoinedQueue { slot: a.slot } } else { T::Advanced { slot: a.slot } };
                                prop_assert!(step(&mut trips, a.trolley, ev).is_ok(), "{:?}", ev);
                            }
                        }
                    }
                    2 => { q.advance(t).unwrap(); }
                    3 => {
                        if let Some(n) = q.try_enter(t, true).unwrap() {
                            prop_assert!(step(&mut trips, n, T::CalledToTill).is_ok());
                        }
                    }
                    4 => serve(&mut q, &mut trips, t)?,
                    5 if t == 1 => {
                        // Its customer cancels trolley n's checkout (only before the till).
                        let cancellable = trips.get(&n).is_some_and(|tr|
                            matches!(tr.phase, TripPhase::ToQueue | TripPhase::Queued));
                        if cancellable {
                            prop_assert!(q.withdraw(n).is_ok());
                            prop_assert!(step(&mut trips, n, T::CheckoutCancelled).is_ok());
                        }
                    }
                    5 => {
                        // A cashier reopens trolley n's bill (only before it reaches the till).
                        let before_till = trips.get(&n).is_some_and(|tr|
                            matches!(tr.phase, TripPhase::ToQueue | TripPhase::Queued | TripPhase::ToTill));
                        if before_till {
                            prop_assert!(q.remove(n).is_some());
                            prop_assert!(step(&mut trips, n, T::Reopened).is_ok());
                        }
                    }
                    // Some trolleys are behind in the lane: swaps give only new targets, and
                    // the arrivals after them must still be legal trip steps.
                    6 => { q.reorder(t, |m, _| m % 3 == n % 3).unwrap(); }
                    _ => {
                        let moved = if n % 2 == 0 {
                            q.close(t, |n, to| Some(u64::from(n + to) * 1_000)).unwrap_or_default()
                        } else {
                            q.open(t).unwrap();
                            q.rebalance(|n, to| Some(u64::from(n + to) * 1_000), 1)
                        };
                        for r in moved {
                            let ev = T::Reassigned { till: r.to.till };
                            prop_assert!(step(&mut trips, r.trolley, ev).is_ok(), "{:?}", ev);
                        }
                    }
                }
            }
            // Let everything run out.
            for t in 1..=3 { q.open(t).unwrap(); }
            for _ in 0..1_000 {
                for t in 1..=3 {
                    for e in q.till(t).unwrap().queue.clone() {
                        if e.slot.is_some() && !e.in_slot {
                            let a = q.arrived(e.trolley).unwrap();
                            let ev = if a.joined { T::JoinedQueue { slot: a.slot } } else { T::Advanced { slot: a.slot } };
                            prop_assert!(step(&mut trips, a.trolley, ev).is_ok());
                        }
                    }
                    q.advance(t).unwrap();
                    serve(&mut q, &mut trips, t)?;
                    if let Some(n) = q.try_enter(t, true).unwrap() {
                        prop_assert!(step(&mut trips, n, T::CalledToTill).is_ok());
                    }
                }
            }
            for t in 1..=3 { serve(&mut q, &mut trips, t)?; }
            for (n, tr) in &trips {
                prop_assert!(matches!(tr.phase, TripPhase::Released | TripPhase::Shopping),
                    "trolley {} stuck {:?}", n, tr);
            }
        }
    }
}
