//! The trolley socket's messages as the device speaks them, and the clock arithmetic between the
//! server's clock and the device's.
//!
//! PURE: serde data and plain functions. Two protocols:
//! * **1**, the server before issue 11: `pose` without a time stamp (that server refuses
//!   unknown fields, so protocol 1 never sends `t_ms`), no clock answers.
//! * **2**: `pose` with `t_ms`, the device clock when it was measured, and a `clock` answer to
//!   every server `clock` message.
//!
//! The protocol decides what the device *sends*. What it reads is the same in both: every
//! documented server message, optional fields where they are optional (a waypoint's `plan` and
//! `clock_offset_ms`), unknown fields and unknown message types ignored.
//!
//! # Clocks
//! The server's times are milliseconds since its fleet epoch; the device's are its own. With
//! `offset = device clock − server clock`:
//! ```text
//! t_device = t_server + offset
//! ```
//! The offset is the waypoint's `clock_offset_ms` when the server sends it (its estimate, from
//! the device's clock answers). Without it the device estimates it: a message stamped `t_server`
//! when it left arrives at `t_receive = t_server + offset + delay`, so
//! ```text
//! offset ≈ min over recent messages (t_receive − t_server)
//! ```
//! which is the offset plus the shortest one-way delay seen: the plan is then taken to start
//! that much later than it did, a few milliseconds on a store network.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::body::{PlanPoint, Tail};
use super::link::PoseReport;

/// Which version of the trolley socket the device speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Protocol {
    /// Poses without `t_ms`, no clock answers (what a server before issue 11 takes).
    V1,
    /// Poses with `t_ms` and clock answers.
    #[default]
    V2,
}

impl std::str::FromStr for Protocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "1" => Ok(Self::V1),
            "2" => Ok(Self::V2),
            other => Err(format!("protocol must be 1 or 2, not `{other}`")),
        }
    }
}

/// A trolley's trip as its `phase` messages tell it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct PhaseView {
    /// The phase (`to_queue`, `queued`, `at_till`, …); `None` while the trolley is free.
    #[serde(default)]
    pub phase: Option<String>,
    /// Its till, while it has one.
    #[serde(default)]
    pub till: Option<u64>,
    /// Place in the till's queue (1 = next, 0 = at the till).
    #[serde(default)]
    pub queue_position: Option<u64>,
    /// Its queue slot (0 = head).
    #[serde(default)]
    pub slot: Option<u64>,
}

/// One timed point of a protocol-2 plan, on the server's clock.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct TimedPoint {
    /// When [ms since the server's fleet epoch].
    pub t_ms: f64,
    /// East [m].
    pub x: f64,
    /// North [m].
    pub y: f64,
}

/// A `waypoint` message: today's fields, and protocol 2's optional `plan` and
/// `clock_offset_ms`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct WaypointMsg {
    /// Increases by one per waypoint of this trolley.
    #[serde(default)]
    pub seq: Option<u64>,
    /// When it was planned [ms since the server's fleet epoch].
    pub t_ms: f64,
    /// East [m].
    pub x: f64,
    /// North [m].
    pub y: f64,
    /// Speed to get there within one tick [m/s].
    #[serde(default)]
    pub speed_mps: Option<f64>,
    /// How the server's step went (`moving`, `blocked`, `arrived`, `idle`, `stopped`).
    #[serde(default)]
    pub mode: Option<String>,
    /// The next 1–2 s of the plan, first point this waypoint (protocol 2).
    #[serde(default)]
    pub plan: Option<Vec<TimedPoint>>,
    /// The server's estimate of device clock − server clock [ms] (protocol 2; absent until it
    /// knows).
    #[serde(default)]
    pub clock_offset_ms: Option<f64>,
}

/// What the server sends a trolley.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FromServer {
    /// Its trip's phase.
    Phase(PhaseView),
    /// The next point (and in protocol 2 the next seconds) to drive.
    Waypoint(WaypointMsg),
    /// A cashier called the customer to a till.
    Call {
        /// The till.
        #[serde(default)]
        till: Option<u64>,
    },
    /// Brake to rest and stay until `resume`.
    Stop,
    /// Drive on.
    Resume,
    /// A message the device sent could not be used.
    Error {
        /// Why.
        #[serde(default)]
        detail: String,
    },
    /// The server's clock (protocol 2).
    Clock {
        /// Milliseconds since the server's fleet epoch, echoed verbatim in the answer.
        server_ms: serde_json::Number,
    },
    /// A message type this device does not know: ignored.
    #[serde(other)]
    Unknown,
}

/// Reads one text frame from the server; `Err` with the reason when it is not a message.
pub fn parse(text: &str) -> Result<FromServer, String> {
    serde_json::from_str(text).map_err(|e| format!("unreadable server message: {e}"))
}

/// A `pose` message: protocol 2 adds `t_ms`.
#[derive(Debug, Serialize)]
struct PoseMsg {
    #[serde(rename = "type")]
    kind: &'static str,
    x: f64,
    y: f64,
    heading_rad: f64,
    speed_mps: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    t_ms: Option<i64>,
}

/// The `pose` message of a measured pose in `protocol` (JSON text).
pub fn pose_text(pose: &PoseReport, protocol: Protocol) -> String {
    let msg = PoseMsg {
        kind: "pose",
        x: pose.x,
        y: pose.y,
        heading_rad: pose.heading_rad,
        speed_mps: pose.speed_mps,
        t_ms: (protocol == Protocol::V2).then_some(pose.t_ms),
    };
    // Plain numbers and a string: serialising cannot fail.
    serde_json::to_string(&msg).unwrap_or_default()
}

/// The `clock` answer: the server's `server_ms` echoed, and the device clock now (JSON text).
pub fn clock_text(server_ms: &serde_json::Number, device_ms: i64) -> String {
    serde_json::json!({"type": "clock", "server_ms": server_ms, "device_ms": device_ms}).to_string()
}

/// A button on the trolley, as its `button` message names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Button {
    /// The customer is done: freeze the bill, drive to a till.
    Checkout,
    /// The customer wants a person.
    Help,
    /// The customer took the trolley at the pickup bay: it may drive back to the bay.
    Collected,
    /// The customer changed their mind before the till: open the bill again, drive back.
    Cancel,
}

/// The `button` message of a press (JSON text).
///
/// ```
/// use tillway::device::protocol::{Button, button_text};
/// assert_eq!(button_text(Button::Collected), r#"{"type":"button","button":"collected"}"#);
/// assert_eq!(button_text(Button::Cancel), r#"{"type":"button","button":"cancel"}"#);
/// ```
pub fn button_text(button: Button) -> String {
    #[derive(Serialize)]
    struct ButtonMsg {
        #[serde(rename = "type")]
        kind: &'static str,
        button: Button,
    }
    let msg = ButtonMsg {
        kind: "button",
        button,
    };
    // A string and a unit variant: serialising cannot fail.
    serde_json::to_string(&msg).unwrap_or_default()
}

/// Recent samples of `t_receive − t_server`; their minimum estimates the clock offset.
#[derive(Debug, Clone)]
pub struct ClockSync {
    samples: VecDeque<i64>,
    window: usize,
}

impl ClockSync {
    /// Keeps the last `window` samples (at least 1): at 10 waypoints a second, 64 is the last
    /// 6 s, long enough to see a quick message, short enough to follow a drifting clock.
    pub fn new(window: usize) -> Self {
        Self {
            samples: VecDeque::new(),
            window: window.max(1),
        }
    }

    /// A message stamped `server_ms` (server clock) arrived at `device_ms` (device clock).
    pub fn observe(&mut self, device_ms: i64, server_ms: f64) {
        if !server_ms.is_finite() {
            return;
        }
        if self.samples.len() == self.window {
            self.samples.pop_front();
        }
        self.samples.push_back(device_ms - server_ms.round() as i64);
    }

    /// The estimate of device clock − server clock [ms]; `None` before the first sample.
    pub fn estimate_ms(&self) -> Option<i64> {
        self.samples.iter().copied().min()
    }
}

/// A waypoint as a plan on the device clock, given `offset_ms` (device − server), and what
/// follows its end.
///
/// With a `plan`, its points, and after them the braking tail (a plan cut off by silence goes
/// on; one that stands at its end has a last segment at rest anyway). Without one (protocol
/// 1), the single point `(x, y)` to be reached one server tick (`tick_ms`) after the
/// waypoint's `t_ms`; after it the braking tail while the waypoint is `moving` (or says no
/// mode), else the trolley stands on the point: `arrived`, `blocked`, `idle` and `stopped`
/// waypoints come once and mean "stay there", and a tail would carry it past.
///
/// ```
/// use tillway::device::body::Tail;
/// use tillway::device::protocol::{WaypointMsg, plan_of};
/// let wp: WaypointMsg = serde_json::from_str(r#"{"seq":1,"t_ms":1200,"x":10.5,"y":3.2}"#).unwrap();
/// // 1200 ms on the server's clock + one 100 ms tick, on a clock 5000 ms ahead.
/// let (plan, tail) = plan_of(&wp, 5_000, 100);
/// assert_eq!((plan[0].t_ms, plan[0].x, plan[0].y), (6_300, 10.5, 3.2));
/// assert_eq!(tail, Tail::Brake);
/// ```
pub fn plan_of(wp: &WaypointMsg, offset_ms: i64, tick_ms: u64) -> (Vec<PlanPoint>, Tail) {
    let on_device = |t_ms: f64| t_ms.round() as i64 + offset_ms;
    match wp.plan.as_deref() {
        Some(points) if !points.is_empty() => {
            let plan = points
                .iter()
                .map(|q| PlanPoint {
                    t_ms: on_device(q.t_ms),
                    x: q.x,
                    y: q.y,
                })
                .collect();
            (plan, Tail::Brake)
        }
        _ => {
            let point = PlanPoint {
                t_ms: on_device(wp.t_ms) + tick_ms as i64,
                x: wp.x,
                y: wp.y,
            };
            let moving = wp.mode.as_deref().is_none_or(|m| m == "moving");
            let tail = if moving { Tail::Brake } else { Tail::Stand };
            (vec![point], tail)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_documented_server_message_is_read() {
        let cases = [
            r#"{"type":"phase","phase":"queued","till":2,"queue_position":3,"slot":2}"#,
            r#"{"type":"phase","phase":null}"#,
            r#"{"type":"waypoint","seq":12,"t_ms":1200,"t_us":1765629000123456,"x":10.5,"y":3.2,"speed_mps":1.0,"mode":"moving"}"#,
            r#"{"type":"call","till":2}"#,
            r#"{"type":"stop"}"#,
            r#"{"type":"resume"}"#,
            r#"{"type":"error","detail":"obstacle 0: radius_m must be above 0 and at most 5"}"#,
            r#"{"type":"clock","server_ms":123456}"#,
        ];
        for text in cases {
            let m = parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_ne!(m, FromServer::Unknown, "{text}");
        }
        assert_eq!(
            parse(r#"{"type":"phase","phase":"queued","till":2}"#).unwrap(),
            FromServer::Phase(PhaseView {
                phase: Some("queued".into()),
                till: Some(2),
                ..PhaseView::default()
            })
        );
    }

    #[test]
    fn every_server_example_of_api_yaml_is_read() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/api.yaml");
        let text = std::fs::read_to_string(path).expect("api.yaml");
        let doc: serde_json::Value = serde_yaml::from_str(&text).expect("api.yaml is YAML");
        let messages = doc["paths"]["/api/v1/trolleys/{n}/ws"]["get"]["x-websocket-messages"]
            .as_array()
            .expect("the trolley socket's messages");
        let mut n = 0;
        for m in messages.iter().filter(|m| m["direction"] == "server") {
            let example = m["example"].to_string();
            let parsed = parse(&example).unwrap_or_else(|e| panic!("{example}: {e}"));
            assert_ne!(parsed, FromServer::Unknown, "{example}");
            n += 1;
        }
        assert!(n >= 6, "only {n} server messages documented");
    }

    #[test]
    fn protocol_2_waypoints_carry_a_plan_and_an_offset() {
        let text = r#"{"type":"waypoint","seq":3,"t_ms":1000,"t_us":1,"x":1,"y":2,"speed_mps":1,
            "mode":"moving","clock_offset_ms":987654,
            "plan":[{"t_ms":1000,"x":1,"y":2},{"t_ms":1100,"x":1.1,"y":2}]}"#;
        let FromServer::Waypoint(wp) = parse(text).unwrap() else {
            panic!("not a waypoint");
        };
        assert_eq!(wp.clock_offset_ms, Some(987_654.0));
        let (plan, tail) = plan_of(&wp, 987_654, 100);
        assert_eq!(tail, Tail::Brake);
        assert_eq!(plan.len(), 2);
        assert_eq!(plan[0].t_ms, 988_654);
        assert_eq!(plan[1].t_ms, 988_754);
        assert_eq!(plan[1].x, 1.1);
    }

    #[test]
    fn a_protocol_1_waypoint_that_is_not_moving_stands() {
        for (mode, tail) in [
            ("moving", Tail::Brake),
            ("arrived", Tail::Stand),
            ("blocked", Tail::Stand),
            ("idle", Tail::Stand),
            ("stopped", Tail::Stand),
        ] {
            let text = format!(r#"{{"seq":1,"t_ms":0,"x":1,"y":2,"mode":"{mode}"}}"#);
            let wp: WaypointMsg = serde_json::from_str(&text).unwrap();
            assert_eq!(plan_of(&wp, 0, 100).1, tail, "{mode}");
        }
    }

    #[test]
    fn unknown_types_and_fields_are_ignored_and_garbage_refused() {
        assert_eq!(
            parse(r#"{"type":"weather","rain":true}"#).unwrap(),
            FromServer::Unknown
        );
        assert_eq!(
            parse(r#"{"type":"stop","why":"stale","extra":{"a":1}}"#).unwrap(),
            FromServer::Stop
        );
        for bad in ["", "[]", "{}", r#"{"type":"waypoint","x":1}"#, "not json"] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn poses_carry_t_ms_only_in_protocol_2() {
        let pose = PoseReport {
            t_ms: 987_700,
            x: 1.5,
            y: 2.0,
            heading_rad: 0.5,
            speed_mps: 0.25,
        };
        let v1: serde_json::Value = serde_json::from_str(&pose_text(&pose, Protocol::V1)).unwrap();
        assert_eq!(
            v1,
            serde_json::json!({"type":"pose","x":1.5,"y":2.0,"heading_rad":0.5,"speed_mps":0.25})
        );
        let v2: serde_json::Value = serde_json::from_str(&pose_text(&pose, Protocol::V2)).unwrap();
        assert_eq!(v2["t_ms"], 987_700);
        assert!(v2["t_ms"].is_i64());
    }

    #[test]
    fn the_clock_answer_echoes_server_ms_verbatim() {
        let FromServer::Clock { server_ms } =
            parse(r#"{"type":"clock","server_ms":4242}"#).unwrap()
        else {
            panic!("not a clock");
        };
        let v: serde_json::Value = serde_json::from_str(&clock_text(&server_ms, 991_896)).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"type":"clock","server_ms":4242,"device_ms":991_896})
        );
    }

    #[test]
    fn the_offset_estimate_is_the_quickest_recent_message() {
        let mut c = ClockSync::new(3);
        assert_eq!(c.estimate_ms(), None);
        // Offset 1000, delays 7, 2, 5 ms.
        c.observe(1_000 + 100 + 7, 100.0);
        c.observe(1_000 + 200 + 2, 200.0);
        c.observe(1_000 + 300 + 5, 300.0);
        assert_eq!(c.estimate_ms(), Some(1_002));
        // The quick one leaves the window.
        c.observe(1_000 + 400 + 4, 400.0);
        c.observe(1_000 + 500 + 6, 500.0);
        assert_eq!(c.estimate_ms(), Some(1_004));
    }

    #[test]
    fn protocols_parse_from_the_command_line() {
        assert_eq!("1".parse::<Protocol>(), Ok(Protocol::V1));
        assert_eq!("2".parse::<Protocol>(), Ok(Protocol::V2));
        assert!("3".parse::<Protocol>().is_err());
    }
}
