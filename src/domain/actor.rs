//! Who did something: a cashier by username, a device by id and role, the demo's simulated
//! cashier or shoppers, or the store system itself (a trolley arriving at its till, a restart
//! finishing what a crash cut off). Recorded with every bill event (`bill_event.actor`), till
//! open and close (`till_event`) and map version (`store_map.actor`), and shown on the receipt.
//!
//! Owns: [`Actor`], its JSON and its one-line text. Pure: the HTTP layer makes it from the
//! authenticated caller; nothing here knows tokens or sessions.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Who did it. JSON: tagged by `kind`: `{"kind":"cashier","username":"anna"}`,
/// `{"kind":"device","device_id":3,"role":"admin"}`, `{"kind":"simulated"}`,
/// `{"kind":"simulated_shopper"}`, `{"kind":"system"}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Actor {
    /// A cashier logged in with a password.
    Cashier {
        /// The cashier account's username.
        username: String,
    },
    /// A device token (admin, cashier, scanner or trolley role).
    Device {
        /// The device's id.
        device_id: i64,
        /// Its role (`admin`, `cashier`, …).
        role: String,
    },
    /// The demo's simulated cashier (`TILLWAY_SIM_CASHIER`).
    Simulated,
    /// The demo's simulated shoppers' scanners (`TILLWAY_SIM_SHOPPERS`).
    SimulatedShopper,
    /// The store system on its own: a trolley arriving at its till, a restart reconciling
    /// what a crash cut off. Never a person's act.
    System,
}

impl Actor {
    /// How a receipt or a report names who did it: the [`Display`](fmt::Display) form, or
    /// `not recorded` for acts from before actors were recorded.
    pub fn name_of(actor: Option<&Actor>) -> String {
        actor.map_or_else(|| "not recorded".to_owned(), ToString::to_string)
    }
}

impl fmt::Display for Actor {
    /// `anna`, `admin device 3`, `simulated cashier`, `simulated shopper`, `system`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Actor::Cashier { username } => f.write_str(username),
            Actor::Device { device_id, role } => write!(f, "{role} device {device_id}"),
            Actor::Simulated => f.write_str("simulated cashier"),
            Actor::SimulatedShopper => f.write_str("simulated shopper"),
            Actor::System => f.write_str("system"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_is_tagged_by_kind() {
        let a = Actor::Device {
            device_id: 3,
            role: "admin".into(),
        };
        let j = serde_json::to_value(&a).unwrap();
        assert_eq!(
            j,
            serde_json::json!({"kind": "device", "device_id": 3, "role": "admin"})
        );
        assert_eq!(serde_json::from_value::<Actor>(j).unwrap(), a);
        let c: Actor = serde_json::from_str(r#"{"kind":"cashier","username":"anna"}"#).unwrap();
        assert_eq!(c.to_string(), "anna");
        assert_eq!(a.to_string(), "admin device 3");
        assert_eq!(Actor::Simulated.to_string(), "simulated cashier");
        assert_eq!(
            serde_json::to_value(Actor::System).unwrap(),
            serde_json::json!({"kind": "system"})
        );
        assert_eq!(Actor::SimulatedShopper.to_string(), "simulated shopper");
    }
}
