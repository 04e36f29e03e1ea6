//! Drawing as SVG: scenarios, store maps, paths and potential fields. Pure string building.
//!
//! [`scenario_svg`] draws what `tillway simulate --svg` writes and what the server answers to
//! `Accept: image/svg+xml`: the floor, static obstacles, moving obstacles with their tracks,
//! hold zones, goals, the start, the path coloured by time, and the potential field as contour
//! lines and force arrows — the report's figures 27–46 — and, for every close encounter with a
//! person or trolley, where it happened and the clearance. [`iteration_svg`] charts the run over
//! time (speed, clearance, |F|: figures 33 and 37). [`floor_svg`] draws the live store map.
//!
//! Conventions: the store frame has y up (FORMAT.md); the SVG has y down, so every point goes
//! through one `frame::Frame`. Output is deterministic (same input, same bytes: no hash-map
//! iteration, no clocks), numbers carry at most two decimals of a pixel, and all text is
//! escaped, so any scenario name gives well-formed XML.
//!
//! Contours: marching squares on a grid sized to the floor, log levels when the potential
//! spans decades. Near an obstacle the potential climbs within a cell or two; levels that live
//! only there are left out, and the first ring of missing samples is extrapolated, so the
//! lines drawn stay whole instead of breaking into dashes (see `field`).
//!
//! Must not: do IO, depend on the planner's internals (the field comes in as a closure), or
//! panic on a malformed scenario (degenerate bounds, NaN, crossed motion windows draw anyway).

mod chart;
mod colour;
mod contour;
mod draw;
mod field;
mod frame;
mod legend;
mod motion;
mod xml;

use nalgebra::Point2;

use crate::geometry::Real;
use crate::geometry::shape::Shape;
use crate::planner::scenario::{PlanResult, Scenario};
use crate::planner::{FieldKind, FieldProbe, PlannerConfig};
use draw::{Canvas, LEFT, TOP};
pub use field::FieldSample;
use frame::{Frame, multiples, nice_at_least};
use xml::{fnv1a, label};

/// What to draw, and how big.
#[derive(Debug, Clone, PartialEq)]
pub struct SvgOptions {
    /// Largest floor width on the page, in pixels; the scale is uniform, so one of the two binds.
    pub max_width_px: u32,
    /// Largest floor height on the page, in pixels.
    pub max_height_px: u32,
    /// A legend: right of the floor, or under a short, wide one.
    pub legend: bool,
    /// Contour lines of the potential (when a field is given).
    pub contours: bool,
    /// Force arrows (when a field is given).
    pub arrows: bool,
    /// Moving obstacles drawn faintly at a few times along the path (when a result is given).
    pub ghosts: bool,
    /// Each moving obstacle that came within 1.5 m of the trolley drawn where that happened,
    /// with a dotted line labelled with the clearance (when a result is given).
    pub encounters: bool,
    /// Field samples along the floor's longer side, for contours. The default 160 keeps a
    /// 60 × 40 m floor at about 17 000 samples.
    pub contour_samples: usize,
    /// Force arrows along the floor's longer side.
    pub arrows_across: usize,
    /// A snapshot at this time, in seconds (the report's figures 38–46): moving obstacles
    /// where they are then (a faint outline where they started), the path so far, the trolley
    /// there. Colours keep the whole run's time scale, so a series of snapshots shares one
    /// legend.
    pub at_time_s: Option<Real>,
    /// Animate the run (SMIL, which browsers play): the trolley drives its path and the
    /// moving obstacles move, looped, this many times faster than real time. Viewers without
    /// SMIL show the still figure.
    pub animate_speedup: Option<Real>,
}

impl Default for SvgOptions {
    fn default() -> Self {
        Self {
            max_width_px: 800,
            max_height_px: 600,
            legend: true,
            contours: true,
            arrows: true,
            ghosts: true,
            encounters: true,
            contour_samples: 160,
            arrows_across: 24,
            at_time_s: None,
            animate_speedup: None,
        }
    }
}

/// Draws a scenario, optionally with a planner result and its potential field, with the
/// default [`SvgOptions`].
///
/// * `result`: the path is drawn coloured by time, with markers every few seconds, and the
///   moving obstacles faintly at some of those times.
/// * `field`: sampled on a grid over the floor; `None` samples (inside obstacles) are skipped.
pub fn scenario_svg(
    sc: &Scenario,
    result: Option<&PlanResult>,
    field: Option<&dyn Fn(Point2<Real>) -> Option<FieldSample>>,
) -> String {
    scenario_svg_with(sc, result, field, &SvgOptions::default())
}

/// [`scenario_svg`] with explicit options.
pub fn scenario_svg_with(
    sc: &Scenario,
    result: Option<&PlanResult>,
    field: Option<&dyn Fn(Point2<Real>) -> Option<FieldSample>>,
    opts: &SvgOptions,
) -> String {
    let f = fit(sc.bounds, opts);
    let id = figure_id("scenario", &sc.name, sc.bounds);
    let all_rows = result.map(draw::rows).unwrap_or_default();
    let t_end = all_rows.last().map_or(0.0, |r| r[0]).max(0.0);
    let interval = nice_at_least(t_end / 8.0);
    let now_s = opts
        .at_time_s
        .map(f64::from)
        .filter(|t| t.is_finite())
        .map_or(0.0, |t| t.max(0.0));
    let (title, rows) = match opts.at_time_s {
        Some(_) => (
            format!("{} — t = {} s", sc.name, label(now_s)),
            draw::rows_until(&all_rows, now_s),
        ),
        None => (sc.name.clone(), all_rows),
    };
    let mut c = Canvas::open(f, id, &title, &sc.description, opts.legend);
    c.heading(&title, &subtitle(sc, result));
    c.floor();

    let layer = field.filter(|_| opts.contours || opts.arrows).map(|field| {
        let mut layer = field::build(
            &f,
            field,
            field::Resolution {
                contour_samples: opts.contour_samples.clamp(2, 400),
                arrows: opts.arrows_across.clamp(1, 80),
            },
        );
        if !opts.contours {
            layer.lines.clear();
            layer.levels.clear();
        }
        if !opts.arrows {
            layer.arrows.clear();
            layer.force_range = None;
        }
        layer
    });
    if let Some(layer) = &layer {
        c.field(layer);
    }
    c.statics(&sc.static_obstacles);
    for g in &sc.goals {
        if let Some(h) = &g.hold_while_occupied {
            c.hold_zone(
                [f64::from(h.center[0]), f64::from(h.center[1])],
                f64::from(h.radius),
            );
        }
    }

    let mut legend = legend::legend_for(sc);
    legend.now_s = now_s;
    // Ghosts at the path-marker times, at most five, so a ghost's outline colour matches the
    // marker where the trolley was at that moment.
    let ghosts: Vec<(f64, f64)> = if opts.ghosts && !rows.is_empty() && t_end > 0.0 {
        let last = rows.last().map_or(0.0, |r| r[0]);
        let times = multiples(interval, last, interval);
        let every = times.len().div_ceil(5).max(1);
        times
            .into_iter()
            .step_by(every)
            .map(|t| (t, t / t_end))
            .collect()
    } else {
        Vec::new()
    };
    let horizon = if all_rows_empty(result) {
        f64::from(sc.max_time_s)
    } else {
        t_end
    };
    let radius = f64::from(sc.trolley.radius);
    // Closest approaches are marked only for real encounters: farther, they are clutter.
    const ENCOUNTER_M: f64 = 1.5;
    let approaches: Vec<Option<motion::Approach>> = sc
        .dynamic_obstacles
        .iter()
        .map(|m| {
            motion::closest_approach(m, &rows, radius)
                .filter(|a| opts.encounters && a.clearance < ENCOUNTER_M)
        })
        .collect();
    let anim = opts
        .animate_speedup
        .map(f64::from)
        .filter(|s| s.is_finite() && *s > 0.0 && t_end > 0.0 && opts.at_time_s.is_none())
        .map(|s| draw::Loop {
            run_s: t_end,
            dur_s: (t_end / s).max(0.1),
        });
    for (m, a) in sc.dynamic_obstacles.iter().zip(&approaches) {
        c.moving(m, horizon, &ghosts, a.as_ref(), now_s, anim);
    }
    if !sc.dynamic_obstacles.is_empty() {
        legend.ghosts = ghosts.iter().map(|g| g.0).collect();
    }
    for (k, g) in sc.goals.iter().enumerate() {
        c.goal(
            k + 1,
            [f64::from(g.at[0]), f64::from(g.at[1])],
            f64::from(g.tolerance),
        );
    }
    if !rows.is_empty() {
        legend.waits = c.path(&rows, t_end, interval);
        legend.path = Some((t_end, interval));
    }
    for a in approaches.iter().flatten() {
        c.approach(a);
        legend.approaches = true;
    }
    let start = [
        f64::from(sc.trolley.start[0]),
        f64::from(sc.trolley.start[1]),
    ];
    let end = rows.last().map(|r| {
        let frac = if t_end > 0.0 { r[0] / t_end } else { 1.0 };
        ([r[1], r[2]], colour::TIME.at(frac))
    });
    c.start(start, f64::from(sc.trolley.radius), end);
    for (k, g) in sc.goals.iter().enumerate() {
        c.goal_badge(k + 1, [f64::from(g.at[0]), f64::from(g.at[1])]);
    }
    if let Some(lp) = anim {
        c.trolley_live(&rows, f64::from(sc.trolley.radius), lp);
    }
    c.walls();
    c.axes();
    c.legend(&legend, layer.as_ref());
    c.finish()
}

/// Draws a run over time — speed, clearance (recomputed from the path and the scenario as
/// FORMAT.md defines `min_clearance_m`, its minimum marked), and, given the field, |F| along
/// the path — as stacked charts sharing the time axis: the report's iteration diagrams
/// (figures 33 and 37). The field is evaluated at each row's position as given (for a moving
/// scene, as frozen by the sampler).
pub fn iteration_svg(
    sc: &Scenario,
    result: &PlanResult,
    field: Option<&dyn Fn(Point2<Real>) -> Option<FieldSample>>,
) -> String {
    chart::iteration_svg(sc, result, field)
}

/// Draws the store map: the floor, its obstacles, and named places (tills, queue slots, the
/// pickup bay, …) as labelled dots. For the dashboard's live map, which overlays trolleys.
///
/// The figure ends with an empty `<g class="overlay">` (id `…-overlay`) whose user units are
/// store metres with y up: a page adds `<circle cx="x" cy="y" r="0.25"/>` there in metres,
/// without redoing the scale and flip. The floor `<rect class="floor">` carries
/// `data-bounds="xmin ymin xmax ymax"` too.
pub fn floor_svg(
    bounds: [[Real; 2]; 2],
    obstacles: &[Shape],
    labels: &[(String, [Real; 2])],
) -> String {
    let opts = SvgOptions::default();
    let f = fit(bounds, &opts);
    let id = figure_id("floor", "store map", bounds);
    let mut c = Canvas::open(f, id, "store map", "", opts.legend);
    let sub = format!(
        "{} × {} m · {} obstacles · {} places",
        label(f.width_m()),
        label(f.height_m()),
        obstacles.len(),
        labels.len()
    );
    c.heading("store map", &sub);
    c.floor();
    c.statics(obstacles);
    for (name, at) in labels {
        c.place(name, [f64::from(at[0]), f64::from(at[1])]);
    }
    c.walls();
    c.overlay();
    c.axes();
    let legend = legend::Legend {
        shelves: !obstacles.is_empty(),
        places: !labels.is_empty(),
        ..legend::Legend::default()
    };
    c.legend(&legend, None);
    c.finish()
}

fn all_rows_empty(result: Option<&PlanResult>) -> bool {
    result.is_none_or(|r| r.path.is_empty())
}

fn fit(bounds: [[Real; 2]; 2], opts: &SvgOptions) -> Frame {
    let b = bounds.map(|p| p.map(f64::from));
    Frame::fit(
        b,
        f64::from(opts.max_width_px),
        f64::from(opts.max_height_px),
        LEFT,
        TOP,
    )
}

/// A stable id prefix, distinct per figure, so several figures can share one HTML page.
fn figure_id(kind: &str, name: &str, bounds: [[Real; 2]; 2]) -> String {
    let key = format!("{kind}\u{0}{name}\u{0}{bounds:?}");
    format!("tw{:08x}", fnv1a(key.as_bytes()))
}

/// The line under the title: the result's figures, or the scenario's description.
fn subtitle(sc: &Scenario, result: Option<&PlanResult>) -> String {
    match result {
        Some(r) => {
            let head = match r.time_s {
                Some(t) if r.reached => format!("reached in {} s", label(f64::from(t))),
                _ => format!(
                    "not reached (gave up after {} s)",
                    label(r.path.last().map_or(0.0, |p| f64::from(p[0])))
                ),
            };
            format!(
                "{head} · path {} m · min clearance {} m · {} escape{}",
                label(f64::from(r.path_length_m)),
                label(f64::from(r.min_clearance_m)),
                r.local_minimum_escapes,
                if r.local_minimum_escapes == 1 {
                    ""
                } else {
                    "s"
                }
            )
        }
        None => {
            const MAX: usize = 120;
            let d = sc.description.trim();
            if d.chars().count() <= MAX {
                d.to_string()
            } else {
                let cut: String = d.chars().take(MAX).collect();
                let cut = cut.rsplit_once(' ').map_or(cut.as_str(), |(a, _)| a);
                format!("{cut} …")
            }
        }
    }
}

/// The figure of a scenario: floor, obstacles, the path when given, and the field of its first
/// leg at t = 0 (no field where the planner cannot probe it). `tillway simulate --svg` and
/// `POST /api/v1/simulations` both draw with it.
pub fn figure(
    sc: &Scenario,
    result: Option<&PlanResult>,
    cfg: &PlannerConfig,
    kind: FieldKind,
) -> String {
    let probe = FieldProbe::new(sc, cfg, kind, 0, 0.0).ok();
    let sample = |p: Point2<Real>| {
        probe
            .as_ref()?
            .sample(p)
            .map(|(potential, force)| FieldSample { potential, force })
    };
    let field: Option<&dyn Fn(Point2<Real>) -> Option<FieldSample>> =
        if probe.is_some() { Some(&sample) } else { None };
    scenario_svg(sc, result, field)
}

#[cfg(test)]
mod tests;
