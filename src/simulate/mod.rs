//! `tillway simulate`: run scenario files through the planner and print one Result JSON per line.
//!
//! The IO edge of the planner: reads files, writes stdout and SVG files. The planning itself
//! is in [`crate::planner`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use crate::planner::scenario::Scenario;
use crate::planner::{FieldKind, PlanError, PlannerConfig, plan};
use crate::svg::figure;

/// Command-line arguments of `tillway simulate`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimulateArgs {
    /// Scenario files (`tests/scenarios/FORMAT.md`).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Which field drives the trolley: `improved` (the report's, with the route guide) or
    /// `classic` (Khatib's, the baseline).
    #[arg(long, default_value = "improved")]
    pub planner: FieldKind,
    /// Draw the floor, the path and the field as SVG: a file, or a directory for several
    /// scenarios (one `NAME.svg` each).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Override a planner parameter, e.g. `--set gnron_exponent=1.5` (a `PlannerConfig`
    /// field name; repeatable; for experiments).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

/// The default `PlannerConfig` with `KEY=VALUE` overrides applied (values are JSON numbers).
pub fn config_with(overrides: &[String]) -> anyhow::Result<PlannerConfig> {
    let mut value = serde_json::to_value(PlannerConfig::default())?;
    for o in overrides {
        let (key, v) = o
            .split_once('=')
            .with_context(|| format!("--set {o}: expected KEY=VALUE"))?;
        let slot = value
            .get_mut(key)
            .with_context(|| format!("--set {o}: no planner parameter `{key}`"))?;
        *slot = serde_json::from_str(v).with_context(|| format!("--set {o}: bad value"))?;
    }
    Ok(serde_json::from_value(value)?)
}

/// Where the figure of scenario `name` goes: into `svg` when it is a directory (or several
/// scenarios run), else `svg` itself.
fn svg_target(svg: &Path, name: &str, several: bool) -> anyhow::Result<PathBuf> {
    if svg.is_dir() || several {
        std::fs::create_dir_all(svg).with_context(|| format!("creating {}", svg.display()))?;
        Ok(svg.join(format!("{name}.svg")))
    } else {
        Ok(svg.to_path_buf())
    }
}

/// Runs `tillway simulate`: one Result JSON line per scenario on stdout (and a figure each with
/// `--svg`). A scenario that cannot be planned is reported on stderr and makes the exit code 1;
/// the others still run.
pub fn run(args: SimulateArgs) -> anyhow::Result<ExitCode> {
    let cfg = config_with(&args.overrides)?;
    let several = args.files.len() > 1;
    let mut code = ExitCode::SUCCESS;
    for file in &args.files {
        let text =
            std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
        let parsed: Result<Scenario, PlanError> =
            serde_json::from_str(&text).map_err(|e| PlanError::Json(e.to_string()));
        let outcome = parsed.map(|sc| {
            let r = plan(&sc, &cfg, args.planner);
            (sc, r)
        });
        let (sc, result) = match outcome {
            Ok((sc, Ok(result))) => {
                println!("{}", serde_json::to_string(&result)?);
                (sc, Some(result))
            }
            Ok((sc, Err(e))) => {
                eprintln!("tillway: {}: {e}", file.display());
                code = ExitCode::FAILURE;
                (sc, None)
            }
            Err(e) => {
                eprintln!("tillway: {}: {e}", file.display());
                code = ExitCode::FAILURE;
                continue;
            }
        };
        if let Some(svg) = &args.svg {
            let target = svg_target(svg, &sc.name, several)?;
            std::fs::write(&target, figure(&sc, result.as_ref(), &cfg, args.planner))
                .with_context(|| format!("writing {}", target.display()))?;
        }
    }
    Ok(code)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_set_parameters_and_reject_unknown_ones() {
        let cfg =
            config_with(&["gnron_exponent=1.5".into(), "use_route_guide=false".into()]).unwrap();
        assert_eq!(cfg.gnron_exponent, 1.5);
        assert!(!cfg.use_route_guide);
        assert!(config_with(&["no_such=1".into()]).is_err());
        assert!(config_with(&["gnron_exponent".into()]).is_err());
        assert!(config_with(&["gnron_exponent=abc".into()]).is_err());
    }

    #[test]
    fn one_scenario_draws_to_the_file_several_into_the_directory() {
        let dir = std::env::temp_dir().join(format!("tillway-svg-{}", std::process::id()));
        assert_eq!(
            svg_target(&dir.join("a.svg"), "x", false).unwrap(),
            dir.join("a.svg")
        );
        assert_eq!(svg_target(&dir, "x", true).unwrap(), dir.join("x.svg"));
        assert!(dir.is_dir());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
