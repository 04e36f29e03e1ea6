//! Devices in memory: the token cache that makes authentication cost microseconds, and the set
//! of known trolley numbers.
//!
//! The database is the record; these caches are filled from it at start and updated after each
//! successful write, so they stay coherent as long as one server owns the database. A token is
//! looked up by its SHA-256: tokens are 256-bit random secrets, so a fast hash is enough and a
//! password hash (argon2) would only add milliseconds per request.

use std::collections::{BTreeSet, HashMap};
use std::sync::{Arc, RwLock};

use rand::RngCore;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::guards::AuthGuards;
use crate::db::{self, Db, devices::DeviceRow};
use tokio_util::sync::CancellationToken;

/// Why a device or trolley change was refused.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// A trolley number outside 1 to 2³² − 1.
    #[error("a trolley number is an integer from 1 to 4294967295")]
    BadTrolleyNumber,
    /// The trolley number is taken.
    #[error("trolley {0} already exists")]
    TrolleyExists(i64),
    /// A scanner or trolley device without its trolley.
    #[error("a {} device needs a trolley", .0.as_str())]
    NeedsTrolley(Role),
    /// An admin or cashier device given a trolley.
    #[error("a {} device is not bound to a trolley", .0.as_str())]
    NotBound(Role),
    /// No trolley has this number.
    #[error("trolley `{0}` not found")]
    UnknownTrolley(i64),
    /// No active device has this id.
    #[error("device `{0}` not found")]
    UnknownDevice(i64),
    /// The stored row names a role this server does not know.
    #[error("device {0} has a bad role in the database")]
    BadStoredRole(i64),
    /// The database refused or failed the write.
    #[error(transparent)]
    Db(#[from] sqlx::Error),
}

/// What a device may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The store admin: products, devices, trolleys.
    Admin,
    /// A cashier: every bill.
    Cashier,
    /// A scanner gun, bound to one trolley.
    Scanner,
    /// A trolley's onboard computer, bound to one trolley.
    Trolley,
}

impl Role {
    /// The name stored in the database.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Admin => "admin",
            Self::Cashier => "cashier",
            Self::Scanner => "scanner",
            Self::Trolley => "trolley",
        }
    }

    /// Parses a stored name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "admin" => Self::Admin,
            "cashier" => Self::Cashier,
            "scanner" => Self::Scanner,
            "trolley" => Self::Trolley,
            _ => return None,
        })
    }

    /// Whether this role is bound to one trolley.
    pub fn needs_trolley(self) -> bool {
        matches!(self, Self::Scanner | Self::Trolley)
    }
}

/// Who is calling: the device behind a valid token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Principal {
    /// The device's id.
    pub device_id: i64,
    /// Its role.
    pub role: Role,
    /// The trolley it is bound to (scanner and trolley roles).
    pub trolley: Option<i64>,
    /// `Some(session id)` for a cashier logged in with a password (`runtime::sessions`);
    /// `device_id` is then the cashier account's id.
    pub session: Option<i64>,
}

/// A device as the API shows it; `token` only in the answer that made it.
#[derive(Debug, Clone, Serialize)]
pub struct NewDevice {
    /// Its id.
    pub id: i64,
    /// Its role.
    pub role: Role,
    /// Its trolley, when bound.
    pub trolley: Option<i64>,
    /// The bearer token: shown once, never stored.
    pub token: String,
}

type Hash = [u8; 32];

/// Hashes a token for lookup and storage.
pub fn token_hash(token: &str) -> Hash {
    Sha256::digest(token.as_bytes()).into()
}

/// A fresh 256-bit token, `tw_` + 64 hex digits.
pub fn new_token() -> String {
    let mut bytes = [0u8; 32];
    rand::rng().fill_bytes(&mut bytes);
    format!("tw_{}", hex::encode(bytes))
}

/// A fresh application-made id: random, positive, below 2^53 (exact in JavaScript).
pub fn new_id() -> i64 {
    (rand::rng().next_u64() >> 11) as i64
}

/// The token cache and the known trolleys. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct Devices {
    /// Token hash → principal. Short synchronous sections only; never held across an await.
    tokens: Arc<RwLock<HashMap<Hash, Principal>>>,
    /// Known trolley numbers.
    trolleys: Arc<RwLock<BTreeSet<i64>>>,
    /// Cancelled per device when its token is revoked or rotated.
    guards: AuthGuards,
}

impl Devices {
    /// Loads every active device and every trolley.
    pub async fn load(db: &Db) -> Result<Self, sqlx::Error> {
        let me = Self::default();
        {
            let rows = db::devices::active(db).await?;
            let mut map = me.tokens.write().unwrap_or_else(|e| e.into_inner());
            for r in rows {
                let (Some(role), Ok(hash)) = (Role::parse(&r.role), hex::decode(&r.token_sha256))
                else {
                    tracing::warn!(
                        device.id = r.id,
                        "skipping a device row with a bad role or hash"
                    );
                    continue;
                };
                let Ok(hash) = Hash::try_from(hash.as_slice()) else {
                    continue;
                };
                map.insert(
                    hash,
                    Principal {
                        device_id: r.id,
                        role,
                        trolley: r.trolley,
                        session: None,
                    },
                );
            }
        }
        let numbers = db::stores::trolleys(db).await?;
        me.trolleys
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .extend(numbers);
        Ok(me)
    }

    /// The principal behind `token`, if it is known and not revoked.
    pub fn authenticate(&self, token: &str) -> Option<Principal> {
        let h = token_hash(token);
        self.tokens
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(&h)
            .copied()
    }

    /// Whether trolley `n` exists.
    pub fn trolley_exists(&self, n: i64) -> bool {
        self.trolleys
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .contains(&n)
    }

    /// Every trolley number, ascending.
    pub fn trolley_numbers(&self) -> Vec<i64> {
        self.trolleys
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .copied()
            .collect()
    }

    /// Adds trolley `n` ([`DeviceError::TrolleyExists`] when it exists, also when another
    /// request stored it first).
    pub async fn add_trolley(&self, db: &Db, n: i64) -> Result<(), DeviceError> {
        if n <= 0 || u32::try_from(n).is_err() {
            return Err(DeviceError::BadTrolleyNumber);
        }
        if self.trolley_exists(n) {
            return Err(DeviceError::TrolleyExists(n));
        }
        db::stores::insert_trolley(db, n, db::now_ms())
            .await
            .map_err(|e| {
                if db::is_conflict(&e) {
                    DeviceError::TrolleyExists(n)
                } else {
                    e.into()
                }
            })?;
        self.trolleys
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(n);
        Ok(())
    }

    /// Makes a device with a fresh token; the token is returned once and only its hash kept.
    pub async fn create(
        &self,
        db: &Db,
        role: Role,
        trolley: Option<i64>,
    ) -> Result<NewDevice, DeviceError> {
        match (role.needs_trolley(), trolley) {
            (true, None) => return Err(DeviceError::NeedsTrolley(role)),
            (false, Some(_)) => return Err(DeviceError::NotBound(role)),
            _ => {}
        }
        if let Some(n) = trolley
            && !self.trolley_exists(n)
        {
            return Err(DeviceError::UnknownTrolley(n));
        }
        let token = new_token();
        let hash = token_hash(&token);
        let row = DeviceRow {
            id: new_id(),
            role: role.as_str().into(),
            trolley,
            token_sha256: hex::encode(hash),
            created_ms: db::now_ms(),
        };
        db::devices::insert(db, &row).await?;
        self.tokens
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(
                hash,
                Principal {
                    device_id: row.id,
                    role,
                    trolley,
                    session: None,
                },
            );
        Ok(NewDevice {
            id: row.id,
            role,
            trolley,
            token,
        })
    }

    /// Revokes device `id`: its token stops working at once.
    pub async fn revoke(&self, db: &Db, id: i64) -> Result<(), DeviceError> {
        if !db::devices::revoke(db, id, db::now_ms()).await? {
            return Err(DeviceError::UnknownDevice(id));
        }
        self.tokens
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|_, p| p.device_id != id);
        self.guards.end(id);
        Ok(())
    }

    /// Gives device `id` a fresh token: the old one stops working at once (and its guards
    /// fire); the new one is returned once and only its hash kept.
    pub async fn rotate(&self, db: &Db, id: i64) -> Result<NewDevice, DeviceError> {
        let token = new_token();
        let hash = token_hash(&token);
        let Some(row) = db::devices::rotate(db, id, &hex::encode(hash)).await? else {
            return Err(DeviceError::UnknownDevice(id));
        };
        let role = Role::parse(&row.role).ok_or(DeviceError::BadStoredRole(id))?;
        {
            let mut map = self.tokens.write().unwrap_or_else(|e| e.into_inner());
            map.retain(|_, p| p.device_id != id);
            map.insert(
                hash,
                Principal {
                    device_id: id,
                    role,
                    trolley: row.trolley,
                    session: None,
                },
            );
        }
        self.guards.end(id);
        Ok(NewDevice {
            id,
            role,
            trolley: row.trolley,
            token,
        })
    }

    /// A token cancelled when device `id`'s token is revoked or rotated (already cancelled
    /// when it is not active now).
    pub fn guard(&self, id: i64) -> CancellationToken {
        self.guards
            .guard(id, || {
                self.tokens
                    .read()
                    .unwrap_or_else(|e| e.into_inner())
                    .values()
                    .any(|p| p.device_id == id)
            })
            .0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_long_random_and_hash_stably() {
        let a = new_token();
        let b = new_token();
        assert_ne!(a, b);
        assert_eq!(a.len(), 3 + 64);
        assert_eq!(token_hash(&a), token_hash(&a.clone()));
        assert_ne!(token_hash(&a), token_hash(&b));
    }

    #[test]
    fn ids_fit_in_a_javascript_number() {
        for _ in 0..1000 {
            let id = new_id();
            assert!((0..1 << 53).contains(&id));
        }
    }

    #[test]
    fn roles_round_trip() {
        for r in [Role::Admin, Role::Cashier, Role::Scanner, Role::Trolley] {
            assert_eq!(Role::parse(r.as_str()), Some(r));
        }
        assert_eq!(Role::parse("root"), None);
    }
}
