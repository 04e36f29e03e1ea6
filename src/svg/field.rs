//! The potential-field layer: a sampled grid, contour levels, contour lines and force arrows.
//!
//! Potentials near obstacles grow like 1/d while the attraction is a gentle bowl, so the values
//! span orders of magnitude: levels are logarithmic (1-2-5 or finer per decade) whenever the
//! sampled range is wider than [`LOG_RATIO`], linear otherwise. Levels are placed between the
//! 1st and 99th percentile, so one huge sample next to a wall cannot flatten all the others.

use nalgebra::Point2;

use super::contour::{Grid, level_set, simplify};
use super::frame::{Frame, multiples, nice_at_least};
use crate::geometry::Real;

/// The potential field at one point, as the planner computes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSample {
    /// Potential U at the point (any unit; drawn on log levels when it spans decades).
    pub potential: Real,
    /// Force F = −∇U at the point (drawn as a unit arrow, coloured by |F|).
    pub force: [Real; 2],
}

/// Above this max/min ratio of the sampled potential, levels are logarithmic.
const LOG_RATIO: f64 = 30.0;
/// Above this max/min ratio of the arrows' magnitudes, their colours are logarithmic: a
/// bounded attraction keeps most arrows near one value, and only a log scale still tells
/// them apart from the few strong ones next to obstacles.
const ARROW_LOG_RATIO: f64 = 4.0;
/// At most this many contour levels: more is unreadable.
const MAX_LEVELS: usize = 16;
/// Smallest sample spacing [m]: finer than this shows nothing a trolley cares about.
const MIN_CELL_M: f64 = 0.04;
/// Contour polylines are simplified to this tolerance [px]: invisible, and halves the file.
const SIMPLIFY_PX: f64 = 0.3;

/// How finely to sample the field.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Resolution {
    /// Contour samples along the floor's longer side.
    pub contour_samples: usize,
    /// Arrows along the floor's longer side.
    pub arrows: usize,
}

/// One force arrow, in floor coordinates.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Arrow {
    /// Arrow centre [m].
    pub at: [f64; 2],
    /// Unit direction of the force.
    pub dir: [f64; 2],
    /// Where the magnitude falls in the legend's range, `[0, 1]`.
    pub strength: f64,
}

/// The field as drawn: levels, their lines, and arrows.
#[derive(Debug, Clone, Default)]
pub(crate) struct FieldLayer {
    /// Contour levels, ascending.
    pub levels: Vec<f64>,
    /// Whether the levels are logarithmic.
    pub log: bool,
    /// `(level index, polyline [m])`.
    pub lines: Vec<(usize, Vec<[f64; 2]>)>,
    /// Force arrows.
    pub arrows: Vec<Arrow>,
    /// The force magnitudes at the ends of the arrow colour scale, and whether it is logarithmic.
    pub force_range: Option<(f64, f64, bool)>,
}

/// Samples `field` over the frame's floor and builds the layer.
pub(crate) fn build(
    frame: &Frame,
    field: &dyn Fn(Point2<Real>) -> Option<FieldSample>,
    res: Resolution,
) -> FieldLayer {
    let (w, h) = (frame.width_m(), frame.height_m());
    let long = w.max(h);
    let cell = (long / res.contour_samples.max(2) as f64).max(MIN_CELL_M);
    let nx = ((w / cell).round() as usize).max(1) + 1;
    let ny = ((h / cell).round() as usize).max(1) + 1;
    let (hx, hy) = (w / (nx - 1) as f64, h / (ny - 1) as f64);
    let at = |x: f64, y: f64| field(Point2::new(x as Real, y as Real));
    let grid = Grid::sample((nx, ny), (frame.x_min, frame.y_min), (hx, hy), |x, y| {
        at(x, y).map(|s| f64::from(s.potential))
    });

    // Levels come from samples with data all round them (two cells each way): next to an
    // obstacle the potential climbs steeply within a cell or two, and a level that lives only
    // in that sliver cannot be drawn whole at this resolution (it came out in dashes or
    // zigzags). Such levels are left out; the legend's range says which are drawn.
    const MARGIN: usize = 2;
    let mut values: Vec<f64> = Vec::with_capacity(grid.values.len());
    for j in 0..ny {
        for i in 0..nx {
            let Some(v) = grid.values[j * nx + i] else {
                continue;
            };
            let (i0, i1) = (i.saturating_sub(MARGIN), (i + MARGIN).min(nx - 1));
            let (j0, j1) = (j.saturating_sub(MARGIN), (j + MARGIN).min(ny - 1));
            let inner = (j0..=j1).all(|jj| (i0..=i1).all(|ii| grid.values[jj * nx + ii].is_some()));
            if inner {
                values.push(v);
            }
        }
    }
    let (levels, log) = levels(&mut values);
    // Contour in log space when the levels are logarithmic: the potential is closer to linear
    // in ln U between two samples, so the interpolated crossings sit where they should.
    let grid = if log {
        Grid {
            values: grid
                .values
                .iter()
                .map(|v| v.map(|v| v.max(f64::MIN_POSITIVE).ln()))
                .collect(),
            ..grid
        }
    } else {
        grid
    };
    // A missing sample next to present ones is extrapolated linearly from the two samples
    // beyond it (in ln U on log levels). Toward an obstacle the potential climbs steeply, so a
    // level crossing the last cell before it then closes around the obstacle there, instead of
    // breaking into dashes wherever a cell has a missing corner; along a wall that does not
    // repel, lines simply run on to it. Only that first ring is filled: lines never go deeper.
    let grid = fill_first_ring(grid);
    let tol = SIMPLIFY_PX / frame.scale;
    let mut lines = Vec::new();
    for (k, &level) in levels.iter().enumerate() {
        let l = if log { level.ln() } else { level };
        for line in level_set(&grid, l) {
            let line = simplify(&line, tol);
            if line.len() >= 2 {
                lines.push((k, line));
            }
        }
    }

    let spacing = long / res.arrows.max(1) as f64;
    let (ax, ay) = (
        (w / spacing).floor().max(1.0),
        (h / spacing).floor().max(1.0),
    );
    let (ox, oy) = (
        frame.x_min + (w - (ax - 1.0) * spacing) / 2.0,
        frame.y_min + (h - (ay - 1.0) * spacing) / 2.0,
    );
    let mut raw = Vec::new();
    for j in 0..ay as usize {
        for i in 0..ax as usize {
            let p = [ox + i as f64 * spacing, oy + j as f64 * spacing];
            let Some(s) = at(p[0], p[1]) else { continue };
            let (fx, fy) = (f64::from(s.force[0]), f64::from(s.force[1]));
            let m = fx.hypot(fy);
            if m.is_finite() && m > 0.0 {
                raw.push((p, [fx / m, fy / m], m));
            }
        }
    }
    let mut mags: Vec<f64> = raw.iter().map(|r| r.2).collect();
    mags.sort_by(f64::total_cmp);
    let force_range = (!mags.is_empty()).then(|| {
        let (mut lo, mut hi) = (percentile(&mags, 0.05), percentile(&mags, 0.95));
        // A bounded attraction makes most arrows equally strong: then the percentiles meet,
        // and the full range shows where repulsion or the goal changes the force.
        if hi - lo <= 1e-3 * hi {
            (lo, hi) = (mags[0], mags[mags.len() - 1]);
        }
        (lo, hi, hi > lo * ARROW_LOG_RATIO)
    });
    let arrows = raw
        .into_iter()
        .map(|(at, dir, m)| {
            let strength = match force_range {
                Some((lo, hi, true)) => (m.ln() - lo.ln()) / (hi.ln() - lo.ln()),
                Some((lo, hi, false)) if hi > lo => (m - lo) / (hi - lo),
                _ => 0.5,
            };
            Arrow {
                at,
                dir,
                strength: strength.clamp(0.0, 1.0),
            }
        })
        .collect();
    FieldLayer {
        levels,
        log,
        lines,
        arrows,
        force_range,
    }
}

/// Gives each missing sample with a present 4-neighbour `n` the value `2·n − n₂`, `n₂` the
/// sample beyond `n` (or `n` alone when there is none), averaged over the directions that
/// have one. (The largest instead drew zigzags where two directions disagree.)
fn fill_first_ring(grid: Grid) -> Grid {
    let (nx, ny) = (grid.nx as isize, grid.ny as isize);
    let at = |i: isize, j: isize| {
        (i >= 0 && j >= 0 && i < nx && j < ny)
            .then(|| grid.values[(j * nx + i) as usize])
            .flatten()
    };
    let mut values = grid.values.clone();
    for j in 0..ny {
        for i in 0..nx {
            if at(i, j).is_some() {
                continue;
            }
            let (mut sum, mut n_dirs) = (0.0, 0_u32);
            for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
                let Some(n) = at(i + di, j + dj) else {
                    continue;
                };
                sum += at(i + 2 * di, j + 2 * dj).map_or(n, |n2| 2.0 * n - n2);
                n_dirs += 1;
            }
            values[(j * nx + i) as usize] = (n_dirs > 0).then(|| sum / f64::from(n_dirs));
        }
    }
    Grid { values, ..grid }
}

/// Linear-interpolated percentile `q ∈ [0, 1]` of sorted, non-empty `v`.
fn percentile(v: &[f64], q: f64) -> f64 {
    let x = q * (v.len() - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(v.len() - 1);
    v[i] + (v[j] - v[i]) * (x - i as f64)
}

/// Contour levels for these samples, ascending, and whether they are logarithmic.
pub(crate) fn levels(values: &mut [f64]) -> (Vec<f64>, bool) {
    if values.is_empty() {
        return (Vec::new(), false);
    }
    values.sort_by(f64::total_cmp);
    let (lo, hi) = (percentile(values, 0.01), percentile(values, 0.99));
    if hi <= lo {
        return (Vec::new(), false);
    }
    if lo > 0.0 && hi / lo > LOG_RATIO {
        let decades = (hi / lo).log10();
        let mantissas: &[f64] = match decades {
            d if d <= 2.5 => &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0],
            d if d <= 5.0 => &[1.0, 2.0, 5.0],
            _ => &[1.0],
        };
        let every = (decades / MAX_LEVELS as f64).ceil().max(1.0) as i64;
        let (e0, e1) = (lo.log10().floor() as i64, hi.log10().ceil() as i64);
        let mut out = Vec::new();
        for e in (e0..=e1).filter(|e| e.rem_euclid(every) == 0) {
            for m in mantissas {
                let v = m * 10f64.powi(e as i32);
                if v >= lo && v <= hi {
                    out.push(v);
                }
            }
        }
        // Never more than MAX_LEVELS: thin evenly, keeping the ends.
        if out.len() > MAX_LEVELS {
            let k = out.len().div_ceil(MAX_LEVELS);
            out = out.into_iter().step_by(k).collect();
        }
        return (out, true);
    }
    let step = nice_at_least((hi - lo) / (MAX_LEVELS - 4) as f64);
    let out = multiples(lo, hi, step)
        .into_iter()
        .filter(|v| *v > lo && *v < hi)
        .collect();
    (out, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wide_ranges_get_log_levels_narrow_ones_linear() {
        let mut wide: Vec<f64> = (0..1000)
            .map(|i| 10f64.powf(f64::from(i) / 250.0))
            .collect();
        let (lv, log) = levels(&mut wide);
        assert!(log);
        assert!(lv.len() >= 6 && lv.len() <= MAX_LEVELS, "{lv:?}");
        assert!(lv.windows(2).all(|w| w[0] < w[1]));
        // 1-2-5 per decade over ~4 decades.
        assert!(
            lv.contains(&10.0) && lv.contains(&20.0) && lv.contains(&50.0),
            "{lv:?}"
        );

        let mut narrow: Vec<f64> = (0..100).map(|i| 5.0 + f64::from(i) / 10.0).collect();
        let (lv, log) = levels(&mut narrow);
        assert!(!log);
        assert!(lv.len() >= 4 && lv.len() <= MAX_LEVELS, "{lv:?}");
        assert!(lv.iter().all(|v| *v > 5.0 && *v < 15.0));

        let mut flat = vec![3.0; 50];
        assert!(levels(&mut flat).0.is_empty());
        assert!(levels(&mut []).0.is_empty());
    }

    #[test]
    fn lines_close_around_an_obstacle_instead_of_breaking() {
        // U = 1/d around a disc of radius 1, no data inside; level 15 (d = 1/15 m) runs
        // through the cells right next to the disc, many of which have a corner without data.
        // Measured: 16 pieces without the fill (4 at level 10, 12 at level 50), 1 with it.
        let n = 41;
        let g = Grid::sample((n, n), (-2.0, -2.0), (0.1, 0.1), |x, y| {
            let d = x.hypot(y) - 1.0;
            (d > 0.0).then(|| 1.0 / d)
        });
        let broken = level_set(&g, 15.0);
        assert!(
            broken.len() > 1,
            "without the fill the line breaks: {}",
            broken.len()
        );
        let whole = level_set(&fill_first_ring(g), 15.0);
        assert_eq!(whole.len(), 1, "one piece");
        let line = &whole[0].clone();
        assert_eq!(line.first(), line.last(), "closed");
        for p in line {
            // Within a cell of the true circle r = 1 + 1/15, and never inside the disc.
            let r = p[0].hypot(p[1]);
            assert!(
                r > 1.0 && (r - (1.0 + 1.0 / 15.0)).abs() < 0.1,
                "{p:?} at r = {r}"
            );
        }
    }

    #[test]
    fn a_saturated_force_still_gets_a_colour_range() {
        let frame = Frame::fit([[0.0, 0.0], [10.0, 10.0]], 500.0, 500.0, 0.0, 0.0);
        // |F| = 1 everywhere except a stronger patch near x < 1.
        let f = |p: Point2<Real>| {
            let m = if p.x < 1.0 { 3.0 } else { 1.0 };
            Some(FieldSample {
                potential: p.x + 1.0,
                force: [m, 0.0],
            })
        };
        let layer = build(
            &frame,
            &f,
            Resolution {
                contour_samples: 20,
                arrows: 20,
            },
        );
        let (lo, hi, _) = layer.force_range.unwrap();
        assert_eq!((lo, hi), (1.0, 3.0));
        assert!(layer.arrows.iter().any(|a| a.strength == 0.0));
        assert!(layer.arrows.iter().any(|a| a.strength == 1.0));
    }

    #[test]
    fn arrows_point_along_the_force_and_skip_obstacles() {
        let frame = Frame::fit([[0.0, 0.0], [10.0, 10.0]], 500.0, 500.0, 0.0, 0.0);
        // Bowl toward (5, 5); a hole of radius 1 around (2, 2).
        let f = |p: Point2<Real>| {
            let (x, y) = (f64::from(p.x), f64::from(p.y));
            if (x - 2.0).hypot(y - 2.0) < 1.0 {
                return None;
            }
            Some(FieldSample {
                potential: (0.5 * ((x - 5.0).powi(2) + (y - 5.0).powi(2))) as Real,
                force: [(5.0 - x) as Real, (5.0 - y) as Real],
            })
        };
        let layer = build(
            &frame,
            &f,
            Resolution {
                contour_samples: 80,
                arrows: 10,
            },
        );
        assert!(!layer.arrows.is_empty() && layer.arrows.len() < 100);
        for a in &layer.arrows {
            assert!(
                (a.at[0] - 2.0).hypot(a.at[1] - 2.0) >= 1.0,
                "arrow in the hole"
            );
            let to_centre = [5.0 - a.at[0], 5.0 - a.at[1]];
            assert!(a.dir[0] * to_centre[0] + a.dir[1] * to_centre[1] > 0.0);
            assert!((a.dir[0].hypot(a.dir[1]) - 1.0).abs() < 1e-9);
        }
        assert!(!layer.lines.is_empty());
        // Every contour point is on its level's circle around (5, 5) — the bowl is radial —
        // except in the one cell (1/8 m) next to the hole, which counts as rising steeply, as
        // an obstacle's potential does; there a line may close around the hole.
        for (k, line) in &layer.lines {
            let r = (2.0 * layer.levels[*k]).sqrt();
            for p in line {
                let off_level = ((p[0] - 5.0).hypot(p[1] - 5.0) - r).abs() >= 0.05;
                let by_hole = (p[0] - 2.0).hypot(p[1] - 2.0) < 1.0 + 0.125 * 2f64.sqrt();
                assert!(!off_level || by_hole, "{p:?} on level {}", layer.levels[*k]);
            }
        }
    }
}
