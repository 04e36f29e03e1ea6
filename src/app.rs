//! Application: bind, migrate, seed, spawn tasks, router; shutdown in a fixed order.
//!
//! Shutdown order: signal → cancel the token → axum drains in-flight HTTP → the bill writer
//! commits what is queued and stops → close the task tracker → wait for the tasks (bounded by the grace period) → close the database.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;

use anyhow::Context as _;
use tokio::net::TcpListener;
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

use crate::config::Config;
use crate::db::{Db, PoolSettings};
use crate::runtime::audit::Audits;
use crate::runtime::bills::Bills;
use crate::runtime::catalogue::Catalogue;
use crate::runtime::devices::Devices;
use crate::runtime::events::EventHub;
use crate::runtime::limits::RateLimiter;
use crate::runtime::live::Live;
use crate::runtime::map::StoreMapHandle;
use crate::runtime::seed;
use crate::runtime::sessions::Sessions;
use crate::runtime::shop::{ServiceCashier, ServiceShop, Shop};
use crate::runtime::simulations::Simulations;
use crate::state::AppState;
use crate::telemetry::{self, Metrics};

/// A built server, bound and migrated, not yet serving.
pub struct Application {
    listener: TcpListener,
    state: AppState,
    addr: SocketAddr,
}

impl Application {
    /// Binds, connects and migrates the database, seeds the demo store when asked, loads the
    /// caches and starts the background tasks.
    pub async fn build(config: Config) -> anyhow::Result<Self> {
        let listener = TcpListener::bind(config.bind)
            .await
            .with_context(|| format!("binding {}", config.bind))?;
        let addr = listener.local_addr()?;
        std::fs::create_dir_all(&config.data_dir)
            .with_context(|| format!("creating {}", config.data_dir.display()))?;
        let db = Db::connect(
            &config.database_url,
            PoolSettings {
                max_connections: config.db_max_connections,
                acquire_timeout: config.db_acquire_timeout,
            },
        )
        .await
        .context("connecting to the database")?;
        tracing::info!(db.backend = ?db.backend(), "database ready and migrated");
        let devices = Devices::load(&db).await.context("loading devices")?;
        let catalogue = Catalogue::load(&db, config.label_layouts.clone())
            .await
            .context("loading the catalogue")?;
        let sessions = Sessions::load(&db, config.trust.sessions())
            .await
            .context("loading the login sessions")?;
        let base_url = base_url(&config, addr);
        let creds_path = config.credentials_path();
        if config.demo && seed::is_empty(&db).await? {
            let mut creds = seed::seed_store(&db, &devices, &base_url).await?;
            creds.cashier_login = Some(seed::seed_cashier_login(&db, &sessions).await?);
            let n = seed::seed_catalogue(&db, &catalogue, config.demo_products).await?;
            seed::write_credentials(&creds_path, &creds)?;
            tracing::info!(path = %creds_path.display(), products = n, "seeded the demo store");
        } else if config.demo {
            seed::refresh_base_url(&creds_path, &base_url)?;
        }
        tracing::info!(products = catalogue.len(), "catalogue loaded");
        let map = StoreMapHandle::load(&db, config.demo, config.fleet.clone())
            .await
            .with_context(|| match config.trolley_settings() {
                set if set.is_empty() => "loading the store map".to_owned(),
                set => format!("loading the store map with {}", set.join(" ")),
            })?;
        let metrics = Metrics::default();
        let tasks = TaskTracker::new();
        let events = EventHub::new(config.event_capacity);
        let bills = Bills::start(
            db.clone(),
            config.currency,
            config.scan_queue,
            config.scan_batch_max,
            metrics.scans.clone(),
            events.clone(),
            &tasks,
        )
        .await
        .context("loading the open bills")?;
        let shutdown = CancellationToken::new();
        let live = Live::start(
            config.fleet.clone(),
            map.clone(),
            devices.clone(),
            db.clone(),
            bills.clone(),
            events.clone(),
            config.pose_save,
            crate::runtime::alerts::StayLimits {
                bill_long: config.bill_long,
                pickup_long: config.pickup_long,
                abandoned: config.abandoned,
            },
            shutdown.clone(),
            tasks.clone(),
        )
        .await
        .context("starting the living store")?;
        let rate = RateLimiter::new(
            config.trust.device_rate_per_s,
            config.trust.device_rate_per_s.saturating_mul(2),
        );
        let audits = Audits::start(
            config.audit_rules.clone(),
            &events,
            shutdown.clone(),
            &tasks,
        );
        let shop = Shop::new(
            db.clone(),
            devices.clone(),
            catalogue.clone(),
            bills.clone(),
            live.clone(),
            audits.clone(),
        );
        let state = AppState {
            audits,
            config: Arc::new(config),
            db,
            devices,
            catalogue,
            bills,
            events,
            map,
            live,
            simulations: Simulations::per_core(),
            metrics,
            shutdown,
            tasks,
            rate,
            sessions,
            shop,
        };
        // The living demo: simulated shoppers and cashier over the service's own code paths.
        if let Some(fleet) = state.live.get() {
            let sim = state.config.sim.clone();
            if sim.shoppers > 0 || sim.cashier {
                tracing::info!(
                    shoppers = sim.shoppers,
                    cashier = sim.cashier,
                    "the living demo starts"
                );
                crate::runtime::fleet::sim::spawn(
                    fleet,
                    sim,
                    ServiceShop::new(state.shop.clone()),
                    ServiceCashier::new(state.shop.clone()),
                );
            }
        }
        Ok(Self {
            listener,
            state,
            addr,
        })
    }

    /// The address actually bound (port 0 resolved).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The shared state (tests reach the database through it).
    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// The URL to open in a browser.
    pub fn base_url(&self) -> String {
        base_url(&self.state.config, self.addr)
    }

    /// Serves until `signal` resolves, then shuts down in order.
    pub async fn run_until(
        self,
        signal: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let state = self.state;
        let token = state.shutdown.clone();
        tokio::spawn({
            let t = token.clone();
            async move {
                signal.await;
                tracing::info!("shutdown: signal received, draining requests");
                t.cancel();
            }
        });
        let router = crate::http::router(state.clone());
        // Not axum::serve: it cannot set a header read timeout (see http::serve). The peer
        // address goes into every request, for the per-address login limit.
        crate::http::serve::serve(
            self.listener,
            router,
            state.config.trust.header_read_timeout,
            token.clone(),
        )
        .await;
        token.cancel();
        tracing::info!("shutdown: HTTP drained, flushing the bill writer");
        state.bills.close().await;
        tracing::info!("shutdown: waiting for tasks");
        state.tasks.close();
        if tokio::time::timeout(state.config.shutdown_grace, state.tasks.wait())
            .await
            .is_err()
        {
            tracing::warn!(
                remaining = state.tasks.len(),
                "shutdown: grace period over; abandoning tasks"
            );
        }
        state.db.close().await;
        tracing::info!("shutdown: database closed, bye");
        Ok(())
    }
}

fn base_url(config: &Config, addr: SocketAddr) -> String {
    if let Some(url) = &config.public_url {
        return url.trim_end_matches('/').to_owned();
    }
    let host = if addr.ip().is_unspecified() {
        "127.0.0.1".to_owned()
    } else if addr.is_ipv6() {
        format!("[{}]", addr.ip())
    } else {
        addr.ip().to_string()
    };
    format!("http://{host}:{}", addr.port())
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}

/// Runs `tillway serve` with the configuration from the environment until SIGINT/SIGTERM.
pub fn serve_from_env() -> anyhow::Result<()> {
    telemetry::init();
    let config = Config::from_env()?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let demo = config.demo;
        let creds = config.credentials_path();
        let app = Application::build(config).await?;
        println!("tillway is serving the store at {}", app.base_url());
        if demo {
            println!("demo credentials: {}", creds.display());
        }
        app.run_until(shutdown_signal()).await
    })
}

/// Runs `tillway import FILE`: parses the CSV and writes every product in one transaction.
pub fn import_from_env(file: &std::path::Path) -> anyhow::Result<()> {
    telemetry::init();
    let config = Config::from_env()?;
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let products = match crate::domain::import::parse_products(&text) {
        Ok(p) => p,
        Err(rows) => {
            for r in &rows {
                eprintln!("{}:{}: {}", file.display(), r.line, r.reason);
            }
            anyhow::bail!("{} bad row(s); nothing was imported", rows.len());
        }
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        std::fs::create_dir_all(&config.data_dir)?;
        let db = Db::connect(
            &config.database_url,
            PoolSettings {
                max_connections: 2,
                acquire_timeout: config.db_acquire_timeout,
            },
        )
        .await
        .context("connecting to the database")?;
        crate::db::products::upsert_all(&db, &products, crate::db::now_ms()).await?;
        db.close().await;
        println!("imported {} products", products.len());
        Ok(())
    })
}
