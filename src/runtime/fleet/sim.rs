//! The living demo: simulated shoppers, a simulated cashier and customers who collect their
//! trolleys. Shoppers walk the aisles as people in every planner's world, push a trolley from
//! shelf to shelf (the server drives it), scan real catalogue products and press checkout through
//! [`ShopPort`] — the service implements it with the same code path as the REST scanner. The
//! cashier takes payment through [`CashierPort`].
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
use super::{DriveMode, Fleet, FleetError, PersonReport};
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
                _ = run_pickup(fleet, cfg) => {}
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
async fn run_pickup(fleet: Fleet, cfg: Arc<SimConfig>) {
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
            tokio::spawn(async move {
                sim_sleep(&fleet, wait).await;
                if let Err(e) = fleet.taken(n).await {
                    tracing::warn!(trolley.id = n, error = %e, "simulated pickup failed");
                }
                let _ = tx.send(n);
            });
        }
        sim_sleep(&fleet, 1_000).await;
    }
}

/// One shopper, forever: take the trolley, visit a few shelves (walking, the trolley driven
/// there), scan, check out, wait until the trolley is released, pause.
async fn shopper<S: ShopPort>(fleet: Fleet, shop: Arc<S>, cfg: Arc<SimConfig>, i: usize, n: u32) {
    let mut rng = StdRng::seed_from_u64(cfg.seed.wrapping_add(i as u64 * 7919));
    let source = (1u64 << 40) | i as u64;
    let codes = shop.catalogue().await;
    if codes.is_empty() {
        tracing::warn!("empty catalogue: shopper {i} stays home");
        return;
    }
    // Enter the floor at an aisle point clear of every trolley.
    let mut me = {
        let m = fleet.map();
        let keep = cfg.person_radius_m + m.world.radius_m() + 0.5;
        let taken = fleet.positions();
        let mut p = m.aisles[rng.random_range(0..m.aisles.len())];
        for _ in 0..100 {
            if taken
                .iter()
                .all(|(_, q)| (Point2::new(q[0], q[1]) - p).norm() > keep)
            {
                break;
            }
            p = m.aisles[rng.random_range(0..m.aisles.len())];
        }
        p
    };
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
            me = walk(&fleet, &cfg, source, me, near).await;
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
        // The customer sits down: gone from the floor until the trolley is ready.
        fleet.report_people(source, &[], true);
        let Ok(feed) = fleet.feed(n) else { return };
        let mut status = feed.status;
        while status.borrow_and_update().phase.is_some() {
            if status.changed().await.is_err() {
                return;
            }
        }
        sim_sleep(&fleet, cfg.pause_ms).await;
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

/// Walks from `from` to `to` along the route guide at walking speed, reporting the shopper as a
/// person every tick; stops while a trolley is about to be touched (people mind trolleys too).
/// Returns where the walk ended.
async fn walk(
    fleet: &Fleet,
    cfg: &SimConfig,
    source: u64,
    from: Point2<Real>,
    to: Point2<Real>,
) -> Point2<Real> {
    let map = fleet.map();
    // Shoppers keep out of the queue lanes, as trolleys passing by do.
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
            let step = d.norm().min(cfg.walk_speed_mps * dt);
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
                d.normalize() * cfg.walk_speed_mps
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
            // Blocked for long (a parked trolley in the way): give up this walk.
            if f64::from(stuck) * f64::from(dt) > 20.0 {
                return here;
            }
        }
    }
    here
}
