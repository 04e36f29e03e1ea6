//! The run over time, as stacked line charts sharing a time axis: speed, clearance, and the
//! field's force along the path — the report's "iteration diagrams" (figures 33 and 37).
//!
//! Clearance is recomputed here from the path and the scenario, exactly as FORMAT.md defines
//! `min_clearance_m` (trolley disc to any obstacle, dynamic ones at the row's t, or the walls),
//! so the chart also shows whether the reported figure is truthful.

use nalgebra::Point2;

use super::colour::{self, Rgb};
use super::contour::simplify;
use super::field::FieldSample;
use super::frame::{multiples, nice_at_least};
use super::motion::{offset, surface};
use super::xml::{N, escape, label, w};
use crate::geometry::Real;
use crate::planner::scenario::{PlanResult, Scenario};

const LEFT: f64 = 64.0;
const PLOT_W: f64 = 640.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 76.0;
const PANEL_H: f64 = 110.0;
const PANEL_GAP: f64 = 34.0;
const BOTTOM: f64 = 44.0;

/// One panel: a series over time and how to draw it.
struct Panel {
    title: String,
    colour: Rgb,
    /// `(t, value)`; non-finite values are gaps.
    points: Vec<(f64, f64)>,
    /// A horizontal reference line and its label.
    reference: Option<(f64, String)>,
    /// Always include zero on the y axis.
    from_zero: bool,
    /// Mark the minimum with a dot and its value.
    mark_min: bool,
    /// Decide between a linear and a log axis by the data's range (for |F|, whose spikes next
    /// to obstacles would otherwise flatten everything else).
    may_log: bool,
}

/// Distance between the trolley's disc at `p` (time `t`) and the nearest obstacle or wall.
pub(crate) fn clearance(sc: &Scenario, p: [f64; 2], t: f64) -> f64 {
    let r = f64::from(sc.trolley.radius);
    let b = sc.bounds.map(|q| q.map(f64::from));
    let mut d = (p[0] - b[0][0])
        .min(b[1][0] - p[0])
        .min(p[1] - b[0][1])
        .min(b[1][1] - p[1]);
    for s in &sc.static_obstacles {
        if let Some((ds, _)) = surface(s, p) {
            d = d.min(ds);
        }
    }
    for m in &sc.dynamic_obstacles {
        let o = offset(m, t);
        if let Some((ds, _)) = surface(&m.shape, [p[0] - o[0], p[1] - o[1]]) {
            d = d.min(ds);
        }
    }
    d - r
}

/// Draws speed, clearance and (given a field) |F| along the path over time.
pub(crate) fn iteration_svg(
    sc: &Scenario,
    result: &PlanResult,
    field: Option<&dyn Fn(Point2<Real>) -> Option<FieldSample>>,
) -> String {
    let rows = super::draw::rows(result);
    let t_end = rows.last().map_or(0.0, |r| r[0]).max(1e-9);
    let mut speed = Vec::with_capacity(rows.len());
    for w in rows.windows(2) {
        let dt = w[1][0] - w[0][0];
        let v = (w[1][1] - w[0][1]).hypot(w[1][2] - w[0][2]) / dt;
        speed.push((w[1][0], if dt > 0.0 { v } else { f64::NAN }));
    }
    let clear: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r[0], clearance(sc, [r[1], r[2]], r[0])))
        .collect();
    let mut panels = vec![
        Panel {
            title: "speed [m/s]".into(),
            colour: colour::TIME.at(0.3),
            points: speed,
            reference: Some((f64::from(sc.trolley.max_speed), "max speed".into())),
            from_zero: true,
            mark_min: false,
            may_log: false,
        },
        Panel {
            title: "clearance to obstacles and walls [m]".into(),
            colour: colour::GOAL,
            points: clear,
            reference: Some((0.0, "contact".into())),
            from_zero: true,
            mark_min: true,
            may_log: false,
        },
    ];
    if let Some(field) = field {
        let force = rows
            .iter()
            .map(|r| {
                let s = field(Point2::new(r[1] as Real, r[2] as Real));
                let m = s.map_or(f64::NAN, |s| {
                    f64::from(s.force[0]).hypot(f64::from(s.force[1]))
                });
                (r[0], m)
            })
            .collect();
        panels.push(Panel {
            title: "|F| of the field along the path".into(),
            colour: colour::FORCE.at(0.8),
            points: force,
            reference: None,
            from_zero: true,
            mark_min: false,
            may_log: true,
        });
    }

    let h = TOP + panels.len() as f64 * (PANEL_H + PANEL_GAP) - PANEL_GAP + BOTTOM;
    let wpx = LEFT + PLOT_W + RIGHT;
    let mut out = String::with_capacity(32 * 1024);
    w!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="Helvetica, Arial, sans-serif" font-size="11"><title>{} over time</title><rect width="100%" height="100%" fill="white"/>"#,
        N(wpx),
        N(h),
        N(wpx),
        N(h),
        escape(&sc.name)
    );
    w!(
        out,
        r#"<text x="{}" y="24" font-size="16" font-weight="bold" fill="{}">{}</text><text x="{}" y="42" fill="{}">{}</text>"#,
        N(LEFT),
        colour::INK,
        escape(&sc.name),
        N(LEFT),
        colour::MUTED,
        escape(&format!(
            "{} rows over {} s · reported min clearance {} m",
            rows.len(),
            label(t_end),
            label(f64::from(result.min_clearance_m))
        ))
    );
    let x_of = |t: f64| LEFT + t / t_end * PLOT_W;
    let t_step = nice_at_least(t_end / 8.0);
    let n_panels = panels.len();
    for (k, p) in panels.iter_mut().enumerate() {
        // Over two decades of positive values: plot log10 of them, label the decades.
        let positive: Vec<f64> = p.points.iter().map(|q| q.1).filter(|v| *v > 0.0).collect();
        let (pmin, pmax) = positive
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(a, b), v| (a.min(*v), b.max(*v)));
        let log = p.may_log && pmax > 100.0 * pmin;
        if log {
            for q in &mut p.points {
                q.1 = if q.1 > 0.0 { q.1.log10() } else { f64::NAN };
            }
            p.from_zero = false;
            p.title.push_str(" (log)");
        }
        let p = &*p;
        let top = TOP + k as f64 * (PANEL_H + PANEL_GAP);
        let bottom = top + PANEL_H;
        let finite = p.points.iter().map(|q| q.1).filter(|v| v.is_finite());
        let (mut lo, mut hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        if let Some((r, _)) = &p.reference {
            (lo, hi) = (lo.min(*r), hi.max(*r));
        }
        if p.from_zero {
            (lo, hi) = (lo.min(0.0), hi.max(0.0));
        }
        if !(lo.is_finite() && hi.is_finite()) {
            (lo, hi) = (0.0, 1.0);
        }
        let y_step = if log {
            ((hi - lo) / 4.0).ceil().max(1.0)
        } else {
            nice_at_least(((hi - lo) / 4.0).max(1e-9))
        };
        let (lo, hi) = (
            (lo / y_step).floor() * y_step,
            (hi / y_step).ceil() * y_step,
        );
        let hi = if hi > lo { hi } else { lo + 1.0 };
        let y_of = |v: f64| bottom - (v - lo) / (hi - lo) * PANEL_H;
        w!(
            out,
            r#"<g class="panel" data-title="{}"><text x="{}" y="{}" font-weight="bold" fill="{}">{}</text>"#,
            escape(&p.title),
            N(LEFT),
            N(top - 8.0),
            colour::INK,
            escape(&p.title)
        );
        // Grid, ticks and labels.
        let mut grid = String::new();
        let mut labels = String::new();
        for t in multiples(0.0, t_end, t_step) {
            w!(grid, "M{} {}V{}", N(x_of(t)), N(top), N(bottom));
            if k + 1 == n_panels {
                w!(
                    labels,
                    r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                    N(x_of(t)),
                    N(bottom + 16.0),
                    label(t)
                );
            }
        }
        for v in multiples(lo, hi, y_step) {
            w!(grid, "M{} {}H{}", N(LEFT), N(y_of(v)), N(LEFT + PLOT_W));
            w!(
                labels,
                r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                N(LEFT - 6.0),
                N(y_of(v) + 3.5),
                label(if log { 10f64.powf(v) } else { v })
            );
        }
        w!(
            out,
            r#"<path d="{grid}" stroke="{}" stroke-width="0.6" fill="none"/><rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="{}"/><g fill="{}">{labels}</g>"#,
            colour::GRID,
            N(LEFT),
            N(top),
            N(PLOT_W),
            N(PANEL_H),
            colour::MUTED,
            colour::MUTED
        );
        if let Some((r, text)) = &p.reference {
            w!(
                out,
                r#"<path d="M{} {}H{}" stroke="{}" stroke-dasharray="4 3"/><text x="{}" y="{}" text-anchor="end" font-size="9" fill="{}">{}</text>"#,
                N(LEFT),
                N(y_of(*r)),
                N(LEFT + PLOT_W),
                colour::PERSON_EDGE,
                N(LEFT + PLOT_W - 4.0),
                N(y_of(*r) - 4.0),
                colour::PERSON_EDGE,
                escape(text)
            );
        }
        // The series, split at gaps, simplified to a quarter pixel.
        let mut d = String::new();
        for run in p.points.split(|q| !q.1.is_finite()) {
            let pts: Vec<[f64; 2]> = run.iter().map(|q| [x_of(q.0), y_of(q.1)]).collect();
            for (i, q) in simplify(&pts, 0.25).iter().enumerate() {
                w!(
                    d,
                    "{}{} {}",
                    if i == 0 { "M" } else { "L" },
                    N(q[0]),
                    N(q[1])
                );
            }
        }
        w!(
            out,
            r#"<path class="series" d="{d}" stroke="{}" stroke-width="1.6" fill="none" stroke-linejoin="round"/>"#,
            p.colour
        );
        if p.mark_min {
            let min = p
                .points
                .iter()
                .filter(|q| q.1.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some(&(t, v)) = min {
                let anchor = if x_of(t) > LEFT + PLOT_W * 0.7 {
                    "end"
                } else {
                    "start"
                };
                let dx = if anchor == "end" { -6.0 } else { 6.0 };
                w!(
                    out,
                    r#"<circle class="min" data-value="{}" cx="{}" cy="{}" r="3.5" fill="{}"/><text x="{}" y="{}" font-size="10" font-weight="bold" text-anchor="{anchor}" fill="{}">min {} m at {} s</text>"#,
                    label(v),
                    N(x_of(t)),
                    N(y_of(v)),
                    colour::INK,
                    N(x_of(t) + dx),
                    N(y_of(v) - 6.0),
                    colour::INK,
                    label((v * 1000.0).round() / 1000.0),
                    label(t)
                );
            }
        }
        out.push_str("</g>");
    }
    let last_bottom = TOP + panels.len() as f64 * (PANEL_H + PANEL_GAP) - PANEL_GAP;
    w!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle" fill="{}">time [s]</text>"#,
        N(LEFT + PLOT_W / 2.0),
        N(last_bottom + 34.0),
        colour::MUTED
    );
    out.push_str("</svg>\n");
    out
}
