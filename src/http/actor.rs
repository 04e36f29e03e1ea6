//! Who the caller is on a record ([`actor_of`]): what a payment keeps as the one who took it.

use crate::domain::actor::Actor;
use crate::runtime::devices::Principal;
use crate::runtime::sessions::Sessions;

/// Who `p` is on a record: the cashier's username for a login session, else the device and
/// its role. A session that has just ended still has its account id: then the device form.
pub fn actor_of(p: &Principal, sessions: &Sessions) -> Actor {
    match p.session.and_then(|id| sessions.get(id)) {
        Some(s) => Actor::Cashier {
            username: s.username,
        },
        None => Actor::Device {
            device_id: p.device_id,
            role: p.role.as_str().to_owned(),
        },
    }
}
