//! The simulated trolley's decisions: what its body does with each server message, which poses
//! it measures and sends, when its link goes down, and what it counts.
//!
//! PURE: no IO, no tokio. The device module's loop only gathers inputs (the time, a text frame, a
//! socket that opened or closed), calls a method here and carries out what it answers (texts to
//! send, a socket to drop), so every rule here is tested without a network.
//!
//! # Times
//! Every method takes `now_ms`, the *true* time: milliseconds since the device's epoch, the one
//! clock all devices of a test share. The device's own clock is `now_ms + clock_offset_ms`; the
//! body and every message use that one, as a real device only knows its own clock.

use serde::Serialize;

use super::body::{Body, BodyConfig, BodyError, PlanTaken, State, Vec2};
use super::link::{Link, LinkConfig, LinkError, Measured};
use super::protocol::{
    Button, ClockSync, FromServer, PhaseView, Protocol, WaypointMsg, button_text, clock_text,
    parse, plan_of, pose_text,
};

/// Samples of the clock estimate kept (see [`ClockSync::new`]).
pub const CLOCK_WINDOW: usize = 64;

/// Everything the simulated trolley is, but its address and token.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverConfig {
    /// Its body: limits, physics step, gain.
    pub body: BodyConfig,
    /// Its link: pose period, lag, noise, drops, disconnects.
    pub link: LinkConfig,
    /// What it sends.
    pub protocol: Protocol,
    /// Its clock's offset from the true time (and so from a server whose epoch is the true
    /// time's) [ms]; e.g. +987654.
    pub clock_offset_ms: i64,
    /// The server's planning tick: a protocol-1 waypoint is to be reached this long after its
    /// `t_ms` [ms] (default 100, `TILLWAY_TICK_MS`).
    pub tick_ms: u64,
    /// Seed of the noise, drops and disconnect jitter.
    pub seed: u64,
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            body: BodyConfig::default(),
            link: LinkConfig::default(),
            protocol: Protocol::default(),
            clock_offset_ms: 0,
            tick_ms: 100,
            seed: 0,
        }
    }
}

/// A setting the simulated trolley cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// A body setting.
    #[error(transparent)]
    Body(#[from] BodyError),
    /// A link setting.
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// One sample of the true trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrueSample {
    /// When [ms since the device's epoch, true time].
    pub t_ms: u64,
    /// East [m].
    pub x: f64,
    /// North [m].
    pub y: f64,
    /// East velocity [m/s].
    pub vx: f64,
    /// North velocity [m/s].
    pub vy: f64,
}

impl TrueSample {
    /// Speed [m/s].
    pub fn speed_mps(&self) -> f64 {
        self.vx.hypot(self.vy)
    }
}

/// What the simulated trolley counted since it started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Counters {
    /// Poses measured (every pose period).
    pub poses_measured: u64,
    /// Poses handed to an open socket.
    pub poses_sent: u64,
    /// Poses the link dropped on purpose (`drop_p`).
    pub poses_dropped: u64,
    /// Poses due while no socket was open (lost, as a real device's would be).
    pub poses_offline: u64,
    /// Waypoints received.
    pub waypoints: u64,
    /// Waypoints whose `seq` was skipped (the server's latest-wins channel replaced them).
    pub waypoints_skipped: u64,
    /// Waypoints ignored as stale: all in the past, or resent on connect before the device
    /// knew the server's clock.
    pub waypoints_stale: u64,
    /// Times a plan that still asked for motion ran out before the next waypoint came.
    pub plan_gaps: u64,
    /// `stop` messages received.
    pub stops: u64,
    /// `clock` messages answered (protocol 2).
    pub clock_answers: u64,
    /// `error` messages received.
    pub errors: u64,
    /// Text frames that were no message.
    pub unreadable: u64,
    /// Sockets opened.
    pub connects: u64,
    /// Sockets opened after the first.
    pub reconnects: u64,
    /// Connection attempts that failed.
    pub connect_failures: u64,
    /// Connection losses the link simulated (`disconnect_every_s`).
    pub disconnects: u64,
    /// Button presses sent.
    pub buttons_sent: u64,
}

/// The simulated trolley, without its socket.
#[derive(Debug, Clone)]
pub struct Driver {
    cfg: DriverConfig,
    body: Body,
    link: Link,
    sync: ClockSync,
    counters: Counters,
    phase: Option<PhaseView>,
    called: Option<u64>,
    last_error: Option<String>,
    /// The next pose measurement [true ms].
    next_pose_ms: u64,
    /// The next simulated connection loss [true ms].
    next_loss_ms: Option<u64>,
    /// Whether a socket is open, and whether its first waypoint is still to come (the server
    /// resends its latest waypoint on connect, which may be old).
    connected: bool,
    first_waypoint: bool,
    last_seq: Option<u64>,
    /// The last waypoint, as it came.
    last_waypoint: Option<WaypointMsg>,
    /// Buttons pressed and not sent yet: a press while no socket is open waits for the next.
    pressed: Vec<Button>,
}

impl Driver {
    /// A trolley at rest at `start` [m] at true time `now_ms`.
    pub fn new(cfg: DriverConfig, start: Vec2, now_ms: u64) -> Result<Self, ConfigError> {
        let body = Body::new(cfg.body, now_ms as i64 + cfg.clock_offset_ms, start)?;
        let mut link = Link::new(cfg.link, cfg.seed)?;
        let next_loss_ms = link.next_disconnect_ms(now_ms);
        Ok(Self {
            cfg,
            body,
            link,
            sync: ClockSync::new(CLOCK_WINDOW),
            counters: Counters::default(),
            phase: None,
            called: None,
            last_error: None,
            next_pose_ms: now_ms + cfg.link.pose_period_ms,
            next_loss_ms,
            connected: false,
            first_waypoint: true,
            last_seq: None,
            last_waypoint: None,
            pressed: Vec::new(),
        })
    }

    /// A button pressed: its message goes out with the next [`Driver::outgoing`] on an open
    /// socket (kept until one is open: a button is not lost as a pose would be).
    pub fn press(&mut self, button: Button) {
        self.pressed.push(button);
    }

    /// Its settings.
    pub fn config(&self) -> &DriverConfig {
        &self.cfg
    }

    /// The device clock at true time `now_ms` [ms].
    pub fn device_ms(&self, now_ms: u64) -> i64 {
        now_ms as i64 + self.cfg.clock_offset_ms
    }

    fn sample(&self, s: &State) -> TrueSample {
        TrueSample {
            t_ms: (s.t_ms - self.cfg.clock_offset_ms).max(0) as u64,
            x: s.p.x,
            y: s.p.y,
            vx: s.v.x,
            vy: s.v.y,
        }
    }

    /// Its true state now (as of its last physics step).
    pub fn latest(&self) -> TrueSample {
        self.sample(&self.body.state())
    }

    /// What it counted so far.
    pub fn counters(&self) -> Counters {
        Counters {
            plan_gaps: self.body.plan_gaps(),
            ..self.counters
        }
    }

    /// Its trip, as the last `phase` message said.
    pub fn phase(&self) -> Option<&PhaseView> {
        self.phase.as_ref()
    }

    /// The till it was last called to.
    pub fn called(&self) -> Option<u64> {
        self.called
    }

    /// The last `error` the server sent, or why the last connection failed.
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    /// The last waypoint the server sent, as it came (its plan and clock offset too).
    pub fn last_waypoint(&self) -> Option<&WaypointMsg> {
        self.last_waypoint.as_ref()
    }

    /// Whether it was told to stop (and not yet to resume).
    pub fn is_stopped(&self) -> bool {
        self.body.is_stopped()
    }

    /// Its body (plan, reference, state).
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// Runs the physics up to true time `now_ms`, measuring a pose every pose period; the true
    /// states of the steps taken.
    pub fn advance(&mut self, now_ms: u64) -> Vec<TrueSample> {
        let states = self.body.advance_to(self.device_ms(now_ms));
        let mut out = Vec::with_capacity(states.len());
        for s in &states {
            let sample = self.sample(s);
            if sample.t_ms >= self.next_pose_ms {
                self.counters.poses_measured += 1;
                if self.link.measure(sample.t_ms, s.t_ms, s.p, s.v) == Measured::Dropped {
                    self.counters.poses_dropped += 1;
                }
                let period = self.cfg.link.pose_period_ms;
                self.next_pose_ms += period;
                if self.next_pose_ms <= sample.t_ms {
                    // Far behind (a stalled host): measure from now on, do not burst.
                    self.next_pose_ms = sample.t_ms + period;
                }
            }
            out.push(sample);
        }
        out
    }

    /// The pose messages due by `now_ms`, to send now if a socket is open (counted as lost if
    /// not), then the buttons pressed since the last call.
    pub fn outgoing(&mut self, now_ms: u64) -> Vec<String> {
        let due = self.link.due(now_ms);
        if !self.connected {
            self.counters.poses_offline += due.len() as u64;
            return Vec::new();
        }
        self.counters.poses_sent += due.len() as u64;
        self.counters.buttons_sent += self.pressed.len() as u64;
        due.iter()
            .map(|p| pose_text(p, self.cfg.protocol))
            .chain(self.pressed.drain(..).map(button_text))
            .collect()
    }

    /// A pose text that could not be handed to the socket after all.
    pub fn unsent(&mut self) {
        self.counters.poses_sent = self.counters.poses_sent.saturating_sub(1);
        self.counters.poses_offline += 1;
    }

    /// Whether a simulated connection loss starts at `now_ms`; `Some(until_ms)`: drop the
    /// socket and open none before then.
    pub fn loss_due(&mut self, now_ms: u64) -> Option<u64> {
        let at = self.next_loss_ms?;
        if now_ms < at {
            return None;
        }
        let until = now_ms + self.cfg.link.disconnect_ms;
        self.next_loss_ms = self.link.next_disconnect_ms(until);
        self.counters.disconnects += 1;
        Some(until)
    }

    /// A socket opened.
    pub fn connected(&mut self) {
        self.connected = true;
        self.first_waypoint = true;
        self.last_seq = None;
        self.counters.connects += 1;
        if self.counters.connects > 1 {
            self.counters.reconnects += 1;
        }
    }

    /// The socket closed (either side), or was dropped for a simulated loss.
    pub fn disconnected(&mut self) {
        self.connected = false;
    }

    /// A connection attempt failed, and why.
    pub fn connect_failed(&mut self, why: String) {
        self.counters.connect_failures += 1;
        self.last_error = Some(why);
    }

    /// Whether a socket is open.
    pub fn is_connected(&self) -> bool {
        self.connected
    }

    /// A text frame from the server at true time `now_ms`; the texts to answer with.
    pub fn on_text(&mut self, now_ms: u64, text: &str) -> Vec<String> {
        let device_ms = self.device_ms(now_ms);
        let msg = match parse(text) {
            Ok(m) => m,
            Err(_) => {
                self.counters.unreadable += 1;
                return Vec::new();
            }
        };
        match msg {
            FromServer::Phase(p) => self.phase = Some(p),
            FromServer::Waypoint(wp) => {
                self.on_waypoint(device_ms, &wp);
                self.last_waypoint = Some(wp);
            }
            FromServer::Call { till } => self.called = till,
            FromServer::Stop => {
                self.counters.stops += 1;
                self.body.stop();
            }
            FromServer::Resume => self.body.resume(),
            FromServer::Error { detail } => {
                self.counters.errors += 1;
                self.last_error = Some(detail);
            }
            FromServer::Clock { server_ms } => {
                if let Some(t) = server_ms.as_f64() {
                    self.sync.observe(device_ms, t);
                }
                if self.cfg.protocol == Protocol::V2 {
                    self.counters.clock_answers += 1;
                    return vec![clock_text(&server_ms, device_ms)];
                }
            }
            FromServer::Unknown => {}
        }
        Vec::new()
    }

    fn on_waypoint(&mut self, device_ms: i64, wp: &WaypointMsg) {
        self.counters.waypoints += 1;
        if let (Some(seq), Some(last)) = (wp.seq, self.last_seq)
            && seq > last + 1
        {
            self.counters.waypoints_skipped += seq - last - 1;
        }
        self.last_seq = wp.seq.or(self.last_seq);
        // The first waypoint on a socket is the server's latest, perhaps from before the device
        // connected (where the server's own simulation had the trolley): not a clock sample, and
        // only used when the device already knows the clock to tell whether it is fresh.
        let first = std::mem::replace(&mut self.first_waypoint, false);
        if !first {
            self.sync.observe(device_ms, wp.t_ms);
        }
        let offset = wp
            .clock_offset_ms
            .map(|o| o.round() as i64)
            .or(self.sync.estimate_ms());
        let Some(offset) = offset else {
            self.counters.waypoints_stale += 1;
            return;
        };
        let (plan, tail) = plan_of(wp, offset, self.cfg.tick_ms);
        if self.body.set_plan(&plan, tail) == PlanTaken::Stale {
            self.counters.waypoints_stale += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn driver(cfg: DriverConfig) -> Driver {
        Driver::new(cfg, Vec2::new(5.0, 5.0), 0).expect("valid settings")
    }

    fn wp(seq: u64, t_ms: u64, x: f64, y: f64) -> String {
        serde_json::json!({"type": "waypoint", "seq": seq, "t_ms": t_ms, "t_us": 0, "x": x,
            "y": y, "speed_mps": 1.0, "mode": "moving"})
        .to_string()
    }

    #[test]
    fn protocol_1_follows_waypoints_one_tick_ahead() {
        // A server with the same epoch; the device clock 987654 ms ahead of it.
        let mut d = driver(DriverConfig {
            protocol: Protocol::V1,
            clock_offset_ms: 987_654,
            ..DriverConfig::default()
        });
        d.connected();
        // The first waypoint of a socket is resent state: ignored without a known clock.
        assert!(d.on_text(0, &wp(1, 0, 40.0, 40.0)).is_empty());
        assert_eq!(d.counters().waypoints_stale, 1);
        // Then one every 100 ms, 0.1 m further east each, received 3 ms after planning.
        let mut out = Vec::new();
        for k in 1..60u64 {
            let t = 100 * k;
            d.advance(t + 3);
            d.on_text(t + 3, &wp(1 + k, t, 5.0 + 0.1 * k as f64, 5.0));
            out.extend(d.outgoing(t + 3));
        }
        d.advance(6_200);
        let s = d.latest();
        // The last waypoint (planned at 5.9 s) put it at 10.9 m a tick after it arrived, at
        // 6.003 s; from there its plan's tail runs on at 1 m/s, braking: about 11.0 m at 6.2 s.
        assert!((s.x - 11.0).abs() < 0.2, "{s:?}");
        assert!(s.y == 5.0);
        let c = d.counters();
        assert_eq!(
            (c.waypoints, c.waypoints_stale, c.waypoints_skipped),
            (60, 1, 0)
        );
        // Protocol 1: no t_ms in any pose.
        assert!(!out.is_empty());
        for text in &out {
            let v: serde_json::Value = serde_json::from_str(text).unwrap();
            assert_eq!(v["type"], "pose");
            assert!(v.get("t_ms").is_none(), "{text}");
        }
    }

    #[test]
    fn protocol_2_answers_the_clock_and_stamps_poses_with_the_device_clock() {
        let mut d = driver(DriverConfig {
            clock_offset_ms: 987_654,
            ..DriverConfig::default()
        });
        d.connected();
        let answer = d.on_text(250, r#"{"type":"clock","server_ms":250}"#);
        assert_eq!(answer.len(), 1);
        let v: serde_json::Value = serde_json::from_str(&answer[0]).unwrap();
        assert_eq!(
            v,
            serde_json::json!({"type": "clock", "server_ms": 250, "device_ms": 987_904})
        );
        d.advance(1_000);
        let poses = d.outgoing(1_000);
        assert_eq!(poses.len(), 10, "one every 100 ms");
        let v: serde_json::Value = serde_json::from_str(&poses[2]).unwrap();
        assert_eq!(v["t_ms"], 987_654 + 300);
        assert_eq!(d.counters().clock_answers, 1);
    }

    #[test]
    fn protocol_2_plans_use_the_servers_offset() {
        let mut d = driver(DriverConfig {
            clock_offset_ms: 987_654,
            ..DriverConfig::default()
        });
        d.connected();
        d.advance(1_000);
        // The first waypoint carries the offset: it is used at once.
        let plan: Vec<serde_json::Value> = (0..=15)
            .map(|i| serde_json::json!({"t_ms": 1_000 + 100 * i, "x": 5.0 + 0.05 * i as f64, "y": 5.0}))
            .collect();
        let msg = serde_json::json!({"type": "waypoint", "seq": 9, "t_ms": 1_000, "t_us": 0,
            "x": 5.0, "y": 5.0, "speed_mps": 0.5, "mode": "moving", "clock_offset_ms": 987_654,
            "plan": plan});
        d.on_text(1_000, &msg.to_string());
        assert_eq!(d.counters().waypoints_stale, 0);
        // 0.5 m/s east; at 2.0 s the plan says 5.5 m (less the start-up lag of ~0.08 m).
        d.advance(2_000);
        let s = d.latest();
        assert!((s.x - 5.5).abs() < 0.1, "{s:?}");
        let first = d.body().plan()[0];
        assert_eq!(first.t_ms, 988_654);
    }

    #[test]
    fn a_button_pressed_offline_is_sent_once_a_socket_opens() {
        let mut d = driver(DriverConfig::default());
        d.press(Button::Collected);
        assert!(d.outgoing(0).is_empty(), "no socket yet");
        d.connected();
        let out = d.outgoing(1);
        assert_eq!(
            out,
            vec![r#"{"type":"button","button":"collected"}"#.to_owned()]
        );
        assert_eq!(d.counters().buttons_sent, 1);
        assert!(d.outgoing(2).is_empty(), "sent once");
    }

    #[test]
    fn stop_and_resume_come_through() {
        let mut d = driver(DriverConfig::default());
        d.connected();
        d.on_text(0, r#"{"type":"stop"}"#);
        assert!(d.is_stopped());
        d.on_text(0, r#"{"type":"resume"}"#);
        assert!(!d.is_stopped());
        d.on_text(0, r#"{"type":"phase","phase":"to_queue","till":1}"#);
        assert_eq!(d.phase().and_then(|p| p.phase.as_deref()), Some("to_queue"));
        d.on_text(0, r#"{"type":"error","detail":"nope"}"#);
        d.on_text(0, "garbage");
        d.on_text(0, r#"{"type":"surprise"}"#);
        let c = d.counters();
        assert_eq!((c.stops, c.errors, c.unreadable), (1, 1, 1));
        assert_eq!(d.last_error(), Some("nope"));
    }

    #[test]
    fn offline_it_follows_its_last_plan_brakes_and_ignores_the_resent_waypoint() {
        let mut d = driver(DriverConfig {
            protocol: Protocol::V1,
            ..DriverConfig::default()
        });
        d.connected();
        for k in 0..50u64 {
            let t = 100 * k;
            d.advance(t + 2);
            d.on_text(t + 2, &wp(k + 1, t, 5.0 + 0.1 * k as f64, 5.0));
        }
        // The link goes: it drives the last waypoint out (9.9 m at 5.0 s) and brakes from
        // 1 m/s at 1.5 m/s² to rest a third of a metre on.
        d.disconnected();
        d.advance(8_000);
        let rest = d.latest();
        assert!(rest.speed_mps() < 1e-3, "{rest:?}");
        assert!((rest.x - (9.9 + 1.0 / 3.0)).abs() < 0.02, "{rest:?}");
        // Back on a new socket, the server resends its latest waypoint: old, so ignored.
        let before = d.body().plan().to_vec();
        d.connected();
        d.on_text(8_001, &wp(50, 4_900, 9.9, 5.0));
        assert_eq!(d.body().plan(), &before[..]);
        let c = d.counters();
        assert_eq!((c.connects, c.reconnects, c.waypoints_stale), (2, 1, 2));
        assert_eq!(c.plan_gaps, 1);
    }

    #[test]
    fn skipped_seqs_are_counted() {
        let mut d = driver(DriverConfig::default());
        d.connected();
        for (seq, t) in [(1, 0), (2, 100), (5, 200)] {
            d.on_text(t + 1, &wp(seq, t, 5.0, 5.0));
        }
        assert_eq!(d.counters().waypoints_skipped, 2);
    }

    #[test]
    fn offline_poses_are_lost_and_losses_are_scheduled() {
        let mut d = driver(DriverConfig {
            link: LinkConfig {
                disconnect_every_s: 2.0,
                disconnect_ms: 300,
                ..LinkConfig::default()
            },
            ..DriverConfig::default()
        });
        d.advance(500);
        assert!(d.outgoing(500).is_empty());
        assert_eq!(d.counters().poses_offline, 5);
        let mut losses = Vec::new();
        for t in (0..60_000).step_by(10) {
            if let Some(until) = d.loss_due(t) {
                assert_eq!(until, t + 300);
                losses.push(t);
            }
        }
        // Every 1–3 s: between 20 and 60 in a minute.
        assert!((15..=60).contains(&losses.len()), "{losses:?}");
        assert_eq!(d.counters().disconnects, losses.len() as u64);
    }
}
