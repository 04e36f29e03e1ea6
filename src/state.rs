//! [`AppState`]: what every handler can reach. Cloned per request, so every field is a cheap
//! handle (an `Arc` inside); mutable state hides behind those handles, never a bare `Mutex`.

use std::sync::Arc;

use axum::extract::FromRef;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::config::Config;
use crate::db::Db;
use crate::runtime::audit::Audits;
use crate::runtime::bills::Bills;
use crate::runtime::catalogue::Catalogue;
use crate::runtime::devices::Devices;
use crate::runtime::devices::Principal;
use crate::runtime::events::EventHub;
use crate::runtime::limits::RateLimiter;
use crate::runtime::live::Live;
use crate::runtime::map::StoreMapHandle;
use crate::runtime::sessions::Sessions;
use crate::runtime::shop::Shop;
use crate::runtime::simulations::Simulations;
use crate::telemetry::Metrics;

/// The shared state of the server.
#[derive(Clone)]
pub struct AppState {
    /// The settings, immutable after start.
    pub config: Arc<Config>,
    /// The database.
    pub db: Db,
    /// Token cache and known trolleys.
    pub devices: Devices,
    /// The product cache and label layouts.
    pub catalogue: Catalogue,
    /// The bill writer (group commit of scans, voids, checkouts).
    pub bills: Bills,
    /// Committed changes, for the live screens.
    pub events: EventHub,
    /// The current store map; planning tasks subscribe to its new versions.
    pub map: StoreMapHandle,
    /// The living store: trips, till queues and one planning task per trolley.
    pub live: Live,
    /// The planner as a service, bounded in concurrency.
    pub simulations: Simulations,
    /// The till audit's rules and unknown-scan counts.
    pub audits: Audits,
    /// Prometheus counters.
    pub metrics: Metrics,
    /// Cancelled when shutdown begins; long-lived tasks watch it.
    pub shutdown: CancellationToken,
    /// Every background task, so shutdown can wait for them.
    pub tasks: TaskTracker,
    /// Cashier accounts and login sessions.
    pub sessions: Sessions,
    /// Requests a second per caller (device, or cashier account logged in).
    pub rate: RateLimiter<(bool, i64)>,
    /// Scans, checkouts and payments, over the handles above.
    pub shop: Shop,
}

impl AppState {
    /// A token cancelled when the credential behind `p` stops working: its device token is
    /// revoked or rotated, or its session logs out or expires. Already cancelled when it has
    /// stopped. Long-lived connections (WebSockets) select on it and close.
    pub fn auth_guard(&self, p: &Principal) -> CancellationToken {
        match p.session {
            Some(id) => self.sessions.guard(id),
            None => self.devices.guard(p.device_id),
        }
    }
}

/// `FromRef<AppState>` for every handle a handler may extract on its own (`State<Bills>`,
/// `State<Db>`, …; axum allows several `State` extractors in one handler), so each handler
/// names only what it uses.
macro_rules! handles {
    ($($field:ident: $handle:ty),* $(,)?) => {
        $(
            impl FromRef<AppState> for $handle {
                fn from_ref(s: &AppState) -> $handle {
                    s.$field.clone()
                }
            }
        )*
    };
}

handles!(
    config: Arc<Config>,
    db: Db,
    devices: Devices,
    catalogue: Catalogue,
    bills: Bills,
    map: StoreMapHandle,
    live: Live,
    simulations: Simulations,
    audits: Audits,
    metrics: Metrics,
    sessions: Sessions,
    shop: Shop,
);
