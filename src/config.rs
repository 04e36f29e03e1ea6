//! Every setting of `tillway serve`, read from the environment with defaults and validated.
//!
//! Owns the names (`TILLWAY_*`, `DATABASE_URL`), their defaults and their parsing; nothing else
//! reads the environment. Test through [`Config::from_lookup`]: never `std::env::set_var`.

use std::fmt;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;
use std::time::Duration;

use crate::domain::gtin::LabelLayouts;
use crate::domain::money::Currency;
use crate::domain::till_queue::QueueConfig;
use crate::geometry::store_map::{MapError, TrolleyProfile};
use crate::runtime::fleet::config::TrolleyOverride;
use crate::runtime::fleet::{FleetConfig, SimConfig};
use crate::runtime::receipts::StoreConfig;
use crate::runtime::sessions::SessionConfig;

/// A setting that is present but malformed.
#[derive(Debug, thiserror::Error)]
#[error("setting {key}={value:?} is invalid: {reason}")]
pub struct ConfigError {
    /// The environment variable.
    pub key: &'static str,
    /// What it held (never a secret: `DATABASE_URL` is not parsed here).
    pub value: String,
    /// Why it was refused.
    pub reason: String,
}

/// The server's settings. Deliberately not `Debug`: `database_url` may carry a password.
#[derive(Clone)]
pub struct Config {
    /// `TILLWAY_BIND`: address to listen on (default `127.0.0.1:8080`; port 0 picks one).
    pub bind: SocketAddr,
    /// `TILLWAY_DATA_DIR`: where `tillway.db` and `demo-credentials.json` live (default `.`).
    pub data_dir: PathBuf,
    /// `DATABASE_URL`: `sqlite://…` or `postgres://…` (default SQLite `tillway.db` in the data dir).
    pub database_url: String,
    /// `TILLWAY_DEMO`: seed the demo store into an empty database (default `1`).
    pub demo: bool,
    /// `TILLWAY_PUBLIC_URL`: base URL written into the credentials file and printed at start
    /// (default `http://` + the bound address).
    pub public_url: Option<String>,
    /// `TILLWAY_DB_MAX_CONNECTIONS`: connection pool size (default 8).
    pub db_max_connections: u32,
    /// `TILLWAY_DB_ACQUIRE_TIMEOUT_MS`: wait for a pooled connection before 503 (default 5000).
    pub db_acquire_timeout: Duration,
    /// `TILLWAY_BODY_LIMIT_BYTES`: request body limit of every route but the import (default 64 KiB).
    pub body_limit_bytes: usize,
    /// `TILLWAY_IMPORT_LIMIT_BYTES`: body limit of `POST /api/v1/products/import` (default 32 MiB,
    /// room for 100,000 rows).
    pub import_limit_bytes: usize,
    /// `TILLWAY_REQUEST_TIMEOUT_MS`: a request taking longer is answered 503 (default 30000).
    pub request_timeout: Duration,
    /// `TILLWAY_SHUTDOWN_GRACE_MS`: how long shutdown waits for background tasks (default 10000).
    pub shutdown_grace: Duration,
    /// `TILLWAY_SCAN_QUEUE`: capacity of the bill writer's command queue (default 4096).
    pub scan_queue: usize,
    /// `TILLWAY_SCAN_BATCH_MAX`: most commands written in one commit (default 512).
    pub scan_batch_max: usize,
    /// `TILLWAY_EVENT_CAPACITY`: events kept per live-screen subscriber before it lags
    /// (default 256).
    pub event_capacity: usize,
    /// The living store: tick, simulated time, cashier timing, stale poses (`TILLWAY_TICK_MS`,
    /// `TILLWAY_SIM_SPEED`, `TILLWAY_MS_PER_LINE`, `TILLWAY_MS_PER_PAYMENT`,
    /// `TILLWAY_POSE_STALE_MS`), the overrides of the map's trolley profile
    /// (`TILLWAY_TROLLEY_*`, see [`TROLLEY_SETTINGS`]); everything else at
    /// [`FleetConfig::default`].
    pub fleet: FleetConfig,
    /// `TILLWAY_CURRENCY`: the store's ISO 4217 currency code (default `EUR`).
    pub currency: Currency,
    /// `TILLWAY_DEMO_PRODUCTS`: size of the demo catalogue (default 0 = the built-in one;
    /// a larger number adds synthetic products, e.g. 100000 for the benchmarks).
    pub demo_products: usize,
    /// `TILLWAY_LABEL_LAYOUTS`: the in-store label layouts as a JSON array (see
    /// `domain::gtin::LabelLayout`), or `none`; default: prefixes 02 and 20–24 as documented
    /// in `domain::gtin::LabelLayouts`.
    pub label_layouts: LabelLayouts,
    /// Logins, origins and abuse limits (see [`TrustConfig`]).
    pub trust: TrustConfig,
    /// The WebSockets' limits and keepalive (`TILLWAY_WS_MAX_MESSAGE_BYTES`,
    /// `TILLWAY_WS_MESSAGES_PER_S`, `TILLWAY_WS_PING_MS`).
    pub ws: WsConfig,
    /// `TILLWAY_AUDIT_RULES`: the till audit's rules as JSON (see `domain::audit`; missing
    /// fields take their defaults).
    pub audit_rules: crate::domain::audit::AuditRules,
    // --- The living store's demo and persistence (engineer "live").
    /// The simulated shoppers and cashier: `TILLWAY_SIM_SHOPPERS` (default 6 with the demo, 0
    /// without), `TILLWAY_SIM_CASHIER` (default on with the demo).
    pub sim: SimConfig,
    /// `TILLWAY_POSE_SAVE_MS`: how often moved trolleys' poses are saved for a restart
    /// (default 1000).
    pub pose_save: Duration,
    /// A trolley at its till longer than this raises a `bill_long` alert
    /// (`TILLWAY_BILL_LONG_MS`, wall time).
    pub bill_long: Duration,
    /// What the receipt says about the store, and its time zone (`TILLWAY_STORE_*`).
    pub store: StoreConfig,
    /// A trolley waiting at the pickup bay longer than this raises a `pickup_long` alert
    /// (`TILLWAY_PICKUP_LONG_MS`, wall time).
    pub pickup_long: Duration,
    /// A trolley whose open bill has had no scan for this long raises an `abandoned` alert
    /// (`TILLWAY_ABANDONED_MS`, wall time).
    pub abandoned: Duration,
}

/// Logins, origins and abuse limits.
#[derive(Debug, Clone)]
pub struct TrustConfig {
    /// `TILLWAY_SESSION_TTL_MS`: how long a cashier login lasts (default 12 h).
    pub session_ttl: Duration,
    /// `TILLWAY_LOGIN_MAX_FAILURES_PER_ACCOUNT`: failed logins on one account per window
    /// before 429 (default 5).
    pub login_failures_per_account: u32,
    /// `TILLWAY_LOGIN_MAX_FAILURES_PER_ADDRESS`: failed logins from one client address per
    /// window before 429 (default 20).
    pub login_failures_per_address: u32,
    /// `TILLWAY_LOGIN_WINDOW_MS`: the window of those counts (default 300000 = 5 min).
    pub login_window: Duration,
    /// `TILLWAY_ALLOWED_ORIGINS`: comma list of origins besides the server's own whose
    /// WebSocket upgrades and cookie-authenticated writes are accepted (default none).
    pub allowed_origins: Vec<String>,
    /// `TILLWAY_CORS_ORIGINS`: comma list of origins answered with CORS headers (default
    /// none: no CORS headers at all).
    pub cors_origins: Vec<String>,
    /// `TILLWAY_DEVICE_RATE_PER_S`: requests a second per caller, burst twice that
    /// (default 500).
    pub device_rate_per_s: u32,
    /// `TILLWAY_MAX_IN_FLIGHT`: requests handled at once; more are refused with 503 at once
    /// (default 1024).
    pub max_in_flight: usize,
    /// `TILLWAY_HEADER_READ_TIMEOUT_MS`: a connection whose request headers are not all in
    /// within this is closed (slowloris; also the keep-alive idle limit) (default 30000).
    pub header_read_timeout: Duration,
}

impl TrustConfig {
    /// The settings of the login sessions (`runtime::sessions`).
    pub fn sessions(&self) -> SessionConfig {
        SessionConfig {
            ttl: self.session_ttl,
            failures_per_account: self.login_failures_per_account,
            failures_per_address: self.login_failures_per_address,
            window: self.login_window,
        }
    }
}

/// Limits and keepalive of every WebSocket (trolley, dashboard, display).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WsConfig {
    /// Largest message a client may send; a larger one closes the socket with 1009 [bytes].
    pub max_message_bytes: usize,
    /// Messages a client may send per second (bursts of twice as many); more close the
    /// socket with 1008 [1/s].
    pub messages_per_s: u32,
    /// The server pings this often and drops a client silent for two intervals [ms].
    pub ping_ms: u64,
}

impl Default for WsConfig {
    fn default() -> Self {
        Self {
            max_message_bytes: 16 * 1024,
            messages_per_s: 50,
            ping_ms: 10_000,
        }
    }
}

impl Config {
    /// Reads the settings from the process environment.
    pub fn from_env() -> Result<Self, ConfigError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// Reads the settings through `get` (the environment, or a test's map).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, ConfigError> {
        let data_dir = PathBuf::from(
            get("TILLWAY_DATA_DIR")
                .filter(|s| !s.is_empty())
                .unwrap_or_else(|| ".".into()),
        );
        let database_url = match get("DATABASE_URL").filter(|s| !s.is_empty()) {
            Some(url) => url,
            None => format!(
                "sqlite://{}?mode=rwc",
                data_dir.join("tillway.db").to_string_lossy()
            ),
        };
        let currency = match get("TILLWAY_CURRENCY").filter(|s| !s.trim().is_empty()) {
            None => Currency::EUR,
            Some(code) => Currency::from_code(code.trim()).map_err(|e| ConfigError {
                key: "TILLWAY_CURRENCY",
                reason: e.to_string(),
                value: code,
            })?,
        };
        let label_layouts = match get("TILLWAY_LABEL_LAYOUTS").as_deref().map(str::trim) {
            None | Some("") => LabelLayouts::default(),
            Some("none") => LabelLayouts::none(),
            Some(json) => serde_json::from_str(json).map_err(|e| ConfigError {
                key: "TILLWAY_LABEL_LAYOUTS",
                value: json.to_owned(),
                reason: e.to_string(),
            })?,
        };
        let audit_rules = match get("TILLWAY_AUDIT_RULES").as_deref().map(str::trim) {
            None | Some("") => crate::domain::audit::AuditRules::default(),
            Some(json) => {
                crate::domain::audit::AuditRules::from_json(json).map_err(|e| ConfigError {
                    key: "TILLWAY_AUDIT_RULES",
                    value: json.to_owned(),
                    reason: e.to_string(),
                })?
            }
        };
        let cfg = Self {
            bind: parse(
                &get,
                "TILLWAY_BIND",
                SocketAddr::from(([127, 0, 0, 1], 8080)),
            )?,
            data_dir,
            database_url,
            demo: parse_bool(&get, "TILLWAY_DEMO", true)?,
            public_url: get("TILLWAY_PUBLIC_URL").filter(|s| !s.is_empty()),
            db_max_connections: parse(&get, "TILLWAY_DB_MAX_CONNECTIONS", 8)?,
            db_acquire_timeout: Duration::from_millis(parse(
                &get,
                "TILLWAY_DB_ACQUIRE_TIMEOUT_MS",
                5_000,
            )?),
            body_limit_bytes: parse(&get, "TILLWAY_BODY_LIMIT_BYTES", 64 * 1024)?,
            import_limit_bytes: parse(&get, "TILLWAY_IMPORT_LIMIT_BYTES", 32 * 1024 * 1024)?,
            request_timeout: Duration::from_millis(parse(
                &get,
                "TILLWAY_REQUEST_TIMEOUT_MS",
                30_000,
            )?),
            shutdown_grace: Duration::from_millis(parse(
                &get,
                "TILLWAY_SHUTDOWN_GRACE_MS",
                10_000,
            )?),
            scan_queue: parse(&get, "TILLWAY_SCAN_QUEUE", 4096)?,
            scan_batch_max: parse(&get, "TILLWAY_SCAN_BATCH_MAX", 512)?,
            event_capacity: parse(&get, "TILLWAY_EVENT_CAPACITY", 256)?,
            fleet: fleet_config(&get)?,
            currency,
            demo_products: parse(&get, "TILLWAY_DEMO_PRODUCTS", 0)?,
            label_layouts,
            trust: trust_config(&get)?,
            ws: WsConfig {
                max_message_bytes: parse(
                    &get,
                    "TILLWAY_WS_MAX_MESSAGE_BYTES",
                    WsConfig::default().max_message_bytes,
                )?,
                messages_per_s: parse(
                    &get,
                    "TILLWAY_WS_MESSAGES_PER_S",
                    WsConfig::default().messages_per_s,
                )?,
                ping_ms: parse(&get, "TILLWAY_WS_PING_MS", WsConfig::default().ping_ms)?,
            },
            audit_rules,
            sim: sim_config(&get)?,
            pose_save: Duration::from_millis(parse(&get, "TILLWAY_POSE_SAVE_MS", 1_000)?),
            bill_long: Duration::from_millis(parse(&get, "TILLWAY_BILL_LONG_MS", 300_000)?),
            store: store_config(&get)?,
            pickup_long: Duration::from_millis(parse(&get, "TILLWAY_PICKUP_LONG_MS", 600_000)?),
            abandoned: Duration::from_millis(parse(&get, "TILLWAY_ABANDONED_MS", 1_800_000)?),
        };
        positive("TILLWAY_WS_MAX_MESSAGE_BYTES", cfg.ws.max_message_bytes)?;
        positive("TILLWAY_WS_MESSAGES_PER_S", cfg.ws.messages_per_s as usize)?;
        positive("TILLWAY_WS_PING_MS", cfg.ws.ping_ms as usize)?;
        positive(
            "TILLWAY_DB_MAX_CONNECTIONS",
            cfg.db_max_connections as usize,
        )?;
        positive("TILLWAY_SCAN_QUEUE", cfg.scan_queue)?;
        positive("TILLWAY_SCAN_BATCH_MAX", cfg.scan_batch_max)?;
        positive("TILLWAY_EVENT_CAPACITY", cfg.event_capacity)?;
        positive("TILLWAY_BODY_LIMIT_BYTES", cfg.body_limit_bytes)?;
        positive("TILLWAY_IMPORT_LIMIT_BYTES", cfg.import_limit_bytes)?;
        positive("TILLWAY_POSE_SAVE_MS", cfg.pose_save.as_millis() as usize)?;
        positive("TILLWAY_BILL_LONG_MS", cfg.bill_long.as_millis() as usize)?;
        positive(
            "TILLWAY_PICKUP_LONG_MS",
            cfg.pickup_long.as_millis() as usize,
        )?;
        positive("TILLWAY_ABANDONED_MS", cfg.abandoned.as_millis() as usize)?;
        Ok(cfg)
    }

    /// Path of the demo credentials file.
    pub fn credentials_path(&self) -> PathBuf {
        self.data_dir.join("demo-credentials.json")
    }

    /// The trolley profile's overrides that are set, as `KEY=value`, in [`TROLLEY_SETTINGS`]
    /// order (for a message about a map they make unworkable).
    pub fn trolley_settings(&self) -> Vec<String> {
        let t = &self.fleet.trolley;
        let values: [Option<String>; 9] = [
            t.radius_m.map(|v| v.to_string()),
            t.max_speed_mps.map(|v| v.to_string()),
            t.accel_mps2.map(|v| v.to_string()),
            t.brake_mps2.map(|v| v.to_string()),
            t.pose_latency_ms.map(|v| v.to_string()),
            t.pose_sigma_m.map(|v| v.to_string()),
            t.shelf_margin_m.map(|v| v.to_string()),
            t.trolley_margin_m.map(|v| v.to_string()),
            t.person_margin_m.map(|v| v.to_string()),
        ];
        TROLLEY_SETTINGS
            .iter()
            .zip(values)
            .filter_map(|((key, _), v)| v.map(|v| format!("{key}={v}")))
            .collect()
    }

    /// Whether the database is SQLite (by URL scheme).
    pub fn is_sqlite(&self) -> bool {
        self.database_url.starts_with("sqlite:")
    }
}

impl fmt::Debug for Config {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // The URL may carry a password: show only its scheme.
        let scheme = self.database_url.split(':').next().unwrap_or("");
        f.debug_struct("Config")
            .field("bind", &self.bind)
            .field("data_dir", &self.data_dir)
            .field("database", &scheme)
            .field("demo", &self.demo)
            .finish_non_exhaustive()
    }
}

fn parse<T: FromStr>(
    get: &impl Fn(&str) -> Option<String>,
    key: &'static str,
    default: T,
) -> Result<T, ConfigError>
where
    T::Err: fmt::Display,
{
    match get(key).filter(|s| !s.trim().is_empty()) {
        None => Ok(default),
        Some(value) => value.trim().parse().map_err(|e: T::Err| ConfigError {
            key,
            reason: e.to_string(),
            value,
        }),
    }
}

/// `parse` for a setting without a default: `None` when absent or empty.
fn parse_opt<T: FromStr>(
    get: &impl Fn(&str) -> Option<String>,
    key: &'static str,
) -> Result<Option<T>, ConfigError>
where
    T::Err: fmt::Display,
{
    match get(key).filter(|s| !s.trim().is_empty()) {
        None => Ok(None),
        Some(value) => value
            .trim()
            .parse()
            .map(Some)
            .map_err(|e: T::Err| ConfigError {
                key,
                reason: e.to_string(),
                value,
            }),
    }
}

fn parse_bool(
    get: &impl Fn(&str) -> Option<String>,
    key: &'static str,
    default: bool,
) -> Result<bool, ConfigError> {
    match get(key).as_deref().map(str::trim) {
        None | Some("") => Ok(default),
        Some("1" | "true" | "yes" | "on") => Ok(true),
        Some("0" | "false" | "no" | "off") => Ok(false),
        Some(other) => Err(ConfigError {
            key,
            value: other.into(),
            reason: "expected 1/0, true/false, yes/no or on/off".into(),
        }),
    }
}

fn positive(key: &'static str, n: usize) -> Result<(), ConfigError> {
    if n == 0 {
        return Err(ConfigError {
            key,
            value: "0".into(),
            reason: "must be at least 1".into(),
        });
    }
    Ok(())
}

fn sim_config(get: &impl Fn(&str) -> Option<String>) -> Result<SimConfig, ConfigError> {
    let demo = parse_bool(get, "TILLWAY_DEMO", true)?;
    Ok(SimConfig {
        shoppers: parse(get, "TILLWAY_SIM_SHOPPERS", if demo { 6 } else { 0 })?,
        cashier: parse_bool(get, "TILLWAY_SIM_CASHIER", demo)?,
        ..SimConfig::default()
    })
}

fn fleet_config(get: &impl Fn(&str) -> Option<String>) -> Result<FleetConfig, ConfigError> {
    let d = FleetConfig::default();
    let cfg = FleetConfig {
        tick_ms: parse(get, "TILLWAY_TICK_MS", d.tick_ms)?,
        sim_speed: parse(get, "TILLWAY_SIM_SPEED", d.sim_speed)?,
        pose_stale_ms: parse(get, "TILLWAY_POSE_STALE_MS", d.pose_stale_ms)?,
        queue: QueueConfig {
            ms_per_line: parse(get, "TILLWAY_MS_PER_LINE", d.queue.ms_per_line)?,
            ms_per_payment: parse(get, "TILLWAY_MS_PER_PAYMENT", d.queue.ms_per_payment)?,
            ..d.queue
        },
        trolley: trolley_override(get)?,
        ..d
    };
    positive("TILLWAY_TICK_MS", cfg.tick_ms as usize)?;
    positive("TILLWAY_POSE_STALE_MS", cfg.pose_stale_ms as usize)?;
    if !(cfg.sim_speed.is_finite() && (0.01..=1000.0).contains(&cfg.sim_speed)) {
        return Err(ConfigError {
            key: "TILLWAY_SIM_SPEED",
            value: cfg.sim_speed.to_string(),
            reason: "must be a number from 0.01 to 1000".into(),
        });
    }
    Ok(cfg)
}

/// The settings that override the map's trolley profile, and the profile field each sets
/// (`TILLWAY_TROLLEY_` and the field's JSON name in capitals).
pub const TROLLEY_SETTINGS: [(&str, &str); 9] = [
    ("TILLWAY_TROLLEY_RADIUS_M", "trolley.radius_m"),
    ("TILLWAY_TROLLEY_MAX_SPEED_MPS", "trolley.max_speed_mps"),
    ("TILLWAY_TROLLEY_ACCEL_MPS2", "trolley.accel_mps2"),
    ("TILLWAY_TROLLEY_BRAKE_MPS2", "trolley.brake_mps2"),
    ("TILLWAY_TROLLEY_POSE_LATENCY_MS", "trolley.pose_latency_ms"),
    ("TILLWAY_TROLLEY_POSE_SIGMA_M", "trolley.pose_sigma_m"),
    ("TILLWAY_TROLLEY_SHELF_MARGIN_M", "trolley.shelf_margin_m"),
    (
        "TILLWAY_TROLLEY_TROLLEY_MARGIN_M",
        "trolley.trolley_margin_m",
    ),
    ("TILLWAY_TROLLEY_PERSON_MARGIN_M", "trolley.person_margin_m"),
];

/// The overrides of the map's trolley profile. Each value must lie within the profile's own
/// bounds ([`TrolleyProfile::validate`]: checked over the default profile, whose every field is
/// valid, so a refusal is always the override's). Whether the store's floor leaves room for
/// them is checked with the map, at start and on every new map.
fn trolley_override(get: &impl Fn(&str) -> Option<String>) -> Result<TrolleyOverride, ConfigError> {
    let [
        radius,
        speed,
        accel,
        brake,
        latency,
        sigma,
        shelf,
        trolley,
        person,
    ] = TROLLEY_SETTINGS.map(|(key, _)| key);
    let o = TrolleyOverride {
        radius_m: parse_opt(get, radius)?,
        max_speed_mps: parse_opt(get, speed)?,
        accel_mps2: parse_opt(get, accel)?,
        brake_mps2: parse_opt(get, brake)?,
        pose_latency_ms: parse_opt(get, latency)?,
        pose_sigma_m: parse_opt(get, sigma)?,
        shelf_margin_m: parse_opt(get, shelf)?,
        trolley_margin_m: parse_opt(get, trolley)?,
        person_margin_m: parse_opt(get, person)?,
    };
    match o.apply(TrolleyProfile::default()).validate() {
        Ok(()) => Ok(o),
        Err(MapError::Profile { field, reason }) => {
            let key = TROLLEY_SETTINGS
                .iter()
                .find(|(_, f)| *f == field)
                .map_or("TILLWAY_TROLLEY_*", |(key, _)| key);
            Err(ConfigError {
                key,
                value: get(key).unwrap_or_default().trim().to_owned(),
                reason: format!("{field}: {reason}"),
            })
        }
        Err(e) => Err(ConfigError {
            key: "TILLWAY_TROLLEY_*",
            value: String::new(),
            reason: e.to_string(),
        }),
    }
}

fn trust_config(get: &impl Fn(&str) -> Option<String>) -> Result<TrustConfig, ConfigError> {
    let origins = |key: &str| -> Vec<String> {
        get(key)
            .unwrap_or_default()
            .split(',')
            .map(|o| o.trim().trim_end_matches('/').to_ascii_lowercase())
            .filter(|o| !o.is_empty())
            .collect()
    };
    let cfg = TrustConfig {
        session_ttl: Duration::from_millis(parse(get, "TILLWAY_SESSION_TTL_MS", 43_200_000)?),
        login_failures_per_account: parse(get, "TILLWAY_LOGIN_MAX_FAILURES_PER_ACCOUNT", 5)?,
        login_failures_per_address: parse(get, "TILLWAY_LOGIN_MAX_FAILURES_PER_ADDRESS", 20)?,
        login_window: Duration::from_millis(parse(get, "TILLWAY_LOGIN_WINDOW_MS", 300_000)?),
        allowed_origins: origins("TILLWAY_ALLOWED_ORIGINS"),
        cors_origins: origins("TILLWAY_CORS_ORIGINS"),
        device_rate_per_s: parse(get, "TILLWAY_DEVICE_RATE_PER_S", 500)?,
        max_in_flight: parse(get, "TILLWAY_MAX_IN_FLIGHT", 1024)?,
        header_read_timeout: Duration::from_millis(parse(
            get,
            "TILLWAY_HEADER_READ_TIMEOUT_MS",
            30_000,
        )?),
    };
    positive(
        "TILLWAY_HEADER_READ_TIMEOUT_MS",
        cfg.header_read_timeout.as_millis() as usize,
    )?;
    positive(
        "TILLWAY_SESSION_TTL_MS",
        cfg.session_ttl.as_millis() as usize,
    )?;
    positive(
        "TILLWAY_LOGIN_MAX_FAILURES_PER_ACCOUNT",
        cfg.login_failures_per_account as usize,
    )?;
    positive(
        "TILLWAY_LOGIN_MAX_FAILURES_PER_ADDRESS",
        cfg.login_failures_per_address as usize,
    )?;
    positive(
        "TILLWAY_LOGIN_WINDOW_MS",
        cfg.login_window.as_millis() as usize,
    )?;
    positive("TILLWAY_DEVICE_RATE_PER_S", cfg.device_rate_per_s as usize)?;
    positive("TILLWAY_MAX_IN_FLIGHT", cfg.max_in_flight)?;
    for o in cfg.allowed_origins.iter().chain(&cfg.cors_origins) {
        if !(o.starts_with("http://") || o.starts_with("https://")) {
            return Err(ConfigError {
                key: "TILLWAY_ALLOWED_ORIGINS / TILLWAY_CORS_ORIGINS",
                value: o.clone(),
                reason: "an origin is scheme://host[:port]".into(),
            });
        }
    }
    Ok(cfg)
}

/// `TILLWAY_STORE_*`: empty or unset takes the demo store's; a time zone name the bundled
/// database does not know is an error at start.
fn store_config(get: &impl Fn(&str) -> Option<String>) -> Result<StoreConfig, ConfigError> {
    let text = |key: &str, default: &str| {
        get(key)
            .map(|s| s.trim().to_owned())
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| default.to_owned())
    };
    let zone = text("TILLWAY_STORE_TIME_ZONE", "Europe/Berlin");
    let time_zone = jiff::tz::TimeZone::get(&zone).map_err(|e| ConfigError {
        key: "TILLWAY_STORE_TIME_ZONE",
        reason: format!("not an IANA time zone name (e.g. Europe/Berlin, UTC): {e}"),
        value: zone.clone(),
    })?;
    Ok(StoreConfig {
        info: crate::domain::receipt::StoreInfo {
            name: text("TILLWAY_STORE_NAME", "Tillway Demo Market"),
            address: text("TILLWAY_STORE_ADDRESS", "Hauptstraße 1; 10115 Berlin"),
            vat_number: text("TILLWAY_STORE_VAT_NUMBER", "DE000000000"),
        },
        time_zone,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn with(pairs: &[(&str, &str)]) -> Result<Config, ConfigError> {
        let map: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Config::from_lookup(|k| map.get(k).cloned())
    }

    #[test]
    fn defaults() {
        let c = with(&[]).unwrap();
        assert_eq!(c.bind, "127.0.0.1:8080".parse().unwrap());
        assert_eq!(c.data_dir, PathBuf::from("."));
        assert_eq!(c.database_url, "sqlite://./tillway.db?mode=rwc");
        assert!(c.demo);
        assert_eq!(c.body_limit_bytes, 65536);
        assert_eq!(c.currency, Currency::EUR);
        assert!(c.is_sqlite());
    }

    // --- The living demo (engineer "live").
    #[test]
    fn the_living_demo_runs_with_the_demo_only() {
        let c = with(&[]).unwrap();
        assert_eq!(c.sim.shoppers, 6);
        assert!(c.sim.cashier);
        assert_eq!(c.pose_save, Duration::from_millis(1_000));
        let c = with(&[("TILLWAY_DEMO", "0")]).unwrap();
        assert_eq!(c.sim.shoppers, 0);
        assert!(!c.sim.cashier);
        let c = with(&[("TILLWAY_SIM_SHOPPERS", "2"), ("TILLWAY_SIM_CASHIER", "0")]).unwrap();
        assert_eq!((c.sim.shoppers, c.sim.cashier), (2, false));
        assert_eq!(
            with(&[("TILLWAY_POSE_SAVE_MS", "0")]).err().unwrap().key,
            "TILLWAY_POSE_SAVE_MS"
        );
        assert_eq!(
            with(&[("TILLWAY_SIM_SHOPPERS", "many")]).err().unwrap().key,
            "TILLWAY_SIM_SHOPPERS"
        );
    }

    #[test]
    fn issue_13_abandoned_defaults_to_thirty_minutes() {
        assert_eq!(with(&[]).unwrap().abandoned, Duration::from_secs(1_800));
        let c = with(&[("TILLWAY_ABANDONED_MS", "900")]).unwrap();
        assert_eq!(c.abandoned, Duration::from_millis(900));
        for bad in ["0", "-1", "soon"] {
            assert_eq!(
                with(&[("TILLWAY_ABANDONED_MS", bad)]).err().unwrap().key,
                "TILLWAY_ABANDONED_MS"
            );
        }
    }

    #[test]
    fn issue_13_pickup_long_defaults_to_ten_minutes() {
        assert_eq!(with(&[]).unwrap().pickup_long, Duration::from_secs(600));
        let c = with(&[("TILLWAY_PICKUP_LONG_MS", "800")]).unwrap();
        assert_eq!(c.pickup_long, Duration::from_millis(800));
        for bad in ["0", "later", "-5"] {
            assert_eq!(
                with(&[("TILLWAY_PICKUP_LONG_MS", bad)]).err().unwrap().key,
                "TILLWAY_PICKUP_LONG_MS"
            );
        }
    }

    #[test]
    fn issue_5_bill_long_defaults_to_five_minutes() {
        assert_eq!(with(&[]).unwrap().bill_long, Duration::from_secs(300));
        let c = with(&[("TILLWAY_BILL_LONG_MS", "1500")]).unwrap();
        assert_eq!(c.bill_long, Duration::from_millis(1_500));
        for bad in ["0", "soon", "-1"] {
            assert_eq!(
                with(&[("TILLWAY_BILL_LONG_MS", bad)]).err().unwrap().key,
                "TILLWAY_BILL_LONG_MS"
            );
        }
    }

    #[test]
    fn database_defaults_into_the_data_dir() {
        let c = with(&[("TILLWAY_DATA_DIR", "/var/lib/tillway")]).unwrap();
        assert_eq!(
            c.database_url,
            "sqlite:///var/lib/tillway/tillway.db?mode=rwc"
        );
        assert_eq!(
            c.credentials_path(),
            PathBuf::from("/var/lib/tillway/demo-credentials.json")
        );
    }

    #[test]
    fn overrides_are_read() {
        let c = with(&[
            ("TILLWAY_BIND", "0.0.0.0:9000"),
            ("DATABASE_URL", "postgres://u:secret@db/tillway"),
            ("TILLWAY_DEMO", "0"),
            ("TILLWAY_SCAN_BATCH_MAX", "64"),
        ])
        .unwrap();
        assert_eq!(c.bind.port(), 9000);
        assert!(!c.demo);
        assert!(!c.is_sqlite());
        assert_eq!(c.scan_batch_max, 64);
    }

    #[test]
    fn malformed_values_name_their_key() {
        let e = with(&[("TILLWAY_BIND", "not-an-address")]).err().unwrap();
        assert_eq!(e.key, "TILLWAY_BIND");
        let e = with(&[("TILLWAY_DEMO", "maybe")]).err().unwrap();
        assert_eq!(e.key, "TILLWAY_DEMO");
        let e = with(&[("TILLWAY_SCAN_QUEUE", "0")]).err().unwrap();
        assert_eq!(e.key, "TILLWAY_SCAN_QUEUE");
        let e = with(&[("TILLWAY_LABEL_LAYOUTS", "[{\"prefix\":\"99\"}]")])
            .err()
            .unwrap();
        assert_eq!(e.key, "TILLWAY_LABEL_LAYOUTS");
        let e = with(&[("TILLWAY_CURRENCY", "euro")]).err().unwrap();
        assert_eq!(e.key, "TILLWAY_CURRENCY");
    }

    #[test]
    fn trust_settings_default_and_parse() {
        let c = with(&[]).unwrap().trust;
        assert_eq!(c.session_ttl, Duration::from_secs(12 * 3600));
        assert_eq!(c.device_rate_per_s, 500);
        assert_eq!(c.max_in_flight, 1024);
        assert!(c.cors_origins.is_empty() && c.allowed_origins.is_empty());
        let c = with(&[
            ("TILLWAY_CORS_ORIGINS", " https://A.example/ ,http://b:8080"),
            ("TILLWAY_SESSION_TTL_MS", "1000"),
        ])
        .unwrap()
        .trust;
        assert_eq!(c.cors_origins, ["https://a.example", "http://b:8080"]);
        assert_eq!(c.session_ttl, Duration::from_secs(1));
        let e = with(&[("TILLWAY_ALLOWED_ORIGINS", "example.com")])
            .err()
            .unwrap();
        assert!(e.key.contains("TILLWAY_ALLOWED_ORIGINS"));
        let e = with(&[("TILLWAY_MAX_IN_FLIGHT", "0")]).err().unwrap();
        assert_eq!(e.key, "TILLWAY_MAX_IN_FLIGHT");
    }

    #[test]
    fn audit_rules_are_read_and_checked() {
        let c = with(&[("TILLWAY_AUDIT_RULES", r#"{"sample_items":5}"#)]).unwrap();
        assert_eq!(c.audit_rules.sample_items, 5);
        assert_eq!(c.audit_rules.voids_from, 1);
        let e = with(&[("TILLWAY_AUDIT_RULES", r#"{"risk_prefixes":["x"]}"#)])
            .err()
            .unwrap();
        assert_eq!(e.key, "TILLWAY_AUDIT_RULES");
    }

    #[test]
    fn issue_11_the_trolley_profile_is_overridden_field_by_field() {
        let c = with(&[]).unwrap();
        assert_eq!(c.fleet.trolley, TrolleyOverride::default());
        assert!(c.trolley_settings().is_empty());
        let all = [
            ("TILLWAY_TROLLEY_RADIUS_M", "0.3"),
            ("TILLWAY_TROLLEY_MAX_SPEED_MPS", "1.5"),
            ("TILLWAY_TROLLEY_ACCEL_MPS2", " 0.8 "),
            ("TILLWAY_TROLLEY_BRAKE_MPS2", "2"),
            ("TILLWAY_TROLLEY_POSE_LATENCY_MS", "200"),
            ("TILLWAY_TROLLEY_POSE_SIGMA_M", "0"),
            ("TILLWAY_TROLLEY_SHELF_MARGIN_M", "0.05"),
            ("TILLWAY_TROLLEY_TROLLEY_MARGIN_M", "0.2"),
            ("TILLWAY_TROLLEY_PERSON_MARGIN_M", "0.5"),
        ];
        let c = with(&all).unwrap();
        let t = c.fleet.trolley;
        assert_eq!(t.radius_m, Some(0.3));
        assert_eq!(t.max_speed_mps, Some(1.5));
        assert_eq!(t.accel_mps2, Some(0.8));
        assert_eq!(t.brake_mps2, Some(2.0));
        assert_eq!(t.pose_latency_ms, Some(200));
        assert_eq!(t.pose_sigma_m, Some(0.0));
        assert_eq!(t.shelf_margin_m, Some(0.05));
        assert_eq!(t.trolley_margin_m, Some(0.2));
        assert_eq!(t.person_margin_m, Some(0.5));
        assert_eq!(c.trolley_settings().len(), 9);
        assert_eq!(c.trolley_settings()[3], "TILLWAY_TROLLEY_BRAKE_MPS2=2");
        // One alone overrides that field only; empty is unset.
        let c = with(&[
            ("TILLWAY_TROLLEY_SHELF_MARGIN_M", "0.2"),
            ("TILLWAY_TROLLEY_BRAKE_MPS2", ""),
        ])
        .unwrap();
        let map = TrolleyProfile::default();
        let out = c.fleet.trolley.apply(map);
        assert_eq!(out.shelf_margin_m, 0.2);
        assert_eq!(
            TrolleyProfile {
                shelf_margin_m: map.shelf_margin_m,
                ..out
            },
            map
        );
        assert_eq!(c.trolley_settings(), ["TILLWAY_TROLLEY_SHELF_MARGIN_M=0.2"]);
    }

    #[test]
    fn issue_11_a_bad_trolley_setting_names_its_variable() {
        for (key, bad) in [
            ("TILLWAY_TROLLEY_BRAKE_MPS2", "0"),
            ("TILLWAY_TROLLEY_BRAKE_MPS2", "fast"),
            ("TILLWAY_TROLLEY_MAX_SPEED_MPS", "-1"),
            ("TILLWAY_TROLLEY_ACCEL_MPS2", "inf"),
            ("TILLWAY_TROLLEY_RADIUS_M", "0"),
            ("TILLWAY_TROLLEY_POSE_LATENCY_MS", "-5"),
            ("TILLWAY_TROLLEY_POSE_LATENCY_MS", "2001"),
            ("TILLWAY_TROLLEY_POSE_SIGMA_M", "NaN"),
            ("TILLWAY_TROLLEY_SHELF_MARGIN_M", "-0.1"),
            ("TILLWAY_TROLLEY_TROLLEY_MARGIN_M", "3"),
            ("TILLWAY_TROLLEY_PERSON_MARGIN_M", "0.3m"),
        ] {
            let e = with(&[(key, bad)])
                .err()
                .unwrap_or_else(|| panic!("{key}={bad}"));
            assert_eq!(e.key, key, "{key}={bad}: {e}");
            assert_eq!(e.value.trim(), bad.trim());
            let shown = e.to_string();
            assert!(shown.contains(key), "{shown}");
        }
        let e = with(&[("TILLWAY_TROLLEY_BRAKE_MPS2", "0")]).err().unwrap();
        assert!(e.reason.contains("trolley.brake_mps2"), "{e}");
    }

    #[test]
    fn debug_hides_the_database_password() {
        let c = with(&[("DATABASE_URL", "postgres://u:secret@db/tillway")]).unwrap();
        let shown = format!("{c:?}");
        assert!(!shown.contains("secret"), "{shown}");
        assert!(shown.contains("postgres"));
    }

    #[test]
    fn the_store_has_demo_defaults_and_a_bad_time_zone_is_refused() {
        let c = with(&[]).unwrap();
        assert_eq!(c.store.info.name, "Tillway Demo Market");
        assert_eq!(c.store.time_zone.iana_name(), Some("Europe/Berlin"));
        let c = with(&[
            ("TILLWAY_STORE_NAME", " Corner Shop "),
            ("TILLWAY_STORE_TIME_ZONE", "America/New_York"),
        ])
        .unwrap();
        assert_eq!(c.store.info.name, "Corner Shop");
        assert_eq!(c.store.time_zone.iana_name(), Some("America/New_York"));
        let e = with(&[("TILLWAY_STORE_TIME_ZONE", "Europe/Atlantis")])
            .err()
            .unwrap();
        assert_eq!(e.key, "TILLWAY_STORE_TIME_ZONE");
        assert!(e.to_string().contains("Europe/Atlantis"), "{e}");
    }
}
