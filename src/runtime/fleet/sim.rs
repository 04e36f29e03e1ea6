//! The living demo: simulated shoppers, a simulated cashier and customers who collect their
//! trolleys. Shoppers walk the aisles as people in every planner's world, push a trolley from
//! shelf to shelf (the server drives it), scan real catalogue products, press checkout and
//! collect their trolley at the pickup bay through [`ShopPort`] — the service implements it with
//! the same code path as the REST scanner and the trolley's `collected` button. The cashier takes
//! payment through [`CashierPort`].
//!
//! Simulated time runs `FleetConfig::sim_speed` times faster: every delay here is simulated and
//! is slept for `1 / sim_speed` of it.

use std::collections::BTreeSet;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use nalgebra::{Point2, Vector2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use tokio::time::{MissedTickBehavior, interval, sleep};

use super::config::SimConfig;
use super::error::FleetError;
use super::walkers::{Body, Overtaking, Walk};
use super::{DriveMode, Fleet, PersonReport};
use crate::domain::till_queue::TillId;
use crate::domain::trip::TripPhase;
use crate::geometry::Real;

/// Why a simulated action failed (logged; the shopper tries again later).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("simulation: {0}")]
pub struct SimError(pub String);

impl From<FleetError> for SimError {
    fn from(e: FleetError) -> Self {
        SimError(e.to_string())
    }
}

/// The scanner gun's side of the service, for simulated shoppers.
pub trait ShopPort: Send + Sync + 'static {
    /// Codes of catalogue products a shopper may scan.
    fn catalogue(&self) -> impl Future<Output = Vec<String>> + Send;
    /// Scans one product into trolley `trolley`'s bill.
    fn scan(&self, trolley: u32, code: &str) -> impl Future<Output = Result<(), SimError>> + Send;
    /// Presses checkout: the service freezes the bill and calls `Fleet::checkout`.
    fn checkout(&self, trolley: u32) -> impl Future<Output = Result<(), SimError>> + Send;
    /// The customer collects the trolley at the pickup bay: the service calls `Fleet::taken`
    /// (the trolley then drives itself back to the trolley bay).
    fn collect(&self, trolley: u32) -> impl Future<Output = Result<(), SimError>> + Send;
}

/// The cashier's side of the service, for the simulated cashier.
pub trait CashierPort: Send + Sync + 'static {
    /// Takes payment for the trolley at `till`: the service records it and calls `Fleet::paid`.
    fn take_payment(
        &self,
        till: TillId,
        trolley: u32,
    ) -> impl Future<Output = Result<(), SimError>> + Send;
}

/// A [`ShopPort`] without a service: counts scans and checks out with that many lines.
#[derive(Debug, Clone)]
pub struct DirectShop {
    fleet: Fleet,
    lines: Arc<std::sync::Mutex<std::collections::BTreeMap<u32, u32>>>,
}

impl DirectShop {
    /// Over `fleet`.
    pub fn new(fleet: Fleet) -> Self {
        Self {
            fleet,
            lines: Arc::default(),
        }
    }
}

impl ShopPort for DirectShop {
    async fn catalogue(&self) -> Vec<String> {
        (1..=50).map(|i| format!("sim-{i:03}")).collect()
    }
    async fn scan(&self, trolley: u32, _code: &str) -> Result<(), SimError> {
        let mut m = self.lines.lock().unwrap_or_else(|p| p.into_inner());
        *m.entry(trolley).or_default() += 1;
        Ok(())
    }
    async fn checkout(&self, trolley: u32) -> Result<(), SimError> {
        let lines = {
            let mut m = self.lines.lock().unwrap_or_else(|p| p.into_inner());
            m.remove(&trolley).unwrap_or(0)
        };
        self.fleet.checkout(trolley, lines).await?;
        Ok(())
    }
    async fn collect(&self, trolley: u32) -> Result<(), SimError> {
        self.fleet.taken(trolley).await?;
        Ok(())
    }
}

/// A [`CashierPort`] without a service: marks the bill paid in the fleet.
#[derive(Debug, Clone)]
pub struct DirectCashier(pub Fleet);

impl CashierPort for DirectCashier {
    async fn take_payment(&self, _till: TillId, trolley: u32) -> Result<(), SimError> {
        self.0.paid(trolley).await?;
        Ok(())
    }
}

/// Starts the simulation on the fleet's task tracker: `cfg.shoppers` shoppers (trolleys in
/// number order, one each), the cashier when `cfg.cashier`, pickups when `cfg.pickup`.
pub fn spawn<S: ShopPort, C: CashierPort>(fleet: &Fleet, cfg: SimConfig, shop: S, cashier: C) {
    let shop = Arc::new(shop);
    let cfg = Arc::new(cfg);
    let tasks = fleet.inner.tasks.clone();
    let token = fleet.inner.shutdown.clone();
    let trolleys = fleet.trolleys();
    for i in 0..cfg.shoppers {
        let Some(&n) = trolleys.get(i) else {
            tracing::warn!(
                shoppers = cfg.shoppers,
                trolleys = trolleys.len(),
                "more shoppers than trolleys"
            );
            break;
        };
        let (fleet, shop, cfg, token) = (fleet.clone(), shop.clone(), cfg.clone(), token.clone());
        tasks.spawn(async move {
            tokio::select! {
                _ = token.cancelled() => {}
                _ = shopper(fleet, shop, cfg, i, n) => {}
            }
        });
    }
    if cfg.cashier {
        let (fleet, token) = (fleet.clone(), token.clone());
        tasks.spawn(async move {
            tokio::select! {
                _ = token.cancelled() => {}
                _ = run_cashier(fleet, cashier) => {}
            }
        });
    }
    if cfg.pickup {
        let (fleet, cfg) = (fleet.clone(), cfg.clone());
        tasks.spawn(async move {
            tokio::select! {
                _ = token.cancelled() => {}
                _ = run_pickup(fleet, cfg, shop) => {}
            }
        });
    }
}

/// Sleeps `ms` of simulated time.
async fn sim_sleep(fleet: &Fleet, ms: u64) {
    sleep(Duration::from_millis(fleet.config().wall_ms(ms).max(1))).await;
}

/// Polls the tills; takes payment once the cashier's work for the bill is done.
async fn run_cashier<C: CashierPort>(fleet: Fleet, port: C) {
    let port = Arc::new(port);
    let mut busy: BTreeSet<u32> = BTreeSet::new();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<u32>();
    loop {
        while let Ok(n) = rx.try_recv() {
            busy.remove(&n);
        }
        let Ok(snap) = fleet.snapshot().await else {
            return;
        };
        for t in &snap.trolleys {
            let (Some(TripPhase::AtTill), Some(till)) = (t.phase.phase, t.phase.till) else {
                continue;
            };
            if !busy.insert(t.number) {
                continue;
            }
            let work = fleet.config().queue.work_ms(t.lines);
            let (fleet, port, tx, n) = (fleet.clone(), port.clone(), tx.clone(), t.number);
            tokio::spawn(async move {
                sim_sleep(&fleet, work).await;
                if let Err(e) = port.take_payment(till, n).await {
                    tracing::warn!(trolley.id = n, error = %e, "simulated payment failed");
                }
                let _ = tx.send(n);
            });
        }
        sim_sleep(&fleet, 1_000).await;
    }
}

/// Polls the trolleys; a customer collects a ready trolley after the pickup delay.
async fn run_pickup<S: ShopPort>(fleet: Fleet, cfg: Arc<SimConfig>, shop: Arc<S>) {
    let mut busy: BTreeSet<u32> = BTreeSet::new();
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<u32>();
    loop {
        while let Ok(n) = rx.try_recv() {
            busy.remove(&n);
        }
        let Ok(snap) = fleet.snapshot().await else {
            return;
        };
        for t in &snap.trolleys {
            if t.phase.phase != Some(TripPhase::ReadyForPickup) || !busy.insert(t.number) {
                continue;
            }
            let (fleet, tx, n, wait) = (fleet.clone(), tx.clone(), t.number, cfg.pickup_delay_ms);
            let shop = shop.clone();
            tokio::spawn(async move {
                sim_sleep(&fleet, wait).await;
                if let Err(e) = shop.collect(n).await {
                    tracing::warn!(trolley.id = n, error = %e, "simulated pickup failed");
                }
                let _ = tx.send(n);
            });
        }
        sim_sleep(&fleet, 1_000).await;
    }
}

/// One shopper, forever: take the trolley, visit a few shelves (walking, the trolley driven
/// there), scan, check out, wait until the trolley is collected, pause (the trolley drives back
/// to the bay meanwhile, and is taken from wherever it is for the next trip).
async fn shopper<S: ShopPort>(fleet: Fleet, shop: Arc<S>, cfg: Arc<SimConfig>, i: usize, n: u32) {
    let mut rng = StdRng::seed_from_u64(cfg.seed.wrapping_add(i as u64 * 7919));
    let source = (1u64 << 40) | i as u64;
    let speed = walk_speed(&cfg, &mut rng);
    let codes = shop.catalogue().await;
    if codes.is_empty() {
        tracing::warn!("empty catalogue: shopper {i} stays home");
        return;
    }
    let mut me = enter_floor(&fleet, &cfg, &mut rng);
    loop {
        if fleet.start_shopping(n).await.is_err() {
            sim_sleep(&fleet, 5_000).await;
            continue;
        }
        let items = rng.random_range(cfg.items.0..=cfg.items.1.max(cfg.items.0));
        let stops = cfg.stops.max(1);
        let mut scanned = 0;
        for s in 0..stops {
            let map = fleet.map();
            let shelf = map.aisles[rng.random_range(0..map.aisles.len())];
            if let Err(e) = fleet.drive_to(n, [shelf.x, shelf.y]).await {
                tracing::debug!(error = %e, "shopper cannot push the trolley");
            }
            // Walk near the shelf the trolley is going to (a little along the aisle).
            let near = map
                .aisles
                .iter()
                .copied()
                .filter(|p| (p - shelf).norm() > 1.0 && (p - shelf).norm() < 4.0)
                .min_by(|a, b| (a - me).norm().total_cmp(&(b - me).norm()))
                .unwrap_or(shelf);
            me = walk(&fleet, &cfg, source, speed, me, near).await;
            // Standing at the shelf while scanning.
            let standing = PersonReport {
                x: me.x,
                y: me.y,
                vx: 0.0,
                vy: 0.0,
                radius_m: cfg.person_radius_m,
                ttl_ms: fleet.config().wall_ms(600_000),
            };
            fleet.report_people(source, &[standing], true);
            wait_arrived(&fleet, n, 120_000).await;
            let here = (items * (s + 1)) / stops;
            while scanned < here {
                let code = &codes[rng.random_range(0..codes.len())];
                if let Err(e) = shop.scan(n, code).await {
                    tracing::warn!(trolley.id = n, error = %e, "simulated scan failed");
                }
                scanned += 1;
                sim_sleep(&fleet, 2_000).await;
            }
        }
        if let Err(e) = shop.checkout(n).await {
            tracing::warn!(trolley.id = n, error = %e, "simulated checkout failed");
            sim_sleep(&fleet, 10_000).await;
            continue;
        }
        // The customer sits down: gone from the floor until the trip is over (the trolley
        // collected: released, on its way back to the bay or parked).
        fleet.report_people(source, &[], true);
        let Ok(feed) = fleet.feed(n) else { return };
        let mut status = feed.status;
        while status
            .borrow_and_update()
            .phase
            .is_some_and(|p| !p.is_over())
        {
            if status.changed().await.is_err() {
                return;
            }
        }
        sim_sleep(&fleet, cfg.pause_ms).await;
        // The next trip starts where the customer comes in again, not where the last one was
        // left: a trolley may be driving over that spot by now.
        me = enter_floor(&fleet, &cfg, &mut rng);
    }
}

/// Room a shopper entering the floor leaves to every trolley, beyond both footprints: a
/// trolley driving at them stops well within it [m].
const ENTRY_ROOM_M: Real = 1.5;

/// An aisle point for a shopper to enter the floor at, clear of every trolley by
/// [`ENTRY_ROOM_M`] (the best of 100 draws when the floor is crowded).
fn enter_floor(fleet: &Fleet, cfg: &SimConfig, rng: &mut impl Rng) -> Point2<Real> {
    let m = fleet.map();
    let keep = cfg.person_radius_m + m.world.radius_m() + ENTRY_ROOM_M;
    let taken = fleet.positions();
    let room = |p: Point2<Real>| {
        taken
            .iter()
            .map(|(_, q)| (Point2::new(q[0], q[1]) - p).norm())
            .fold(Real::INFINITY, Real::min)
    };
    let mut best = m.aisles[rng.random_range(0..m.aisles.len())];
    for _ in 0..100 {
        if room(best) > keep {
            break;
        }
        let p = m.aisles[rng.random_range(0..m.aisles.len())];
        if room(p) > room(best) {
            best = p;
        }
    }
    best
}

/// A shopper's walking speed [m/s]: its own, drawn from `walk_speed_mps ..=
/// walk_speed_max_mps`; with no range, `walk_speed_mps`, drawing nothing (the seeded choices
/// after it stay as they were before shoppers had speeds of their own).
fn walk_speed(cfg: &SimConfig, rng: &mut impl Rng) -> Real {
    let (slow, fast) = (cfg.walk_speed_mps, cfg.walk_speed_max_mps);
    if fast > slow {
        rng.random_range(slow..=fast)
    } else {
        slow
    }
}

/// Waits (simulated `limit_ms` at most) until trolley `n` is at its goal.
async fn wait_arrived(fleet: &Fleet, n: u32, limit_ms: u64) {
    let tick = fleet.config().tick_ms.max(1);
    let mut waited = 0;
    while waited < fleet.config().wall_ms(limit_ms) {
        if matches!(
            fleet.drive_mode(n),
            Some(DriveMode::Arrived | DriveMode::Idle)
        ) {
            return;
        }
        sleep(Duration::from_millis(tick)).await;
        waited += tick;
    }
}

/// Walks a shopper (reported as `source`) from `from` to `to` along the route guide at
/// `speed_mps`, reporting it as a person every tick with its true velocity (the planners
/// predict it from that). It never waits for a moving trolley (their planners keep the margin
/// and give way); a standing one, or one ahead it catches up with, it walks round at
/// `cfg.comfort_m` (see [`walkers`]), or, with no room on either side, waits for, giving up the
/// walk after 20 s (simulated). Returns where the walk ended. With `cfg.walk_round_trolleys` off, the old rule instead: it stops for any
/// trolley about to be touched.
///
/// [`walkers`]: super::walkers
pub async fn walk(
    fleet: &Fleet,
    cfg: &SimConfig,
    source: u64,
    speed_mps: Real,
    from: Point2<Real>,
    to: Point2<Real>,
) -> Point2<Real> {
    if !cfg.walk_round_trolleys {
        return walk_minding_trolleys(fleet, cfg, source, speed_mps, from, to).await;
    }
    let map = fleet.map();
    // Shoppers keep out of the queue lanes, as trolleys passing by do.
    let (floor, route) = match map.through.route().route(&map.through, from, to) {
        Some(r) => (&map.through, r),
        None => (
            &map.world,
            map.world
                .route()
                .route(&map.world, from, to)
                .unwrap_or_default(),
        ),
    };
    let body = Body {
        person_radius_m: cfg.person_radius_m,
        trolley_radius_m: map.world.radius_m(),
        comfort_m: cfg.comfort_m,
    };
    let mut walk = Walk::new(from, route, speed_mps, body);
    let fc = fleet.config().clone();
    let dt = fc.dt_s();
    // Standing trolleys farther than this are not in this tick's way yet [m].
    let range = body.keep_m() + speed_mps * dt + STANDING_RANGE_M;
    let mut tick = interval(Duration::from_millis(fc.tick_ms.max(1)));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let (mut standing, mut overtaking) = (Vec::new(), Overtaking::default());
    while !walk.done() {
        tick.tick().await;
        standing.clear();
        let here = walk.here();
        for e in fleet.board() {
            if (e.pos - here).norm() > range {
                overtaking.forget(e.trolley);
                continue;
            }
            // Where the board has it, and its last pose when that is elsewhere.
            let trail = e.trail.filter(|t| (t - e.pos).norm() > 1e-3);
            let seen = [e.pos, trail.unwrap_or(e.pos)];
            let seen = &seen[..1 + usize::from(trail.is_some())];
            overtaking.walk_round(&mut standing, &walk, e.trolley, seen, e.vel);
        }
        let s = walk.step(floor, &standing, dt);
        fleet.report_people(
            source,
            &[PersonReport {
                x: s.at.x,
                y: s.at.y,
                vx: s.velocity.x,
                vy: s.velocity.y,
                radius_m: cfg.person_radius_m,
                ttl_ms: cfg.person_ttl_ms,
            }],
            true,
        );
        // No room round a trolley for long (one filling an aisle): give up this walk.
        if walk.waited_s() > GIVE_UP_S {
            break;
        }
    }
    walk.here()
}

/// The rule before issue 11, kept switchable while the trolleys learn to keep their margin
/// from people who walk on: walks from `from` to `to` along the route guide at `speed_mps`,
/// reporting the shopper as a person every tick; stops while a trolley, moving or not, is
/// about to be touched, and gives the walk up after 20 s so blocked. Returns where it ended.
async fn walk_minding_trolleys(
    fleet: &Fleet,
    cfg: &SimConfig,
    source: u64,
    speed_mps: Real,
    from: Point2<Real>,
    to: Point2<Real>,
) -> Point2<Real> {
    let map = fleet.map();
    let route = map
        .through
        .route()
        .route(&map.through, from, to)
        .or_else(|| map.world.route().route(&map.world, from, to))
        .unwrap_or_default();
    let fc = fleet.config().clone();
    let dt = fc.dt_s();
    let mut tick = interval(Duration::from_millis(fc.tick_ms.max(1)));
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut here = from;
    let mut stuck = 0u32;
    // Far enough that no planner sees it walking into its trolley within its 1 s horizon.
    let keep = cfg.person_radius_m + map.world.radius_m() + 1.3;
    for wp in route {
        while (wp - here).norm() > 1e-3 {
            tick.tick().await;
            let d = wp - here;
            let step = d.norm().min(speed_mps * dt);
            let next = here + d.normalize() * step;
            let blocked = fleet.positions().iter().any(|(_, p)| {
                let p = Point2::new(p[0], p[1]);
                (p - next).norm() < keep && (p - next).norm() <= (p - here).norm() + 1e-4
            });
            let vel = if blocked {
                stuck += 1;
                Vector2::zeros()
            } else {
                stuck = 0;
                here = next;
                d.normalize() * speed_mps
            };
            fleet.report_people(
                source,
                &[PersonReport {
                    x: here.x,
                    y: here.y,
                    vx: vel.x,
                    vy: vel.y,
                    radius_m: cfg.person_radius_m,
                    ttl_ms: cfg.person_ttl_ms,
                }],
                true,
            );
            if f64::from(stuck) * f64::from(dt) > f64::from(GIVE_UP_S) {
                return here;
            }
        }
    }
    here
}

/// A walker looks for standing trolleys this far beyond the comfort distance and its stride
/// [m]: a way is checked again every tick, so one farther ahead is met in time.
const STANDING_RANGE_M: Real = 6.0;
/// A walker blocked this long gives up its walk [s, simulated].
const GIVE_UP_S: Real = 20.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_shopper_draws_its_own_speed_from_the_range() {
        let cfg = SimConfig {
            walk_speed_mps: 0.8,
            walk_speed_max_mps: 1.5,
            ..SimConfig::default()
        };
        let speeds: Vec<Real> = (0..50)
            .map(|i| walk_speed(&cfg, &mut StdRng::seed_from_u64(cfg.seed + i * 7919)))
            .collect();
        assert!(speeds.iter().all(|v| (0.8..=1.5).contains(v)), "{speeds:?}");
        let lo = speeds.iter().copied().fold(Real::INFINITY, Real::min);
        let hi = speeds.iter().copied().fold(0.0, Real::max);
        assert!(lo < 0.95 && hi > 1.35, "spread over the range: {lo}..{hi}");
        // Seeded: the same shopper walks at the same speed in every run.
        let again = walk_speed(&cfg, &mut StdRng::seed_from_u64(cfg.seed));
        assert_eq!(again, speeds[0]);
    }

    #[test]
    fn without_a_range_every_shopper_walks_at_the_one_speed_and_draws_nothing() {
        let cfg = SimConfig::default();
        assert_eq!(cfg.walk_speed_max_mps, cfg.walk_speed_mps);
        let mut rng = StdRng::seed_from_u64(7);
        assert_eq!(walk_speed(&cfg, &mut rng), 1.0);
        let next: u64 = rng.random();
        assert_eq!(next, StdRng::seed_from_u64(7).random::<u64>());
    }
}
