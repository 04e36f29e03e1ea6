//! The trolley as a body: its limits and margins ([`MotionProfile`]) and the kinematics the
//! planner keeps to — reachable velocities, stopping distances, safe speeds.
//!
//! PURE. Units: metres, seconds, m/s, m/s². Frame: the store's (x east, y north).
//!
//! # The model
//! A step of `dt` moves the trolley from `p_{k−1}` to `p_k`; its velocity over the step is
//! `v_k = (p_k − p_{k−1}) / dt`, and `v_0 = 0` (it starts at rest). A step is *drivable* when
//! ```text
//! |v_k| ≤ v_max                      (top speed)
//! |v_k − v_{k−1}| ≤ a·dt             a = a_brake if |v_k| < |v_{k−1}| (slowing), else a_acc
//! ```
//! The braking distance from speed `v` with reaction time `t_r` (the pose latency and the tick:
//! the world has changed, the trolley has not heard yet) is
//! ```text
//! d_stop(v) = v·t_r + v² / (2·a_brake)
//! ```
//! and the safe speed for a free distance `d` ahead is its inverse, the positive root of
//! `d_stop(v) = d`:
//! ```text
//! v_safe(d) = a_brake·(−t_r + √(t_r² + 2·d/a_brake))
//! ```
//! An infinite limit means "no limit": the ideal point mass of a version 1 scenario, which
//! changes velocity at will and stops at once (`d_stop = v·t_r`).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::geometry::Real;
use crate::geometry::store_map::TrolleyProfile;

/// Pose uncertainty is covered `POSE_SIGMA_K` standard deviations wide: 2σ holds 95 % of a
/// Gaussian's samples on one axis, and the margins below add their own room on top.
pub const POSE_SIGMA_K: Real = 2.0;

/// Slower than this the trolley counts as standing [m/s]: below f32 noise of a step at store
/// scale, far below any speed a trolley is commanded.
pub const AT_REST_MPS: Real = 1e-4;

/// A trolley's body and the room it keeps: what the planner must respect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotionProfile {
    /// Top speed `v_max` [m/s].
    pub max_speed_mps: Real,
    /// Acceleration limit `a_acc` [m/s²]; `INFINITY`: none.
    pub accel_mps2: Real,
    /// Braking limit `a_brake` [m/s²]; `INFINITY`: none.
    pub brake_mps2: Real,
    /// Reaction time `t_r` beyond the step itself: how late the trolley hears of a change
    /// (pose latency, link) [s].
    pub reaction_s: Real,
    /// Standard deviation `σ` of the trolley's pose [m]; margins grow by `POSE_SIGMA_K·σ`.
    pub pose_sigma_m: Real,
    /// Room to keep from shelves and walls [m].
    pub static_margin_m: Real,
    /// Room to keep from other trolleys [m].
    pub trolley_margin_m: Real,
    /// Room to keep from people [m].
    pub person_margin_m: Real,
}

impl MotionProfile {
    /// The ideal point mass of a version 1 scenario: top speed only, no other limit or margin.
    pub fn ideal(max_speed_mps: Real) -> Self {
        Self {
            max_speed_mps,
            accel_mps2: Real::INFINITY,
            brake_mps2: Real::INFINITY,
            reaction_s: 0.0,
            pose_sigma_m: 0.0,
            static_margin_m: 0.0,
            trolley_margin_m: 0.0,
            person_margin_m: 0.0,
        }
    }

    /// The body of a store's trolleys, as its map gives it (`geometry::store_map`).
    pub fn of_trolleys(p: &TrolleyProfile) -> Self {
        Self {
            max_speed_mps: p.max_speed_mps,
            accel_mps2: p.accel_mps2,
            brake_mps2: p.brake_mps2,
            reaction_s: p.pose_latency_ms as Real / 1_000.0,
            pose_sigma_m: p.pose_sigma_m,
            static_margin_m: p.shelf_margin_m,
            trolley_margin_m: p.trolley_margin_m,
            person_margin_m: p.person_margin_m,
        }
    }

    /// Whether the trolley has an acceleration or braking limit.
    pub fn is_physical(&self) -> bool {
        self.accel_mps2.is_finite() || self.brake_mps2.is_finite()
    }

    /// What the pose uncertainty adds to every margin [m].
    pub fn uncertainty_m(&self) -> Real {
        POSE_SIGMA_K * self.pose_sigma_m
    }

    /// The largest change of velocity in one step of `dt` that slows the trolley down, and
    /// the largest that does not [m/s].
    fn dv_limits(&self, dt_s: Real) -> (Real, Real) {
        (self.brake_mps2 * dt_s, self.accel_mps2 * dt_s)
    }

    /// Whether a step from velocity `v0` to `v1` over `dt_s` keeps the limits (with a relative
    /// slack of 1e-4 for f32 rounding).
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { accel_mps2: 1.0, brake_mps2: 2.0, ..MotionProfile::ideal(1.2) };
    /// let v0 = Vector2::new(1.0, 0.0);
    /// // Speeding up by 0.1 m/s in 0.1 s is 1 m/s²: allowed (a_acc = 1).
    /// assert!(p.drivable(v0, Vector2::new(1.1, 0.0), 0.1));
    /// // Slowing by 0.2 m/s in 0.1 s is 2 m/s²: allowed (a_brake = 2); 0.3 m/s is not.
    /// assert!(p.drivable(v0, Vector2::new(0.8, 0.0), 0.1));
    /// assert!(!p.drivable(v0, Vector2::new(0.7, 0.0), 0.1));
    /// // Above the top speed: never.
    /// assert!(!p.drivable(Vector2::new(1.2, 0.0), Vector2::new(1.25, 0.0), 0.1));
    /// ```
    pub fn drivable(&self, v0: Vector2<Real>, v1: Vector2<Real>, dt_s: Real) -> bool {
        let (brake, accel) = self.dv_limits(dt_s);
        // Slowing down means slower by more than f32 rounding: a turn at top speed is no brake.
        let slowing = v1.norm() < v0.norm() * (1.0 - 1e-4) - 1e-6;
        let limit = if slowing { brake } else { accel };
        v1.norm() <= self.max_speed_mps * (1.0 + 1e-4)
            && (v1 - v0).norm() <= limit * (1.0 + 1e-4) + 1e-6
    }

    /// The drivable velocity nearest to `want`, one step of `dt_s` after `v0`.
    ///
    /// `want` is first held to the top speed, then moved towards `v0` until the change is within
    /// the limit that applies (the braking limit when it slows the trolley, else the
    /// acceleration limit; when that choice flips at the boundary, the smaller of the two).
    ///
    /// ```
    /// use nalgebra::Vector2;
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { accel_mps2: 1.5, brake_mps2: 1.5, ..MotionProfile::ideal(1.2) };
    /// // From rest, asked for full speed east: 1.5 m/s² × 0.1 s = 0.15 m/s east.
    /// let v = p.reachable(Vector2::zeros(), Vector2::new(1.2, 0.0), 0.1);
    /// assert!((v.x - 0.15).abs() < 1e-6 && v.y.abs() < 1e-6);
    /// // The ideal trolley gets what it asks for, held to its top speed.
    /// let v = MotionProfile::ideal(1.2).reachable(Vector2::zeros(), Vector2::new(3.0, 0.0), 0.1);
    /// assert!((v.x - 1.2).abs() < 1e-6);
    /// ```
    pub fn reachable(&self, v0: Vector2<Real>, want: Vector2<Real>, dt_s: Real) -> Vector2<Real> {
        let want = cap_norm(want, self.max_speed_mps);
        let (brake, accel) = self.dv_limits(dt_s);
        let toward = |limit: Real| {
            let dv = want - v0;
            let n = dv.norm();
            if n <= limit || !limit.is_finite() {
                want
            } else {
                v0 + dv * (limit / n)
            }
        };
        let slowing = want.norm() < v0.norm() * (1.0 - 1e-4) - 1e-6;
        let limits = [if slowing { brake } else { accel }, brake.min(accel)];
        for limit in limits {
            // v0 itself may be over a lowered top speed: never keep more than v_max.
            let v = cap_norm(toward(limit), self.max_speed_mps);
            if self.drivable(v0, v, dt_s) {
                return v;
            }
        }
        // Rounding at the edge of both limits: keep the velocity, or brake to the top speed.
        if v0.norm() <= self.max_speed_mps {
            v0
        } else {
            self.braked(v0, dt_s)
        }
    }

    /// The velocity after one step of hardest braking from `v0` [m/s]: straight on, slower by
    /// `a_brake·dt`, at rest if that is less than nothing.
    pub fn braked(&self, v0: Vector2<Real>, dt_s: Real) -> Vector2<Real> {
        let s = v0.norm();
        let slower = (s - self.brake_mps2 * dt_s).max(0.0);
        if s <= AT_REST_MPS || !slower.is_finite() {
            Vector2::zeros()
        } else {
            v0 * (slower / s)
        }
    }

    /// `d_stop(v) = v·t_r + v²/(2·a_brake)`: how far the trolley goes from speed `v` before it
    /// stands [m].
    ///
    /// ```
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { brake_mps2: 1.5, reaction_s: 0.2, ..MotionProfile::ideal(1.2) };
    /// // 1.2·0.2 + 1.44/3 = 0.24 + 0.48 = 0.72 m.
    /// assert!((p.stop_distance_m(1.2) - 0.72).abs() < 1e-6);
    /// ```
    pub fn stop_distance_m(&self, v_mps: Real) -> Real {
        let braking = if self.brake_mps2.is_finite() {
            v_mps * v_mps / (2.0 * self.brake_mps2)
        } else {
            0.0
        };
        v_mps * self.reaction_s + braking
    }

    /// `v_safe(d) = a_brake·(−t_r + √(t_r² + 2·d/a_brake))`: the highest speed from which the
    /// trolley still stops within `d_free_m` [m/s], at most `v_max`.
    ///
    /// ```
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { brake_mps2: 1.5, reaction_s: 0.2, ..MotionProfile::ideal(2.0) };
    /// // The inverse of d_stop: 0.72 m ahead allows 1.2 m/s (see `stop_distance_m`).
    /// assert!((p.safe_speed_mps(0.72) - 1.2).abs() < 1e-5);
    /// assert_eq!(p.safe_speed_mps(0.0), 0.0);
    /// ```
    pub fn safe_speed_mps(&self, d_free_m: Real) -> Real {
        let d = d_free_m.max(0.0);
        let (a, t) = (self.brake_mps2, self.reaction_s);
        let v = if a.is_finite() {
            a * (-t + (t * t + 2.0 * d / a).sqrt())
        } else if t > 0.0 {
            d / t
        } else {
            Real::INFINITY
        };
        v.min(self.max_speed_mps)
    }

    /// The highest speed at which a trolley `d_m` short of a stop can still come to rest on it
    /// in whole steps of `dt_s`, braking at `a_brake` [m/s].
    ///
    /// Stepping at `m·a·dt`, then `(m−1)·a·dt`, … down to `(m−n)·a·dt` with `n = ⌊m⌋`, then
    /// standing, covers `a·dt²·(n+1)·(m − n/2)`. The largest `m` with that at most `d` solves
    /// `m = d/(a·dt²·(n+1)) + n/2` for the `n` it falls in (near the continuous
    /// `(√(1 + 8·d/(a·dt²)) − 1)/2`). This is what lets the last step before a stop be no
    /// bigger than one braking step (the continuous `√(2·a·d)` would leave the trolley a step
    /// short at a speed it cannot shed in one tick).
    ///
    /// ```
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { brake_mps2: 1.5, ..MotionProfile::ideal(1.2) };
    /// // a·dt² = 0.015 m; d = 0.045 m: 1 + 8·3 = 25, m = (5 − 1)/2 = 2 → 2·0.15 = 0.3 m/s.
    /// assert!((p.stop_speed_mps(0.045, 0.1) - 0.3).abs() < 1e-5);
    /// ```
    pub fn stop_speed_mps(&self, d_m: Real, dt_s: Real) -> Real {
        let a = self.brake_mps2;
        if !a.is_finite() {
            return self.max_speed_mps;
        }
        let du = d_m.max(0.0) / (a * dt_s * dt_s);
        let mut n = (((1.0 + 8.0 * du).sqrt() - 1.0) * 0.5).floor().max(0.0);
        let mut m = du / (n + 1.0) + n * 0.5;
        // The continuous guess is off by at most one whole step either way.
        for _ in 0..4 {
            if m < n && n > 0.0 {
                n -= 1.0;
            } else if m >= n + 1.0 {
                n += 1.0;
            } else {
                break;
            }
            m = du / (n + 1.0) + n * 0.5;
        }
        (m.min(n + 1.0) * a * dt_s).min(self.max_speed_mps)
    }

    /// The speed at which the trolley can take a corner of `turn_rad` (0: straight on, π: back)
    /// keeping within `deviation_m` of the corner's two legs [m/s].
    ///
    /// Turning with lateral acceleration `a_lat = min(a_acc, a_brake)` at speed `v` is a circle
    /// of radius `R = v²/a_lat`; the arc that joins two legs at an angle `φ` passes the corner
    /// at `R·(1/cos(φ/2) − 1)`. With that at most `e`: `v = √(a_lat·e/(1/cos(φ/2) − 1))`.
    ///
    /// ```
    /// use tillway::planner::motion::MotionProfile;
    /// let p = MotionProfile { accel_mps2: 1.5, brake_mps2: 1.5, ..MotionProfile::ideal(1.2) };
    /// // A right angle with 0.1 m: 1/cos 45° − 1 = 0.4142; √(1.5·0.1/0.4142) = 0.602 m/s.
    /// assert!((p.corner_speed_mps(std::f32::consts::FRAC_PI_2, 0.1) - 0.602).abs() < 1e-3);
    /// // Straight on: top speed.
    /// assert_eq!(p.corner_speed_mps(0.0, 0.1), 1.2);
    /// ```
    pub fn corner_speed_mps(&self, turn_rad: Real, deviation_m: Real) -> Real {
        let a_lat = self.accel_mps2.min(self.brake_mps2);
        if !a_lat.is_finite() {
            return self.max_speed_mps;
        }
        let half = (turn_rad.abs() * 0.5).min(std::f32::consts::FRAC_PI_2 - 1e-3);
        let excess = 1.0 / half.cos() - 1.0;
        if excess <= 1e-9 {
            return self.max_speed_mps;
        }
        (a_lat * deviation_m / excess)
            .sqrt()
            .min(self.max_speed_mps)
    }

    /// How long the trolley takes to stand from speed `v`, reaction included [s].
    pub fn stop_time_s(&self, v_mps: Real) -> Real {
        let braking = if self.brake_mps2.is_finite() {
            v_mps / self.brake_mps2
        } else {
            0.0
        };
        self.reaction_s + braking
    }

    /// Where the trolley is `t_s` into a stop begun at velocity `v` (it goes on for `t_r`,
    /// then brakes straight at `a_brake`), as a displacement [m].
    pub fn braking_offset(&self, v: Vector2<Real>, t_s: Real) -> Vector2<Real> {
        let s = v.norm();
        if s <= AT_REST_MPS {
            return Vector2::zeros();
        }
        let coast = t_s.min(self.reaction_s);
        let mut d = s * coast;
        let tb = (t_s - coast).max(0.0);
        if self.brake_mps2.is_finite() {
            let stop = s / self.brake_mps2;
            let t = tb.min(stop);
            d += s * t - 0.5 * self.brake_mps2 * t * t;
        }
        v * (d / s)
    }
}

/// `v` shortened to at most `max` long.
fn cap_norm(v: Vector2<Real>, max: Real) -> Vector2<Real> {
    let n = v.norm();
    if n > max && n > 0.0 { v * (max / n) } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn physical() -> MotionProfile {
        MotionProfile {
            accel_mps2: 1.0,
            brake_mps2: 1.5,
            reaction_s: 0.15,
            ..MotionProfile::ideal(1.2)
        }
    }

    #[test]
    fn stopping_takes_the_distance_it_says() {
        // Integrate a stop in small steps and compare with d_stop.
        let p = physical();
        let v = Vector2::new(1.2, 0.0);
        let (mut x, mut t) = (0.0, 0.0);
        let dt = 1e-4;
        while t < p.stop_time_s(1.2) + 0.01 {
            x = p.braking_offset(v, t).x;
            t += dt;
        }
        assert!((x - p.stop_distance_m(1.2)).abs() < 1e-3, "{x}");
    }

    #[test]
    fn the_ideal_trolley_has_no_limit() {
        let p = MotionProfile::ideal(1.2);
        assert!(!p.is_physical());
        assert_eq!(p.stop_distance_m(1.2), 0.0);
        assert_eq!(p.safe_speed_mps(0.0), 1.2);
        assert_eq!(p.stop_speed_mps(0.0, 0.1), 1.2);
        assert!(p.drivable(Vector2::zeros(), Vector2::new(1.2, 0.0), 0.1));
        assert_eq!(p.braked(Vector2::new(1.0, 0.0), 0.1), Vector2::zeros());
    }

    #[test]
    fn braking_in_whole_steps_stops_on_the_spot() {
        // Approach a stop 2 m away at the stop speed of each step: every step is drivable, and
        // the trolley comes to rest on the stop without passing it.
        let p = physical();
        let dt = 0.1;
        let (mut x, mut v) = (0.0_f32, 0.0_f32);
        for _ in 0..200 {
            let want = p.stop_speed_mps(2.0 - x, dt).min((2.0 - x) / dt);
            let v1 = p
                .reachable(Vector2::new(v, 0.0), Vector2::new(want, 0.0), dt)
                .x;
            assert!(p.drivable(Vector2::new(v, 0.0), Vector2::new(v1, 0.0), dt));
            x += v1 * dt;
            v = v1;
            assert!(x <= 2.0 + 1e-4, "passed the stop: {x}");
        }
        assert!((x - 2.0).abs() < 1e-3 && v.abs() < 1e-3, "x {x} v {v}");
    }

    /// A case `reachable_is_drivable` once drew (its seed was kept outside `src/` by proptest's
    /// default, where the layout has no place for it): a hard turn with a weak brake.
    #[test]
    fn a_hard_turn_with_a_weak_brake_is_drivable() {
        let p = MotionProfile {
            accel_mps2: 4.663_575,
            brake_mps2: 0.1,
            ..MotionProfile::ideal(1.2)
        };
        let v0 = cap_norm(Vector2::new(-1.103_03, -0.734_944_8), 1.2);
        let dt = 0.141_613_07;
        let v1 = p.reachable(v0, Vector2::new(-2.985_606, -1.587_251_5), dt);
        assert!(p.drivable(v0, v1, dt), "{v0:?} → {v1:?}");
        assert!(p.drivable(v0, p.braked(v0, dt), dt));
    }

    proptest! {
        /// Whatever is asked, the answer is drivable.
        #[test]
        fn reachable_is_drivable(
            v0x in -1.2f32..1.2, v0y in -1.2f32..1.2, wx in -3f32..3.0, wy in -3f32..3.0,
            acc in 0.1f32..5.0, brake in 0.1f32..5.0, dt in 0.02f32..0.5,
        ) {
            let p = MotionProfile { accel_mps2: acc, brake_mps2: brake, ..MotionProfile::ideal(1.2) };
            let v0 = cap_norm(Vector2::new(v0x, v0y), 1.2);
            let v1 = p.reachable(v0, Vector2::new(wx, wy), dt);
            prop_assert!(p.drivable(v0, v1, dt), "{v0:?} → {v1:?}");
            prop_assert!(p.drivable(v0, p.braked(v0, dt), dt));
        }

        /// v_safe is the inverse of d_stop: from v_safe(d) the trolley stops within d.
        #[test]
        fn safe_speed_stops_in_time(d in 0f32..20.0, brake in 0.1f32..5.0, tr in 0f32..1.0) {
            let p = MotionProfile { brake_mps2: brake, reaction_s: tr, ..MotionProfile::ideal(50.0) };
            let v = p.safe_speed_mps(d);
            prop_assert!(p.stop_distance_m(v) <= d * 1.0001 + 1e-5);
        }
    }
}
