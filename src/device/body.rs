//! The simulated trolley's body and its tracking controller: where it truly is, how fast it truly
//! goes, and how it follows the server's timed plan without ever breaking its limits.
//!
//! PURE: no IO, no tokio, no clock of its own. The caller steps it ([`Body::step`]) at the fixed
//! physics step; every time here is the device's own clock [ms]. Units: metres, seconds, m/s,
//! m/s². Frame: the store's (x east, y north; see `geometry`).
//!
//! # The model
//! State: true position `p` [m] and velocity `v` [m/s]. One physics step of `dt` (10 ms by
//! default) changes the velocity to `v'` and moves the body by the mean of the two (exact for a
//! constant acceleration over the step):
//! ```text
//! |v'| ≤ v_max
//! |v' − v| ≤ a·dt         a = a_brake if |v'| < |v| (slowing), else a_acc
//! p' = p + ½·(v + v')·dt
//! ```
//!
//! # The reference
//! The plan is a list of timed points. Between two points the reference `r(t)` runs straight at
//! constant speed; after the last one it goes on with the last segment's velocity `v_end` and
//! brakes at `a_brake` to rest (a real trolley told nothing more overshoots by
//! `|v_end|²/(2·a_brake)`; PHYSICS.md):
//! ```text
//! r(t) = p_end + v̂_end·(s·τ − ½·a_brake·τ²),   τ = t − t_end ≤ s/a_brake,   s = |v_end|
//! r(t) = p_end + v̂_end·s²/(2·a_brake)           afterwards (at rest)
//! ```
//! A plan that says the trolley stands at its end ([`Tail::Stand`]) holds `r(t) = p_end`
//! instead. A new plan whose first point lies ahead in time is joined to the old reference at the
//! present, so the reference never jumps and a short gap in messages is ridden through on the
//! old plan's tail.
//!
//! # The controller
//! Feed-forward of the plan's velocity over the next step plus a proportional correction of the
//! position error `e = r(t) − p`, capped so the body can always brake out of it:
//! ```text
//! v_ff  = (r(t + dt) − r(t)) / dt
//! v_cmd = v_ff + ê·min(k·|e|, √(2·a_brake·|e|))
//! ```
//! then held to the limits above ([`limit`]). With the plan's velocity fed forward the body is
//! where the plan says *when* the plan says, which is what the server coordinates trolleys and
//! people by; the correction alone (a first-order loop, `ė = −k·e`) removes what the limits or a
//! late start left. The square-root cap is the braking curve: closing an error `|e|` at
//! `√(2·a_brake·|e|)` needs at most `a_brake` to come to rest on it, so catching up never
//! overshoots.
//!
//! Rejected: pure pursuit (chase a point a look-ahead distance along the path). It follows the
//! *shape* of the path at a speed of its own and throws the plan's timing away, so a trolley
//! would be on the path but not where the server expects it to be at that time; it also cuts
//! corners by about the look-ahead distance. The plan here is already timed, so tracking the
//! time-parameterised reference is both simpler and closer to what the server meant.

use nalgebra::Vector2;

/// A 2-D vector of the store frame [m or m/s].
pub type Vec2 = Vector2<f64>;

/// Slower than this the body counts as standing [m/s]: far below any speed it is commanded.
pub const AT_REST_MPS: f64 = 1e-3;

/// A plan that ends faster than this still asked for motion: running out of it is a gap [m/s].
pub const GAP_MPS: f64 = 0.05;

/// What the body can do. Every limit is a finite number above 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Top speed `v_max` [m/s].
    pub max_speed_mps: f64,
    /// Acceleration limit `a_acc` [m/s²].
    pub accel_mps2: f64,
    /// Braking limit `a_brake` [m/s²].
    pub brake_mps2: f64,
}

impl Default for Limits {
    /// 1.2 m/s, 1.5 m/s² either way: a loaded trolley (PHYSICS.md: it tips or slides past
    /// about 1–2 m/s²).
    fn default() -> Self {
        Self {
            max_speed_mps: 1.2,
            accel_mps2: 1.5,
            brake_mps2: 1.5,
        }
    }
}

/// The body's limits, its physics step and its controller gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyConfig {
    /// What the body can do.
    pub limits: Limits,
    /// The fixed physics step `dt` [ms] (default 10).
    pub step_ms: u32,
    /// The position gain `k` [1/s] (default 2: an error halves in about 0.35 s).
    pub gain_per_s: f64,
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            limits: Limits::default(),
            step_ms: 10,
            gain_per_s: 2.0,
        }
    }
}

/// A setting the body cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} must be a finite number above 0, not {value}")]
pub struct BodyError {
    /// The setting.
    pub name: &'static str,
    /// What it was.
    pub value: f64,
}

impl BodyConfig {
    /// Every limit, the step and the gain finite and above 0.
    pub fn validate(&self) -> Result<(), BodyError> {
        let l = &self.limits;
        for (name, value) in [
            ("max_speed_mps", l.max_speed_mps),
            ("accel_mps2", l.accel_mps2),
            ("brake_mps2", l.brake_mps2),
            ("step_ms", f64::from(self.step_ms)),
            ("gain_per_s", self.gain_per_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(BodyError { name, value });
            }
        }
        Ok(())
    }

    /// The physics step [s].
    pub fn dt_s(&self) -> f64 {
        f64::from(self.step_ms) / 1_000.0
    }
}

/// One timed point of a plan, on the device's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanPoint {
    /// When to be there [ms, device clock].
    pub t_ms: i64,
    /// East [m].
    pub x: f64,
    /// North [m].
    pub y: f64,
}

impl PlanPoint {
    fn at(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }
}

/// How the reference goes on after a plan's last point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tail {
    /// On at the last segment's velocity, braking at `a_brake` to rest: the plan was cut off
    /// where the messages stopped, not finished (see the module doc).
    #[default]
    Brake,
    /// Standing at the last point: the server said the trolley stands there (a protocol-1
    /// waypoint that is not `moving`: arrived, blocked, idle, stopped).
    Stand,
}

/// What [`Body::set_plan`] did with a plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanTaken {
    /// It is the plan now.
    Taken,
    /// Ignored: all of it lies in the past (a waypoint resent on reconnect, say).
    Stale,
    /// Ignored: the body is stopped until `resume`.
    Stopped,
    /// Ignored: no usable point in it.
    Empty,
}

/// The true state after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// When [ms, device clock].
    pub t_ms: i64,
    /// True position [m].
    pub p: Vec2,
    /// True velocity [m/s].
    pub v: Vec2,
}

/// The trolley's body, its plan and its controller.
#[derive(Debug, Clone)]
pub struct Body {
    cfg: BodyConfig,
    t_ms: i64,
    p: Vec2,
    v: Vec2,
    /// Strictly increasing in time; empty: no plan (brake to rest where it is).
    plan: Vec<PlanPoint>,
    tail: Tail,
    stopped: bool,
    /// Whether the present is past the plan's last point, once counted.
    ran_out: bool,
    gaps: u64,
}

impl Body {
    /// A body at rest at `p` at device time `t_ms`, without a plan.
    pub fn new(cfg: BodyConfig, t_ms: i64, p: Vec2) -> Result<Self, BodyError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            t_ms,
            p,
            v: Vec2::zeros(),
            plan: Vec::new(),
            tail: Tail::Brake,
            stopped: false,
            ran_out: false,
            gaps: 0,
        })
    }

    /// Its settings.
    pub fn config(&self) -> &BodyConfig {
        &self.cfg
    }

    /// The time of its state [ms, device clock].
    pub fn t_ms(&self) -> i64 {
        self.t_ms
    }

    /// Its true state now.
    pub fn state(&self) -> State {
        State {
            t_ms: self.t_ms,
            p: self.p,
            v: self.v,
        }
    }

    /// Whether it was told to stop (and not yet to resume).
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// How often a plan that still asked for motion ran out before the next one came.
    pub fn plan_gaps(&self) -> u64 {
        self.gaps
    }

    /// The plan it follows (device clock).
    pub fn plan(&self) -> &[PlanPoint] {
        &self.plan
    }

    /// Follow `points` (device clock) from now on, and after the last one `tail`.
    ///
    /// Points that are not later than the one before, or not finite, are left out. A plan that
    /// starts in the future is joined to the present reference (or, without a plan, to where the
    /// body is), so the reference stays continuous. A plan that ends before now is
    /// [`PlanTaken::Stale`] and changes nothing.
    pub fn set_plan(&mut self, points: &[PlanPoint], tail: Tail) -> PlanTaken {
        if self.stopped {
            return PlanTaken::Stopped;
        }
        let mut clean: Vec<PlanPoint> = Vec::with_capacity(points.len() + 1);
        for q in points {
            let later = clean.last().is_none_or(|l| q.t_ms > l.t_ms);
            if later && q.x.is_finite() && q.y.is_finite() {
                clean.push(*q);
            }
        }
        let (Some(first), Some(last)) = (clean.first().copied(), clean.last().copied()) else {
            return PlanTaken::Empty;
        };
        if last.t_ms < self.t_ms {
            return PlanTaken::Stale;
        }
        if first.t_ms > self.t_ms {
            let here = self.reference(self.t_ms).unwrap_or(self.p);
            clean.insert(
                0,
                PlanPoint {
                    t_ms: self.t_ms,
                    x: here.x,
                    y: here.y,
                },
            );
        }
        self.plan = clean;
        self.tail = tail;
        self.ran_out = false;
        PlanTaken::Taken
    }

    /// `stop`: brake to rest at once and stay there, whatever plan comes, until [`Body::resume`].
    pub fn stop(&mut self) {
        self.stopped = true;
        self.plan.clear();
    }

    /// `resume`: take plans again (it stays at rest until one comes).
    pub fn resume(&mut self) {
        self.stopped = false;
    }

    /// The reference position `r(t)` [m] (see the module doc); `None` without a plan.
    pub fn reference(&self, t_ms: i64) -> Option<Vec2> {
        let first = self.plan.first()?;
        if t_ms <= first.t_ms {
            return Some(first.at());
        }
        if let Some(w) = self.plan.windows(2).find(|w| t_ms < w[1].t_ms) {
            let span = (w[1].t_ms - w[0].t_ms) as f64;
            let f = (t_ms - w[0].t_ms) as f64 / span;
            return Some(w[0].at() + (w[1].at() - w[0].at()) * f);
        }
        let (end, v_end) = self.end();
        let s = v_end.norm();
        if s <= AT_REST_MPS {
            return Some(end.at());
        }
        let a = self.cfg.limits.brake_mps2;
        let tau = ((t_ms - end.t_ms) as f64 / 1_000.0).min(s / a);
        Some(end.at() + v_end * ((tau - 0.5 * a * tau * tau / s).max(0.0)))
    }

    /// The plan's last point and the velocity it goes on with: its last segment's (0 for a
    /// one-point plan, or one that stands at its end).
    fn end(&self) -> (PlanPoint, Vec2) {
        let n = self.plan.len();
        let end = self.plan[n - 1];
        if n < 2 || self.tail == Tail::Stand {
            return (end, Vec2::zeros());
        }
        let prev = self.plan[n - 2];
        let span_s = (end.t_ms - prev.t_ms) as f64 / 1_000.0;
        (end, (end.at() - prev.at()) / span_s)
    }

    /// The velocity the controller asks for now (before the limits) [m/s].
    pub fn command(&self) -> Vec2 {
        if self.stopped {
            return Vec2::zeros();
        }
        let step = i64::from(self.cfg.step_ms);
        let (Some(r), Some(r_next)) = (self.reference(self.t_ms), self.reference(self.t_ms + step))
        else {
            return Vec2::zeros();
        };
        let v_ff = (r_next - r) / self.cfg.dt_s();
        let e = r - self.p;
        let d = e.norm();
        if d <= 1e-9 {
            return v_ff;
        }
        let closing = (self.cfg.gain_per_s * d).min((2.0 * self.cfg.limits.brake_mps2 * d).sqrt());
        v_ff + e * (closing / d)
    }

    /// One physics step: the controller's command held to the limits, then the move.
    pub fn step(&mut self) -> State {
        let dt = self.cfg.dt_s();
        let v_new = limit(self.v, self.command(), &self.cfg.limits, dt);
        self.p += (self.v + v_new) * (0.5 * dt);
        self.v = v_new;
        self.t_ms += i64::from(self.cfg.step_ms);
        if let Some(last) = self.plan.last()
            && self.t_ms > last.t_ms
            && !self.ran_out
        {
            self.ran_out = true;
            if self.end().1.norm() > GAP_MPS {
                self.gaps += 1;
            }
        }
        self.state()
    }

    /// Steps until its time reaches `t_ms` (a step that would pass it is not taken); the states.
    pub fn advance_to(&mut self, t_ms: i64) -> Vec<State> {
        let step = i64::from(self.cfg.step_ms);
        let mut out = Vec::new();
        while self.t_ms + step <= t_ms {
            out.push(self.step());
        }
        out
    }
}

/// The drivable velocity nearest to `want`, one step of `dt_s` after `v0` [m/s].
///
/// # Formula
/// ```text
/// w  = want·min(1, v_max/|want|)                     (top speed)
/// v' = v0 + (w − v0)·min(1, a·dt/|w − v0|)           a = a_brake if |w| < |v0|, else a_acc
/// ```
/// and when the result's own class differs (slower than `v0` though `a_acc` was used, with
/// `a_acc > a_brake`), the same with `min(a_acc, a_brake)`, which keeps either limit. `v'` lies
/// between `v0` and `w`, so `|v'| ≤ max(|v0|, v_max)`; a `v0` over the top speed is braked
/// towards it.
///
/// ```
/// use tillway::device::body::{Limits, Vec2, limit};
/// let l = Limits { max_speed_mps: 1.2, accel_mps2: 1.5, brake_mps2: 3.0 };
/// // From rest, asked for 1 m/s east: 1.5 m/s² × 0.01 s = 0.015 m/s east.
/// let v = limit(Vec2::zeros(), Vec2::new(1.0, 0.0), &l, 0.01);
/// assert!((v.x - 0.015).abs() < 1e-12 && v.y == 0.0);
/// // From 1 m/s, asked to stop: 3 m/s² × 0.01 s = 0.03 m/s slower.
/// let v = limit(Vec2::new(1.0, 0.0), Vec2::zeros(), &l, 0.01);
/// assert!((v.x - 0.97).abs() < 1e-12);
/// ```
pub fn limit(v0: Vec2, want: Vec2, l: &Limits, dt_s: f64) -> Vec2 {
    let w = cap_norm(want, l.max_speed_mps);
    let toward = |a: f64| v0 + cap_norm(w - v0, a * dt_s);
    let s0 = v0.norm();
    let first = if w.norm() < s0 {
        l.brake_mps2
    } else {
        l.accel_mps2
    };
    let v = toward(first);
    let slowing = v.norm() < s0;
    let allowed = if slowing { l.brake_mps2 } else { l.accel_mps2 };
    if first <= allowed {
        v
    } else {
        toward(l.accel_mps2.min(l.brake_mps2))
    }
}

/// `v` shortened to at most `max` long.
fn cap_norm(v: Vec2, max: f64) -> Vec2 {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIMITS: Limits = Limits {
        max_speed_mps: 1.2,
        accel_mps2: 1.5,
        brake_mps2: 1.5,
    };

    fn body(limits: Limits, at: Vec2) -> Body {
        let cfg = BodyConfig {
            limits,
            ..BodyConfig::default()
        };
        Body::new(cfg, 0, at).expect("valid limits")
    }

    /// The limits hold between two consecutive states (with float slack).
    fn keeps_limits(l: &Limits, dt: f64, a: &State, b: &State) -> Result<(), String> {
        let (s0, s1) = (a.v.norm(), b.v.norm());
        let lim = if s1 < s0 { l.brake_mps2 } else { l.accel_mps2 };
        let dv = (b.v - a.v).norm();
        if s1 > l.max_speed_mps + 1e-9 {
            return Err(format!(
                "{s1} m/s over {} at {} ms",
                l.max_speed_mps, b.t_ms
            ));
        }
        if dv > lim * dt + 1e-9 {
            return Err(format!(
                "|Δv| {dv} over {} at {} ms ({s0} → {s1} m/s)",
                lim * dt,
                b.t_ms
            ));
        }
        Ok(())
    }

    /// Plans as the server sends them: every `every_ms` a waypoint carrying the next
    /// `horizon_ms` of `path(t)` (seconds → metres) in points 100 ms apart.
    fn drive(
        b: &mut Body,
        path: impl Fn(f64) -> Vec2,
        until_ms: i64,
        every_ms: i64,
        horizon_ms: i64,
    ) -> Vec<State> {
        let mut states = vec![b.state()];
        let mut next_plan = 0;
        while b.t_ms() < until_ms {
            if b.t_ms() >= next_plan {
                let t0 = b.t_ms();
                let pts: Vec<PlanPoint> = (0..=horizon_ms / 100)
                    .map(|i| {
                        let t = t0 + 100 * i;
                        let p = path(t as f64 / 1_000.0);
                        PlanPoint {
                            t_ms: t,
                            x: p.x,
                            y: p.y,
                        }
                    })
                    .collect();
                b.set_plan(&pts, Tail::Brake);
                next_plan += every_ms;
            }
            states.push(b.step());
        }
        states
    }

    fn worst_error(states: &[State], path: impl Fn(f64) -> Vec2, from_ms: i64) -> f64 {
        states
            .iter()
            .filter(|s| s.t_ms >= from_ms)
            .map(|s| (s.p - path(s.t_ms as f64 / 1_000.0)).norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn limits_must_be_positive_and_finite() {
        let bad = |l: Limits| {
            BodyConfig {
                limits: l,
                ..BodyConfig::default()
            }
            .validate()
        };
        assert!(bad(LIMITS).is_ok());
        let e = bad(Limits {
            brake_mps2: 0.0,
            ..LIMITS
        })
        .unwrap_err();
        assert_eq!(e.name, "brake_mps2");
        assert!(
            bad(Limits {
                max_speed_mps: f64::NAN,
                ..LIMITS
            })
            .is_err()
        );
        assert!(
            bad(Limits {
                accel_mps2: f64::INFINITY,
                ..LIMITS
            })
            .is_err()
        );
    }

    #[test]
    fn tracks_a_straight_plan_within_a_few_cm() {
        // 0.8 m/s east from rest at the plan's start: the limits cost a short lag at first.
        let path = |t: f64| Vec2::new(2.0 + 0.8 * t, 3.0);
        let mut b = body(LIMITS, path(0.0));
        let states = drive(&mut b, path, 10_000, 100, 1_500);
        let err = worst_error(&states, path, 3_000);
        assert!(err < 0.01, "steady-state error {err} m");
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
    }

    #[test]
    fn tracks_a_curved_plan_within_a_few_cm() {
        // A circle of 3 m at 1 m/s: 0.33 m/s² across the motion, well inside the limits.
        let (c, r, w) = (Vec2::new(10.0, 10.0), 3.0, 1.0 / 3.0);
        let path = move |t: f64| c + Vec2::new((w * t).cos(), (w * t).sin()) * r;
        let mut b = body(LIMITS, path(0.0));
        let states = drive(&mut b, path, 20_000, 100, 1_500);
        let err = worst_error(&states, path, 4_000);
        assert!(err < 0.02, "steady-state error {err} m");
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
    }

    #[test]
    fn rides_through_a_short_gap_and_stops_after_a_long_one() {
        // Plans of 1.5 s; a gap of 1 s is covered by the last one.
        let path = |t: f64| Vec2::new(0.8 * t, 0.0);
        let mut b = body(LIMITS, path(0.0));
        let mut states = drive(&mut b, path, 5_000, 100, 1_500);
        for _ in 0..100 {
            states.push(b.step());
        }
        states.extend(drive(&mut b, path, 10_000, 100, 1_500));
        let err = worst_error(&states, path, 3_000);
        assert!(err < 0.01, "through a 1 s gap: {err} m");
        assert_eq!(b.plan_gaps(), 0);
    }

    #[test]
    fn brakes_to_rest_when_the_plan_runs_out() {
        let path = |t: f64| Vec2::new(1.0 * t, 0.0);
        let mut b = body(LIMITS, path(0.0));
        let mut states = drive(&mut b, path, 5_000, 100, 1_000);
        // The last plan ends at 5.9 s at 1 m/s, 5.9 m: it brakes from there at 1.5 m/s², and
        // stands 1²/(2·1.5) = 0.33 m further on.
        for _ in 0..400 {
            states.push(b.step());
        }
        let end = states.last().unwrap();
        assert!(
            end.v.norm() < AT_REST_MPS,
            "still moving at {}",
            end.v.norm()
        );
        assert!(
            (end.p.x - (5.9 + 1.0 / 3.0)).abs() < 0.03,
            "stood at {}",
            end.p.x
        );
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
        assert_eq!(b.plan_gaps(), 1);
    }

    #[test]
    fn stop_brakes_to_rest_and_holds_until_resume() {
        let path = |t: f64| Vec2::new(1.0 * t, 0.0);
        let mut b = body(LIMITS, path(0.0));
        let mut states = drive(&mut b, path, 4_000, 100, 1_500);
        b.stop();
        // New plans while stopped change nothing.
        let later = drive(&mut b, path, 6_000, 100, 1_500);
        states.extend(later.iter().skip(1).copied());
        let end = states.last().unwrap();
        assert!(end.v.norm() < AT_REST_MPS);
        // It stood within 1/1.5 s of the stop (plus a step) and stayed.
        let rest = states
            .iter()
            .find(|s| s.t_ms > 4_000 && s.v.norm() < AT_REST_MPS)
            .unwrap();
        assert!(
            rest.t_ms <= 4_000 + 667 + 10,
            "at rest only at {} ms",
            rest.t_ms
        );
        assert!(
            states
                .iter()
                .filter(|s| s.t_ms >= rest.t_ms)
                .all(|s| s.p == rest.p)
        );
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
        // Resumed, it follows plans again.
        b.resume();
        let here = b.state().p;
        let t0 = b.t_ms() as f64 / 1_000.0;
        let path = move |t: f64| here + Vec2::new(0.5 * (t - t0), 0.0);
        let states = drive(&mut b, path, 12_000, 100, 1_500);
        assert!(worst_error(&states, path, 9_000) < 0.01);
    }

    #[test]
    fn lags_a_plan_that_asks_for_more_and_catches_up() {
        // The plan jumps from rest to 1 m/s at once: the body needs 1/1.5 s to get there and
        // falls 1²/(2·1.5) = 0.33 m behind, then catches up (its top speed is 1.2 m/s).
        let path = |t: f64| Vec2::new(1.0 * t, 0.0);
        let mut b = body(LIMITS, path(0.0));
        let states = drive(&mut b, path, 12_000, 100, 1_500);
        let lag = worst_error(&states, path, 0);
        assert!(lag > 0.25, "it kept up with more than its limits: {lag} m");
        let after = worst_error(&states, path, 6_000);
        assert!(after < 0.01, "not caught up: {after} m");
        assert!(
            states.iter().any(|s| s.v.norm() > 1.05),
            "never went faster to catch up"
        );
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
    }

    #[test]
    fn a_stale_plan_changes_nothing_and_a_future_one_joins_on() {
        let mut b = body(LIMITS, Vec2::new(1.0, 1.0));
        b.advance_to(1_000);
        let old = [
            PlanPoint {
                t_ms: 0,
                x: 9.0,
                y: 9.0,
            },
            PlanPoint {
                t_ms: 500,
                x: 9.0,
                y: 9.5,
            },
        ];
        assert_eq!(b.set_plan(&old, Tail::Brake), PlanTaken::Stale);
        assert_eq!(b.set_plan(&[], Tail::Brake), PlanTaken::Empty);
        let ahead = [PlanPoint {
            t_ms: 1_100,
            x: 1.1,
            y: 1.0,
        }];
        assert_eq!(b.set_plan(&ahead, Tail::Brake), PlanTaken::Taken);
        assert_eq!(b.plan()[0].t_ms, 1_000);
        assert_eq!(b.reference(1_000), Some(Vec2::new(1.0, 1.0)));
    }

    #[test]
    fn a_plan_that_stands_at_its_end_holds_there() {
        // Driving east at 1 m/s, then told to stand at a point 0.2 m behind where it is (a
        // protocol-1 `arrived` at a pose the server heard late): it goes back to the point and
        // stands on it, rather than running on past it braking.
        let path = |t: f64| Vec2::new(1.0 * t, 0.0);
        let mut b = body(LIMITS, path(0.0));
        let mut states = drive(&mut b, path, 5_000, 100, 100);
        let x = b.state().p.x;
        let stand = [PlanPoint {
            t_ms: b.t_ms() + 100,
            x: x - 0.2,
            y: 0.0,
        }];
        assert_eq!(b.set_plan(&stand, Tail::Stand), PlanTaken::Taken);
        for _ in 0..500 {
            states.push(b.step());
        }
        let end = b.state();
        assert!(
            (end.p.x - (x - 0.2)).abs() < 1e-3,
            "stood at {} for {}",
            end.p.x,
            x - 0.2
        );
        assert!(end.v.norm() < AT_REST_MPS);
        for w in states.windows(2) {
            keeps_limits(&LIMITS, 0.01, &w[0], &w[1]).unwrap();
        }
        assert_eq!(b.plan_gaps(), 0, "standing is no gap");
    }

    #[test]
    fn limit_brakes_a_turn_at_the_smaller_limit() {
        // Turning at top speed with a_acc > a_brake: the result is slower, so a_brake holds.
        let l = Limits {
            max_speed_mps: 1.0,
            accel_mps2: 4.0,
            brake_mps2: 1.0,
        };
        let v0 = Vec2::new(1.0, 0.0);
        let v = limit(v0, Vec2::new(0.0, 1.0), &l, 0.01);
        assert!((v - v0).norm() <= 0.01 + 1e-12, "{v:?}");
    }

    /// A random plan: points in time order, some late, some in the past, with stops.
    #[derive(Debug, Clone)]
    enum Msg {
        Plan(Vec<(i64, f64, f64)>, bool),
        Stop,
        Resume,
        Silence,
    }

    fn msg() -> impl Strategy<Value = Msg> {
        prop_oneof![
            6 => (
                prop::collection::vec((-300i64..300, -5.0f64..5.0, -5.0f64..5.0), 1..20),
                any::<bool>(),
            )
                .prop_map(|(pts, stand)| Msg::Plan(pts, stand)),
            1 => Just(Msg::Stop),
            1 => Just(Msg::Resume),
            2 => Just(Msg::Silence),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        /// Whatever the server asks — jumps, teleports, plans in the past, stops — the body
        /// never goes faster than its top speed nor changes its velocity by more than its limits.
        #[test]
        fn never_exceeds_its_limits(
            msgs in prop::collection::vec(msg(), 1..40),
            max_speed in 0.3f64..2.0,
            accel in 0.3f64..4.0,
            brake in 0.3f64..4.0,
            gain in 0.5f64..8.0,
            step_ms in 5u32..25,
        ) {
            let limits = Limits { max_speed_mps: max_speed, accel_mps2: accel, brake_mps2: brake };
            let cfg = BodyConfig { limits, step_ms, gain_per_s: gain };
            let mut b = Body::new(cfg, 0, Vec2::zeros()).unwrap();
            let mut prev = b.state();
            for m in msgs {
                match m {
                    Msg::Plan(pts, stand) => {
                        let now = b.t_ms();
                        let mut t = now;
                        let plan: Vec<PlanPoint> = pts
                            .iter()
                            .map(|&(dt, x, y)| {
                                t += dt.abs() + 1;
                                PlanPoint { t_ms: t - 200, x, y }
                            })
                            .collect();
                        b.set_plan(&plan, if stand { Tail::Stand } else { Tail::Brake });
                    }
                    Msg::Stop => b.stop(),
                    Msg::Resume => b.resume(),
                    Msg::Silence => {}
                }
                for _ in 0..30 {
                    let s = b.step();
                    prop_assert!(keeps_limits(&limits, cfg.dt_s(), &prev, &s).is_ok(),
                        "{}", keeps_limits(&limits, cfg.dt_s(), &prev, &s).unwrap_err());
                    prev = s;
                }
            }
        }
    }
}
