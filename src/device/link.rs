//! The simulated trolley's link to the server, as far as it is not a socket: which pose
//! messages are measured, how noisy they are, which are dropped, how late they leave, and when
//! the connection is lost for a moment.
//!
//! PURE: no IO, no tokio, no clock of its own. Every call takes the time it happens at, on one
//! clock the caller chooses (the device module uses true milliseconds since its epoch), and the
//! randomness comes from one seeded generator, so a test replays the same noise and drops.
//!
//! # Noise
//! Each axis gets Gaussian noise of standard deviation `σ = noise_m`, made from two uniform
//! numbers by the Box–Muller transform:
//! ```text
//! u₁ ∈ (0, 1], u₂ ∈ [0, 1)
//! z₀ = √(−2·ln u₁)·cos(2π·u₂),   z₁ = √(−2·ln u₁)·sin(2π·u₂)    (independent, N(0, 1))
//! x̃ = x + σ·z₀,                  ỹ = y + σ·z₁
//! ```
//! Heading and speed come from the true velocity, without noise (`heading = atan2(v_y, v_x)`;
//! standing, it keeps its last heading).

use std::collections::VecDeque;

use rand::rngs::StdRng;
use rand::{Rng as _, SeedableRng as _};

use super::body::{AT_REST_MPS, Vec2};

/// How the link misbehaves. Every setting defaults to 0 / off, except the pose period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// A pose is measured every this long [ms] (default 100).
    pub pose_period_ms: u64,
    /// Each pose leaves this long after it was measured [ms].
    pub lag_ms: u64,
    /// Standard deviation `σ` of the position noise on each axis [m].
    pub noise_m: f64,
    /// Each pose is dropped with this probability [0–1].
    pub drop_p: f64,
    /// The socket is closed about this often (0: never) [s]; each interval is drawn uniformly
    /// from ½ to 1½ times it, so thirty devices do not all drop at once.
    pub disconnect_every_s: f64,
    /// For this long each time [ms].
    pub disconnect_ms: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            pose_period_ms: 100,
            lag_ms: 0,
            noise_m: 0.0,
            drop_p: 0.0,
            disconnect_every_s: 0.0,
            disconnect_ms: 0,
        }
    }
}

/// A setting the link cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{name} {reason}, not {value}")]
pub struct LinkError {
    /// The setting.
    pub name: &'static str,
    /// What it must be.
    pub reason: &'static str,
    /// What it was.
    pub value: f64,
}

impl LinkConfig {
    /// The pose period at least 1 ms, the noise and interval finite and not negative, the drop
    /// probability from 0 to 1.
    pub fn validate(&self) -> Result<(), LinkError> {
        let err = |name, reason, value| {
            Err(LinkError {
                name,
                reason,
                value,
            })
        };
        if self.pose_period_ms == 0 {
            return err("pose_period_ms", "must be at least 1", 0.0);
        }
        if !(self.noise_m.is_finite() && self.noise_m >= 0.0) {
            return err(
                "noise_m",
                "must be a finite number of at least 0",
                self.noise_m,
            );
        }
        if !(0.0..=1.0).contains(&self.drop_p) {
            return err("drop_p", "must be from 0 to 1", self.drop_p);
        }
        if !(self.disconnect_every_s.is_finite() && self.disconnect_every_s >= 0.0) {
            return err(
                "disconnect_every_s",
                "must be a finite number of at least 0",
                self.disconnect_every_s,
            );
        }
        Ok(())
    }
}

/// One pose as the device measured it: what a `pose` message says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseReport {
    /// When it was measured [ms, device clock] (sent as `t_ms` in protocol 2).
    pub t_ms: i64,
    /// East, with noise [m].
    pub x: f64,
    /// North, with noise [m].
    pub y: f64,
    /// Direction of travel [rad, counter-clockwise from +x].
    pub heading_rad: f64,
    /// Speed [m/s].
    pub speed_mps: f64,
}

/// What became of one measured pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measured {
    /// Queued: it leaves at `due_ms` (the caller's clock).
    Queued {
        /// When it is sent [ms, the caller's clock].
        due_ms: u64,
    },
    /// Lost on the way.
    Dropped,
}

/// The lag queue, the drops, the noise and the disconnect schedule of one device.
#[derive(Debug, Clone)]
pub struct Link {
    cfg: LinkConfig,
    rng: StdRng,
    /// Poses in flight with their due times, oldest first (due times increase: the lag is fixed).
    queue: VecDeque<(u64, PoseReport)>,
    heading_rad: f64,
}

impl Link {
    /// A link with these settings whose randomness is seeded with `seed`.
    pub fn new(cfg: LinkConfig, seed: u64) -> Result<Self, LinkError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            rng: StdRng::seed_from_u64(seed),
            queue: VecDeque::new(),
            heading_rad: 0.0,
        })
    }

    /// Its settings.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Measures the true position `p` [m] and velocity `v` [m/s] at `now_ms` (the caller's
    /// clock; `device_ms` is the same instant on the device's clock): drops it with probability
    /// `drop_p`, or adds noise and queues it to leave at `now_ms + lag_ms`.
    pub fn measure(&mut self, now_ms: u64, device_ms: i64, p: Vec2, v: Vec2) -> Measured {
        let speed = v.norm();
        if speed > AT_REST_MPS {
            self.heading_rad = v.y.atan2(v.x);
        }
        // Drawn for every pose, dropped or not, so the noise of one pose does not depend on
        // whether the ones before it were dropped.
        let (z0, z1) = gaussian_pair(&mut self.rng);
        let dropped = self.rng.random::<f64>() < self.cfg.drop_p;
        if dropped {
            return Measured::Dropped;
        }
        let due_ms = now_ms + self.cfg.lag_ms;
        self.queue.push_back((
            due_ms,
            PoseReport {
                t_ms: device_ms,
                x: p.x + self.cfg.noise_m * z0,
                y: p.y + self.cfg.noise_m * z1,
                heading_rad: self.heading_rad,
                speed_mps: speed,
            },
        ));
        Measured::Queued { due_ms }
    }

    /// The poses due by `now_ms`, oldest first, taken off the queue.
    pub fn due(&mut self, now_ms: u64) -> Vec<PoseReport> {
        let mut out = Vec::new();
        while let Some((due, _)) = self.queue.front()
            && *due <= now_ms
        {
            if let Some((_, pose)) = self.queue.pop_front() {
                out.push(pose);
            }
        }
        out
    }

    /// How many poses are in flight.
    pub fn in_flight(&self) -> usize {
        self.queue.len()
    }

    /// When the next connection loss after `now_ms` starts (`None`: never), drawn uniformly
    /// from ½ to 1½ times `disconnect_every_s` later [ms, the caller's clock].
    pub fn next_disconnect_ms(&mut self, now_ms: u64) -> Option<u64> {
        if self.cfg.disconnect_every_s <= 0.0 || self.cfg.disconnect_ms == 0 {
            return None;
        }
        let jitter = 0.5 + self.rng.random::<f64>();
        let after_ms = (self.cfg.disconnect_every_s * 1_000.0 * jitter)
            .round()
            .max(1.0);
        Some(now_ms + after_ms as u64)
    }
}

/// Two independent standard normal numbers by the Box–Muller transform (see the module doc).
///
/// ```
/// use rand::SeedableRng as _;
/// let mut rng = rand::rngs::StdRng::seed_from_u64(1);
/// let (a, b) = tillway::device::link::gaussian_pair(&mut rng);
/// assert!(a.is_finite() && b.is_finite());
/// ```
pub fn gaussian_pair(rng: &mut impl rand::Rng) -> (f64, f64) {
    // u₁ in (0, 1]: ln 0 would be −∞.
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    let r = (-2.0 * u1.ln()).sqrt();
    let phi = std::f64::consts::TAU * u2;
    (r * phi.cos(), r * phi.sin())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link(cfg: LinkConfig) -> Link {
        Link::new(cfg, 42).expect("valid settings")
    }

    #[test]
    fn settings_are_checked() {
        let bad = |cfg: LinkConfig| Link::new(cfg, 1).err().map(|e| e.name);
        let d = LinkConfig::default();
        assert_eq!(bad(d), None);
        assert_eq!(bad(LinkConfig { drop_p: 1.5, ..d }), Some("drop_p"));
        assert_eq!(
            bad(LinkConfig {
                drop_p: f64::NAN,
                ..d
            }),
            Some("drop_p")
        );
        assert_eq!(bad(LinkConfig { noise_m: -0.1, ..d }), Some("noise_m"));
        assert_eq!(
            bad(LinkConfig {
                pose_period_ms: 0,
                ..d
            }),
            Some("pose_period_ms")
        );
    }

    #[test]
    fn lag_delays_each_pose_by_exactly_lag() {
        let mut l = link(LinkConfig {
            lag_ms: 150,
            ..LinkConfig::default()
        });
        let v = Vec2::new(1.0, 0.0);
        let mut sent = Vec::new();
        for now in 0..2_000u64 {
            if now % 100 == 0 {
                let p = Vec2::new(now as f64 / 1_000.0, 0.0);
                assert_eq!(
                    l.measure(now, now as i64 + 5, p, v),
                    Measured::Queued { due_ms: now + 150 }
                );
            }
            sent.extend(l.due(now).into_iter().map(|pose| (now, pose)));
        }
        assert_eq!(sent.len(), 19, "the last one is still in flight");
        assert_eq!(l.in_flight(), 1);
        for (now, pose) in sent {
            assert_eq!(now as i64, pose.t_ms - 5 + 150, "{pose:?} left at {now}");
            assert_eq!(pose.x, (pose.t_ms - 5) as f64 / 1_000.0, "no noise asked");
            assert_eq!(pose.speed_mps, 1.0);
            assert_eq!(pose.heading_rad, 0.0);
        }
    }

    #[test]
    fn without_lag_a_pose_leaves_at_once() {
        let mut l = link(LinkConfig::default());
        l.measure(7, 7, Vec2::zeros(), Vec2::zeros());
        assert_eq!(l.due(7).len(), 1);
    }

    #[test]
    fn the_drop_rate_is_near_p() {
        let n = 20_000;
        for p in [0.05, 0.3] {
            let mut l = link(LinkConfig {
                drop_p: p,
                ..LinkConfig::default()
            });
            let dropped = (0..n)
                .filter(|&i| l.measure(i, 0, Vec2::zeros(), Vec2::zeros()) == Measured::Dropped)
                .count();
            let rate = dropped as f64 / n as f64;
            // 3 standard deviations of a binomial rate: √(p(1−p)/n) ≈ 0.0015 at p = 0.05.
            let tol = 3.0 * (p * (1.0 - p) / n as f64).sqrt();
            assert!((rate - p).abs() < tol, "p = {p}: dropped {rate}");
            l.due(n);
        }
    }

    #[test]
    fn noise_has_the_asked_sigma() {
        let sigma = 0.02;
        let mut l = link(LinkConfig {
            noise_m: sigma,
            ..LinkConfig::default()
        });
        let at = Vec2::new(10.0, 20.0);
        let n = 10_000;
        for i in 0..n {
            l.measure(i, 0, at, Vec2::zeros());
        }
        let poses = l.due(n);
        assert_eq!(poses.len(), n as usize);
        for (axis, centre) in [(0, at.x), (1, at.y)] {
            let xs: Vec<f64> = poses
                .iter()
                .map(|p| if axis == 0 { p.x } else { p.y })
                .collect();
            let mean = xs.iter().sum::<f64>() / xs.len() as f64;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
            let std = var.sqrt();
            assert!((std - sigma).abs() < 0.1 * sigma, "axis {axis}: σ = {std}");
            assert!(
                (mean - centre).abs() < 0.1 * sigma,
                "axis {axis}: mean {mean}"
            );
        }
        // The two axes are independent: their correlation is near 0.
        let cov = poses
            .iter()
            .map(|p| (p.x - at.x) * (p.y - at.y))
            .sum::<f64>()
            / n as f64;
        assert!((cov / (sigma * sigma)).abs() < 0.05, "correlation {cov}");
    }

    #[test]
    fn the_same_seed_gives_the_same_link() {
        let cfg = LinkConfig {
            noise_m: 0.05,
            drop_p: 0.2,
            disconnect_every_s: 10.0,
            disconnect_ms: 500,
            ..LinkConfig::default()
        };
        let run = || {
            let mut l = link(cfg);
            let drops: Vec<Measured> = (0..50)
                .map(|i| l.measure(i, 0, Vec2::zeros(), Vec2::zeros()))
                .collect();
            (drops, l.due(100), l.next_disconnect_ms(0))
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn disconnects_are_jittered_round_their_interval() {
        let mut l = link(LinkConfig {
            disconnect_every_s: 10.0,
            disconnect_ms: 500,
            ..LinkConfig::default()
        });
        let gaps: Vec<u64> = (0..200)
            .map(|_| l.next_disconnect_ms(1_000).unwrap() - 1_000)
            .collect();
        assert!(
            gaps.iter().all(|g| (5_000..=15_000).contains(g)),
            "{gaps:?}"
        );
        assert!(gaps.iter().any(|g| *g < 8_000) && gaps.iter().any(|g| *g > 12_000));
        let mut off = link(LinkConfig::default());
        assert_eq!(off.next_disconnect_ms(0), None);
    }

    #[test]
    fn heading_follows_the_velocity_and_stays_when_standing() {
        let mut l = link(LinkConfig::default());
        l.measure(0, 0, Vec2::zeros(), Vec2::new(0.0, 0.5));
        l.measure(1, 1, Vec2::zeros(), Vec2::zeros());
        let poses = l.due(1);
        let half_pi = std::f64::consts::FRAC_PI_2;
        assert!((poses[0].heading_rad - half_pi).abs() < 1e-12);
        assert!((poses[1].heading_rad - half_pi).abs() < 1e-12);
        assert_eq!(poses[1].speed_mps, 0.0);
    }
}
