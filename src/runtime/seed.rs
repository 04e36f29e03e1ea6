//! The demo store: on an empty database, trolleys 1–20, tills 1–3, the demo catalogue
//! (`domain::demo`, plus `TILLWAY_DEMO_PRODUCTS` synthetic ones) and a device per role, with their tokens written to `demo-credentials.json`.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

use super::catalogue::Catalogue;
use super::devices::{Devices, Role};
use super::sessions::Sessions;
use crate::db::{self, Db, stores::TillRow};
use crate::domain::demo;

/// How many trolleys the demo store has.
pub const DEMO_TROLLEYS: i64 = 20;
/// How many tills the demo store has.
pub const DEMO_TILLS: i64 = 3;

/// The shape of `demo-credentials.json` (documented in docs/configuration.md).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Credentials {
    /// Where the server listens, e.g. `http://127.0.0.1:8080`.
    pub base_url: String,
    /// The admin token.
    pub admin: String,
    /// The cashier token.
    pub cashier: String,
    /// Trolley number (as a string key) → that trolley's scanner token.
    pub scanners: BTreeMap<String, String>,
    /// Trolley number → that trolley's onboard-computer token.
    pub trolleys: BTreeMap<String, String>,
    /// The demo cashier's browser login (absent in files written before logins existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cashier_login: Option<CashierLogin>,
}

/// A cashier's username and password for `POST /api/v1/sessions`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CashierLogin {
    /// Always `cashier` in the demo.
    pub username: String,
    /// Random, 24 letters and digits.
    pub password: String,
}

/// Makes the demo cashier account `cashier` with a random password.
pub async fn seed_cashier_login(db: &Db, sessions: &Sessions) -> anyhow::Result<CashierLogin> {
    let login = CashierLogin {
        username: "cashier".into(),
        password: super::sessions::random_password(),
    };
    sessions
        .set_password(db, &login.username, &login.password)
        .await
        .map_err(|e| anyhow::anyhow!("seeding the cashier login: {e}"))?;
    Ok(login)
}

/// Whether the database is empty (no trolley and no device yet).
pub async fn is_empty(db: &Db) -> Result<bool, sqlx::Error> {
    Ok(db::devices::count(db).await? == 0 && db::stores::trolleys(db).await?.is_empty())
}

/// Seeds trolleys, tills and devices; returns the credentials (not yet written).
pub async fn seed_store(db: &Db, devices: &Devices, base_url: &str) -> anyhow::Result<Credentials> {
    for n in 1..=DEMO_TROLLEYS {
        devices
            .add_trolley(db, n)
            .await
            .context("seeding trolleys")?;
    }
    let now = db::now_ms();
    for id in 1..=DEMO_TILLS {
        let till = TillRow {
            id,
            name: format!("Till {id}"),
            is_open: true,
        };
        db::stores::insert_till(db, &till, now).await?;
    }
    let admin = devices
        .create(db, Role::Admin, None)
        .await
        .context("admin")?;
    let cashier = devices
        .create(db, Role::Cashier, None)
        .await
        .context("cashier")?;
    let mut scanners = BTreeMap::new();
    let mut trolleys = BTreeMap::new();
    for n in 1..=DEMO_TROLLEYS {
        let s = devices
            .create(db, Role::Scanner, Some(n))
            .await
            .context("scanner")?;
        scanners.insert(n.to_string(), s.token);
        let t = devices
            .create(db, Role::Trolley, Some(n))
            .await
            .context("trolley")?;
        trolleys.insert(n.to_string(), t.token);
    }
    Ok(Credentials {
        base_url: base_url.to_owned(),
        admin: admin.token,
        cashier: cashier.token,
        scanners,
        trolleys,
        cashier_login: None,
    })
}

/// Seeds the demo catalogue, plus `synthetic` made-up products (for load tests).
pub async fn seed_catalogue(
    db: &Db,
    catalogue: &Catalogue,
    synthetic: usize,
) -> anyhow::Result<usize> {
    let mut products = demo::catalogue();
    products.extend(demo::synthetic(synthetic));
    Ok(catalogue.put_all(db, products).await?)
}

/// Writes the credentials file (mode 0600 on Unix), atomically via a temporary file.
pub fn write_credentials(path: &Path, creds: &Credentials) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(creds)?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n").with_context(|| format!("writing {}", tmp.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Points an existing credentials file at the address this run listens on.
pub fn refresh_base_url(path: &Path, base_url: &str) -> anyhow::Result<bool> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(false);
    };
    let mut creds: Credentials = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a credentials file", path.display()))?;
    if creds.base_url != base_url {
        creds.base_url = base_url.to_owned();
        write_credentials(path, &creds)?;
    }
    Ok(true)
}
