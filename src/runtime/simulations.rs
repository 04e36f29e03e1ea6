//! The planner as a service (`POST /api/v1/simulations`): bounded, off the async threads.
//!
//! A whole plan takes milliseconds to seconds of CPU, so it runs in `spawn_blocking`, never on
//! a runtime worker. Two bounds keep one caller from taking the server down: the number of
//! plans running at once (a semaphore; a caller finding it full is told to retry, not queued,
//! so the blocking pool never fills with plans), and the steps one plan may take
//! ([`MAX_STEPS`], checked by the planner before it starts). The body size is bounded by the
//! router's body limit. Rejected: queueing callers on the semaphore — a burst would then hold
//! connections open until the request timeout instead of getting a quick 503.

use std::sync::Arc;

use tokio::sync::Semaphore;

use crate::planner::scenario::{PlanResult, Scenario};
use crate::planner::{FieldKind, PlanError, PlannerConfig, plan};

/// Most steps (`max_time_s / dt`) one simulation may ask for: an hour of store time at the
/// scenarios' usual 0.25 s step, far beyond any trip across a store.
pub const MAX_STEPS: usize = 20_000;

/// What a simulation answers.
#[derive(Debug, Clone)]
pub enum SimOutput {
    /// The planner's Result.
    Result(PlanResult),
    /// The figure: floor, obstacles, path and the field of the first leg, as SVG.
    Svg(String),
}

/// Why a simulation did not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario is malformed, too long, or cannot be planned (the planner's reason).
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// Every slot is taken: retry later.
    #[error("{0} simulations are running already; retry shortly")]
    Busy(usize),
    /// The planning thread panicked or was cancelled (a bug).
    #[error("the planning task failed")]
    Failed(#[from] tokio::task::JoinError),
}

/// Runs scenarios through the planner, at most `slots` at once. Cheap to clone.
#[derive(Debug, Clone)]
pub struct Simulations {
    /// One permit per plan allowed to run; taken with `try_acquire`, never awaited.
    permits: Arc<Semaphore>,
    slots: usize,
    cfg: Arc<PlannerConfig>,
}

impl Simulations {
    /// At most `slots` plans at once (at least one), each at most [`MAX_STEPS`] steps.
    pub fn new(slots: usize) -> Self {
        let slots = slots.max(1);
        Self {
            permits: Arc::new(Semaphore::new(slots)),
            slots,
            cfg: Arc::new(PlannerConfig {
                max_steps: MAX_STEPS,
                ..PlannerConfig::default()
            }),
        }
    }

    /// One slot per CPU core: plans are CPU-bound, more would only share the cores.
    pub fn per_core() -> Self {
        Self::new(std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// Parses `body` as a scenario and plans it with `kind`; draws it when `figure`.
    pub async fn run(
        &self,
        body: impl AsRef<[u8]> + Send + 'static,
        kind: FieldKind,
        figure: bool,
    ) -> Result<SimOutput, SimError> {
        let permit = self
            .permits
            .clone()
            .try_acquire_owned()
            .map_err(|_| SimError::Busy(self.slots))?;
        let cfg = self.cfg.clone();
        let out = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let sc: Scenario = serde_json::from_slice(body.as_ref())
                .map_err(|e| PlanError::Json(e.to_string()))?;
            let result = plan(&sc, &cfg, kind)?;
            Ok::<_, PlanError>(if figure {
                SimOutput::Svg(crate::svg::figure(&sc, Some(&result), &cfg, kind))
            } else {
                SimOutput::Result(result)
            })
        })
        .await??;
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_full_house_is_busy_not_queued() {
        let sims = Simulations::new(1);
        let _held = sims.permits.clone().try_acquire_owned().unwrap();
        let r = sims.run(b"{}".as_slice(), FieldKind::Improved, false);
        assert!(matches!(r.await, Err(SimError::Busy(1))));
    }

    #[tokio::test]
    async fn too_many_steps_is_the_planners_error() {
        let sims = Simulations::new(1);
        let sc = r#"{"name":"long","bounds":[[0,0],[10,10]],"dt":0.001,"max_time_s":1000,
            "trolley":{"start":[1,1],"radius":0.25,"max_speed":1.2},
            "goals":[{"at":[8,8],"tolerance":0.2}]}"#;
        let r = sims.run(sc, FieldKind::Improved, false);
        match r.await {
            Err(SimError::Plan(PlanError::TooManySteps { limit, .. })) => {
                assert_eq!(limit, MAX_STEPS)
            }
            other => panic!("expected TooManySteps, got {other:?}"),
        }
    }
}
