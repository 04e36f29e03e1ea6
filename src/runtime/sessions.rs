//! Cashier accounts and browser login sessions.
//!
//! Passwords are hashed with argon2id (the crate's defaults: 19 MiB, 2 passes), on the
//! blocking pool so a login never stalls the request workers. A session secret is 256 random
//! bits, so like a device token it is found by its SHA-256 in an in-memory cache filled from
//! the database at start; only hashes are stored. Failed logins are limited per account and
//! per client address ([`FailureWindows`]); a refused attempt costs no hash.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, RwLock};
use std::time::Duration;

use argon2::Argon2;
use argon2::password_hash::{PasswordHash, PasswordHasher, PasswordVerifier, SaltString};
use rand::RngCore;
use serde::Serialize;
use tokio_util::sync::CancellationToken;

use super::devices::{Principal, Role, new_id, token_hash};
use super::guards::AuthGuards;
use super::limits::{FailureWindows, retry_after_secs};
use crate::db::{self, Db, cashiers::AccountRow};

/// Shortest password accepted [characters].
pub const PASSWORD_MIN: usize = 12;
/// Longest password accepted [characters].
pub const PASSWORD_MAX: usize = 256;
/// The prefix of a session secret (a device token starts `tw_`).
pub const SESSION_PREFIX: &str = "tws_";

type Hash = [u8; 32];

/// How long sessions last and how many failed logins are tolerated. Plain settings: `config`
/// fills them from `TILLWAY_SESSION_TTL_MS` and `TILLWAY_LOGIN_*`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionConfig {
    /// How long a new session lasts.
    pub ttl: Duration,
    /// Failed logins on one account per window before logins to it are refused.
    pub failures_per_account: u32,
    /// Failed logins from one client address per window before its logins are refused.
    pub failures_per_address: u32,
    /// The window of those counts.
    pub window: Duration,
}

/// Why a login or an account change was refused.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A username outside the allowed characters or length.
    #[error(
        "a username is 1 to 64 letters, digits, '.', '_' or '-', starting with a letter or digit"
    )]
    BadUsername,
    /// A password of this many characters, outside [`PASSWORD_MIN`]..=[`PASSWORD_MAX`].
    #[error("a password has {PASSWORD_MIN} to {PASSWORD_MAX} characters, this one {0}")]
    BadPassword(usize),
    /// Too many failed logins `on` this account or address; nothing was checked.
    #[error("too many failed logins {on}; try again in {retry_after_s} s")]
    TooManyFailures {
        /// `on this account` or `from this address`.
        on: &'static str,
        /// Whole seconds until the next attempt may be checked.
        retry_after_s: u64,
    },
    /// The username is unknown or the password wrong (one answer for both).
    #[error("wrong username or password")]
    WrongLogin,
    /// Another request created the same account meanwhile.
    #[error("cashier `{0}` was created at the same time")]
    CreatedConcurrently(String),
    /// No cashier account has this username.
    #[error("cashier `{0}` not found")]
    UnknownCashier(String),
    /// Hashing a password failed (argon2 or its salt).
    #[error("password hashing failed: {0}")]
    Hashing(String),
    /// The blocking pool lost the hashing task.
    #[error("the password check did not finish: {0}")]
    Blocking(#[from] tokio::task::JoinError),
    /// The database refused or failed.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// A live session in the cache.
#[derive(Debug, Clone)]
pub struct LiveSession {
    /// Its id.
    pub id: i64,
    /// The account's id.
    pub account: i64,
    /// The account's username.
    pub username: String,
    /// When it stops working [unix ms].
    pub expires_at_ms: i64,
}

/// The answer to a login: the secret is shown once.
#[derive(Debug, Clone, Serialize)]
pub struct NewSession {
    /// Who logged in.
    pub username: String,
    /// Always `cashier`.
    pub role: Role,
    /// When it stops working [unix ms].
    pub expires_at_ms: i64,
    /// The secret, for the cookie or `Authorization: Bearer`.
    pub token: String,
}

/// Accounts, the session cache and the login limits. Cheap to clone.
#[derive(Clone)]
pub struct Sessions {
    inner: Arc<Inner>,
}

struct Inner {
    ttl: Duration,
    live: RwLock<HashMap<Hash, LiveSession>>,
    guards: AuthGuards,
    per_account: FailureWindows<String>,
    per_address: FailureWindows<IpAddr>,
    /// Verified against when the username is unknown, so that costs as long as a real check.
    dummy_hash: String,
}

impl std::fmt::Debug for Sessions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sessions")
            .field("ttl", &self.inner.ttl)
            .finish_non_exhaustive()
    }
}

/// [`SessionError::BadUsername`] unless `username` is 1–64 of `A–Z a–z 0–9 . _ -`, starting
/// with a letter or digit (so never `.` or `..`, which no URL path can carry).
pub fn check_username(username: &str) -> Result<(), SessionError> {
    let ok = (1..=64).contains(&username.len())
        && username.as_bytes()[0].is_ascii_alphanumeric()
        && username
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'));
    if ok {
        Ok(())
    } else {
        Err(SessionError::BadUsername)
    }
}

/// [`SessionError::BadPassword`] unless `password` has 12 to 256 characters.
pub fn check_password(password: &str) -> Result<(), SessionError> {
    let n = password.chars().count();
    if (PASSWORD_MIN..=PASSWORD_MAX).contains(&n) {
        Ok(())
    } else {
        Err(SessionError::BadPassword(n))
    }
}

/// A random password of 24 letters and digits (the demo seed's).
pub fn random_password() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz23456789";
    let mut rng = rand::rng();
    (0..24)
        .map(|_| ALPHABET[(rng.next_u32() as usize) % ALPHABET.len()] as char)
        .collect()
}

/// The argon2id PHC string of `password` (blocking: call it on the blocking pool).
fn hash_password_blocking(password: &str) -> Result<String, SessionError> {
    let mut salt = [0u8; 16];
    rand::rng().fill_bytes(&mut salt);
    let salt =
        SaltString::encode_b64(&salt).map_err(|e| SessionError::Hashing(format!("salt: {e}")))?;
    Argon2::default()
        .hash_password(password.as_bytes(), &salt)
        .map(|h| h.to_string())
        .map_err(|e| SessionError::Hashing(format!("argon2: {e}")))
}

fn verify_blocking(password: &str, phc: &str) -> bool {
    PasswordHash::new(phc).is_ok_and(|h| {
        Argon2::default()
            .verify_password(password.as_bytes(), &h)
            .is_ok()
    })
}

async fn hash_password(password: String) -> Result<String, SessionError> {
    tokio::task::spawn_blocking(move || hash_password_blocking(&password)).await?
}

async fn verify(password: String, phc: String) -> Result<bool, SessionError> {
    Ok(tokio::task::spawn_blocking(move || verify_blocking(&password, &phc)).await?)
}

fn new_secret() -> String {
    let mut bytes = [0u8; 32];
    rand::rng().fill_bytes(&mut bytes);
    format!("{SESSION_PREFIX}{}", hex::encode(bytes))
}

fn too_many(wait: Duration, on: &'static str) -> SessionError {
    SessionError::TooManyFailures {
        on,
        retry_after_s: retry_after_secs(wait),
    }
}

impl Sessions {
    /// Loads the live sessions.
    pub async fn load(db: &Db, cfg: SessionConfig) -> anyhow::Result<Self> {
        let now = db::now_ms();
        let mut live = HashMap::new();
        for r in db::cashiers::live_sessions(db, now).await? {
            let Ok(Ok(hash)) = hex::decode(&r.secret_sha256).map(|h| Hash::try_from(h.as_slice()))
            else {
                tracing::warn!(session.id = r.id, "skipping a session row with a bad hash");
                continue;
            };
            live.insert(
                hash,
                LiveSession {
                    id: r.id,
                    account: r.account,
                    username: r.username,
                    expires_at_ms: r.expires_ms,
                },
            );
        }
        let dummy_hash = hash_password(random_password()).await?;
        Ok(Self {
            inner: Arc::new(Inner {
                ttl: cfg.ttl,
                live: RwLock::new(live),
                guards: AuthGuards::default(),
                per_account: FailureWindows::new(cfg.failures_per_account, cfg.window),
                per_address: FailureWindows::new(cfg.failures_per_address, cfg.window),
                dummy_hash,
            }),
        })
    }

    /// How long a new session lasts.
    pub fn ttl(&self) -> Duration {
        self.inner.ttl
    }

    /// The principal behind a session secret, if it is live and not expired.
    pub fn authenticate(&self, secret: &str) -> Option<Principal> {
        let h = token_hash(secret);
        let now = db::now_ms();
        let s = {
            let live = self.inner.live.read().unwrap_or_else(|e| e.into_inner());
            live.get(&h).cloned()?
        };
        if s.expires_at_ms <= now {
            self.forget(|x| x.id == s.id);
            return None;
        }
        Some(Principal {
            device_id: s.account,
            role: Role::Cashier,
            trolley: None,
            session: Some(s.id),
        })
    }

    /// The live session `id`.
    pub fn get(&self, id: i64) -> Option<LiveSession> {
        let now = db::now_ms();
        self.inner
            .live
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .find(|s| s.id == id && s.expires_at_ms > now)
            .cloned()
    }

    /// Logs in: [`SessionError::TooManyFailures`] while the account or the address is locked,
    /// [`SessionError::WrongLogin`] for a wrong username or password (the same for both).
    pub async fn login(
        &self,
        db: &Db,
        username: &str,
        password: &str,
        from: Option<IpAddr>,
    ) -> Result<NewSession, SessionError> {
        let i = &self.inner;
        if let Some(ip) = from {
            i.per_address
                .check(&ip)
                .map_err(|w| too_many(w, "from this address"))?;
        }
        let key = username.to_owned();
        i.per_account
            .check(&key)
            .map_err(|w| too_many(w, "on this account"))?;
        let account = if check_username(username).is_ok() && password.len() <= 4 * PASSWORD_MAX {
            db::cashiers::by_username(db, username).await?
        } else {
            None
        };
        let phc = account
            .as_ref()
            .map_or_else(|| i.dummy_hash.clone(), |a| a.password_hash.clone());
        let ok = verify(password.to_owned(), phc).await? && account.is_some();
        let Some(account) = account.filter(|_| ok) else {
            i.per_account.fail(&key);
            if let Some(ip) = from {
                i.per_address.fail(&ip);
            }
            tracing::info!(login.username = username, client.ip = ?from, "failed login");
            return Err(SessionError::WrongLogin);
        };
        if let Some(ip) = from {
            i.per_address.clear(&ip);
        }
        let secret = new_secret();
        let hash = token_hash(&secret);
        let now = db::now_ms();
        let ttl_ms = i64::try_from(i.ttl.as_millis()).unwrap_or(i64::MAX);
        let expires_at_ms = now.saturating_add(ttl_ms);
        let id = new_id();
        db::cashiers::insert_session(db, id, account.id, &hex::encode(hash), now, expires_at_ms)
            .await?;
        self.sweep_expired(now);
        i.live.write().unwrap_or_else(|e| e.into_inner()).insert(
            hash,
            LiveSession {
                id,
                account: account.id,
                username: account.username.clone(),
                expires_at_ms,
            },
        );
        Ok(NewSession {
            username: account.username,
            role: Role::Cashier,
            expires_at_ms,
            token: secret,
        })
    }

    /// Logs session `id` out: it stops working at once and its guards fire.
    pub async fn logout(&self, db: &Db, id: i64) -> Result<(), SessionError> {
        db::cashiers::end_session(db, id, db::now_ms()).await?;
        self.forget(|s| s.id == id);
        Ok(())
    }

    /// Creates account `username` or sets its password; every session of it ends. `true`
    /// when it was created.
    pub async fn set_password(
        &self,
        db: &Db,
        username: &str,
        password: &str,
    ) -> Result<bool, SessionError> {
        check_username(username)?;
        check_password(password)?;
        let phc = hash_password(password.to_owned()).await?;
        let now = db::now_ms();
        match db::cashiers::by_username(db, username).await? {
            Some(a) => {
                db::cashiers::set_password(db, a.id, &phc, now).await?;
                self.forget(|s| s.account == a.id);
                Ok(false)
            }
            None => {
                let row = AccountRow {
                    id: new_id(),
                    username: username.to_owned(),
                    password_hash: phc,
                };
                db::cashiers::insert_account(db, &row, now)
                    .await
                    .map_err(|e| {
                        if db::is_conflict(&e) {
                            SessionError::CreatedConcurrently(username.to_owned())
                        } else {
                            e.into()
                        }
                    })?;
                Ok(true)
            }
        }
    }

    /// Deletes account `username` and its sessions ([`SessionError::UnknownCashier`] when
    /// there is none).
    pub async fn delete_account(&self, db: &Db, username: &str) -> Result<(), SessionError> {
        let Some(a) = db::cashiers::by_username(db, username).await? else {
            return Err(SessionError::UnknownCashier(username.to_owned()));
        };
        if !db::cashiers::delete_account(db, a.id).await? {
            return Err(SessionError::UnknownCashier(username.to_owned()));
        }
        self.forget(|s| s.account == a.id);
        Ok(())
    }

    /// A token cancelled when session `id` logs out, expires, or its account's password is
    /// set or the account deleted. Expiry fires by a timer armed with the first guard.
    pub fn guard(&self, id: i64) -> CancellationToken {
        let mut expires = None;
        let (token, made) = self.inner.guards.guard(id, || {
            expires = self.get(id).map(|s| s.expires_at_ms);
            expires.is_some()
        });
        if let (Some(parent), Some(at_ms)) = (made, expires) {
            let left = u64::try_from(at_ms.saturating_sub(db::now_ms())).unwrap_or(0);
            let me = self.clone();
            tokio::spawn(async move {
                tokio::select! {
                    () = tokio::time::sleep(Duration::from_millis(left)) => {
                        me.forget(|s| s.id == id);
                    }
                    () = parent.cancelled() => {}
                }
            });
        }
        token
    }

    /// Drops matching sessions from the cache, then fires their guards.
    fn forget(&self, matches: impl Fn(&LiveSession) -> bool) {
        let mut gone = Vec::new();
        self.inner
            .live
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|_, s| {
                let keep = !matches(s);
                if !keep {
                    gone.push(s.id);
                }
                keep
            });
        for id in gone {
            self.inner.guards.end(id);
        }
    }

    fn sweep_expired(&self, now_ms: i64) {
        self.forget(|s| s.expires_at_ms <= now_ms);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_hash_with_argon2id_and_verify() {
        let phc = hash_password_blocking("correct horse battery").unwrap();
        assert!(phc.starts_with("$argon2id$"), "{phc}");
        assert!(verify_blocking("correct horse battery", &phc));
        assert!(!verify_blocking("correct horse battery!", &phc));
        assert!(!verify_blocking("anything", "not a hash"));
        let again = hash_password_blocking("correct horse battery").unwrap();
        assert_ne!(phc, again, "a fresh salt each time");
    }

    #[test]
    fn password_and_username_rules() {
        assert!(check_password(&"x".repeat(11)).is_err());
        assert!(check_password(&"x".repeat(12)).is_ok());
        assert!(
            check_password(&"é".repeat(256)).is_ok(),
            "characters, not bytes"
        );
        assert!(check_password(&"x".repeat(257)).is_err());
        assert!(check_username("cashier.2").is_ok());
        assert!(check_username("").is_err());
        assert!(check_username("a b").is_err());
        assert!(check_username("..").is_err() && check_username(".x").is_err());
        assert!(check_username(&"a".repeat(65)).is_err());
        let p = random_password();
        assert_eq!(p.len(), 24);
        assert!(check_password(&p).is_ok());
    }

    #[test]
    fn secrets_are_prefixed_and_distinct() {
        let a = new_secret();
        assert!(a.starts_with(SESSION_PREFIX));
        assert_eq!(a.len(), SESSION_PREFIX.len() + 64);
        assert_ne!(a, new_secret());
    }
}
