//! Every public scenario, planned by the improved field (and the classic baseline), re-checked
//! by an independent recomputation written here in f64 (not the crate's geometry): starts at
//! the start, no over-long step, no collision at any row or mid-step, `reached` and
//! `min_clearance_m` truthful, the hold rule kept. Plus property tests on generated floors and
//! malformed scenarios.

mod support;

use proptest::prelude::*;
use tillway::planner::scenario::{
    Goal, HoldZone, MovingShape, ObstacleKind, PlanResult, Scenario, Shape, TrolleySpec,
};
use tillway::planner::{FieldKind, PlanError, PlannerConfig, plan, plan_json};

use support::scenarios;

fn public_scenarios() -> Vec<Scenario> {
    let mut out: Vec<Scenario> = scenarios::files()
        .into_iter()
        .map(|(_, text)| serde_json::from_str(&text).unwrap())
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    assert!(out.len() >= 10);
    out
}

// ---- independent geometry, f64 ----

fn offset(m: &MovingShape, t: f64) -> (f64, f64) {
    let t0 = f64::from(m.start_after_s);
    let t1 = m.stop_after_s.map_or(f64::INFINITY, f64::from);
    let moved = (t - t0).max(0.0).min(t1 - t0);
    (
        f64::from(m.velocity[0]) * moved,
        f64::from(m.velocity[1]) * moved,
    )
}

/// Signed distance from (x, y) to the shape's surface, negative inside.
fn signed(shape: &Shape, x: f64, y: f64) -> f64 {
    match shape {
        Shape::Circle { center, radius } => {
            (x - f64::from(center[0])).hypot(y - f64::from(center[1])) - f64::from(*radius)
        }
        Shape::Polygon(v) => {
            let n = v.len();
            let mut best = f64::INFINITY;
            let mut inside = false;
            for i in 0..n {
                let (ax, ay) = (f64::from(v[i][0]), f64::from(v[i][1]));
                let (bx, by) = (f64::from(v[(i + 1) % n][0]), f64::from(v[(i + 1) % n][1]));
                let (dx, dy) = (bx - ax, by - ay);
                let s = (((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
                best = best.min((x - ax - s * dx).hypot(y - ay - s * dy));
                if (ay > y) != (by > y) && x < ax + (y - ay) * dx / dy {
                    inside = !inside;
                }
            }
            if inside { -best } else { best }
        }
    }
}

fn clearance(sc: &Scenario, x: f64, y: f64, t: f64) -> f64 {
    let [lo, hi] = sc.bounds;
    let mut c = (x - f64::from(lo[0]))
        .min(f64::from(hi[0]) - x)
        .min(y - f64::from(lo[1]))
        .min(f64::from(hi[1]) - y);
    for s in &sc.static_obstacles {
        c = c.min(signed(s, x, y));
    }
    for m in &sc.dynamic_obstacles {
        let (ox, oy) = offset(m, t);
        c = c.min(signed(&m.shape, x - ox, y - oy));
    }
    c - f64::from(sc.trolley.radius)
}

fn hold_occupied(sc: &Scenario, h: &HoldZone, t: f64) -> bool {
    sc.dynamic_obstacles.iter().any(|m| {
        let (ox, oy) = offset(m, t);
        m.kind == ObstacleKind::Trolley
            && signed(
                &m.shape,
                f64::from(h.center[0]) - ox,
                f64::from(h.center[1]) - oy,
            ) <= f64::from(h.radius)
    })
}

/// What an outside checker finds: (reached, min clearance) and every broken rule.
fn check(sc: &Scenario, r: &PlanResult) -> (bool, f64, Vec<String>) {
    let mut problems = Vec::new();
    let p = &r.path;
    assert!(!p.is_empty(), "{}: empty path", sc.name);
    if p[0] != [0.0, sc.trolley.start[0], sc.trolley.start[1]] {
        problems.push(format!("starts at {:?}", p[0]));
    }
    let vmax = f64::from(sc.trolley.max_speed);
    let amax = sc.trolley.max_accel.map(f64::from);
    let mut min_c = f64::INFINITY;
    // Version 2: v_k = (p_k − p_{k−1})/(t_k − t_{k−1}), v_0 = 0 (it starts at rest).
    let mut v_prev = (0.0, 0.0);
    for (i, row) in p.iter().enumerate() {
        let [t, x, y] = row.map(f64::from);
        min_c = min_c.min(clearance(sc, x, y, t));
        if i > 0 {
            let [pt, px, py] = p[i - 1].map(f64::from);
            let step = (x - px).hypot(y - py);
            if t <= pt {
                problems.push(format!("time stands still at {t}"));
            }
            if step > vmax * (t - pt) {
                problems.push(format!("step {step} m in {} s at t={t}", t - pt));
            }
            let v = ((x - px) / (t - pt), (y - py) / (t - pt));
            let accel = (v.0 - v_prev.0).hypot(v.1 - v_prev.1) / (t - pt);
            if let Some(a) = amax
                && accel > a * (1.0 + 1e-3) + 1e-6
            {
                problems.push(format!("accelerates {accel:.3} m/s² at t={t} (limit {a})"));
            }
            v_prev = v;
            min_c = min_c.min(clearance(
                sc,
                (x + px) / 2.0,
                (y + py) / 2.0,
                (t + pt) / 2.0,
            ));
        }
        if t > f64::from(sc.max_time_s) + 1e-6 {
            problems.push(format!("runs past max_time_s at t={t}"));
        }
    }
    let mut gi = 0;
    let mut reached_at = Vec::new();
    for row in p {
        let [t, x, y] = row.map(f64::from);
        if let Some(g) = sc.goals.get(gi)
            && (x - f64::from(g.at[0])).hypot(y - f64::from(g.at[1])) <= f64::from(g.tolerance)
        {
            reached_at.push(t);
            gi += 1;
        }
    }
    let reached = gi == sc.goals.len();
    for (k, g) in sc.goals.iter().enumerate().skip(1) {
        let (Some(h), Some(&t_prev)) = (&g.hold_while_occupied, reached_at.get(k - 1)) else {
            continue;
        };
        let prev = &sc.goals[k - 1];
        for row in p {
            let [t, x, y] = row.map(f64::from);
            if t <= t_prev {
                continue;
            }
            if !hold_occupied(sc, h, t) {
                break;
            }
            let d = (x - f64::from(prev.at[0])).hypot(y - f64::from(prev.at[1]));
            if d > f64::from(prev.tolerance) + vmax * f64::from(sc.dt) + 0.5 {
                problems.push(format!(
                    "leaves for goal {k} at t={t} while the zone is held"
                ));
                break;
            }
        }
    }
    if r.reached != reached {
        problems.push(format!("reports reached={} but {reached}", r.reached));
    }
    if min_c < 0.0 {
        problems.push(format!("collides: {min_c:.4} m"));
    } else if let Some(margin) = sc.trolley.clearance.map(f64::from)
        && min_c < margin - 1e-6
    {
        problems.push(format!("inside the margin: {min_c:.4} m < {margin} m"));
    }
    if (f64::from(r.min_clearance_m) - min_c).abs() > 1e-3 {
        problems.push(format!(
            "reports min_clearance_m={} but recomputed {min_c}",
            r.min_clearance_m
        ));
    }
    if let (true, Some(t)) = (reached, r.time_s)
        && (f64::from(t) - reached_at.last().unwrap()).abs() > 1e-6
    {
        problems.push(format!("reports time_s={t}, path says {reached_at:?}"));
    }
    (reached, min_c, problems)
}

#[test]
fn improved_planner_solves_every_public_scenario() {
    let cfg = PlannerConfig::default();
    for sc in public_scenarios() {
        let r = plan(&sc, &cfg, FieldKind::Improved).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
        let (reached, min_c, problems) = check(&sc, &r);
        assert!(reached, "{} not reached", sc.name);
        assert!(min_c >= 0.0, "{} collides: {min_c}", sc.name);
        assert!(problems.is_empty(), "{}: {problems:?}", sc.name);
    }
}

/// The public scenarios as a physical trolley must drive them: version 2, `max_accel` 1.5 m/s²
/// and `clearance` 0.05 m.
fn physical(sc: &Scenario) -> Scenario {
    let mut sc = sc.clone();
    sc.trolley.max_accel = Some(1.5);
    sc.trolley.clearance = Some(0.05);
    sc
}

#[test]
fn improved_planner_solves_every_public_scenario_as_a_physical_trolley() {
    let cfg = PlannerConfig::default();
    let mut failures = Vec::new();
    for sc in public_scenarios().iter().map(physical) {
        let r = plan(&sc, &cfg, FieldKind::Improved).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
        let (reached, min_c, problems) = check(&sc, &r);
        if !reached || !problems.is_empty() {
            failures.push(format!(
                "{}: reached {reached}, clearance {min_c:.3}, {problems:?}",
                sc.name
            ));
        }
        // It starts from rest and comes to rest on the last goal.
        let last = r.path[r.path.len() - 1];
        let before = r.path[r.path.len() - 2];
        assert_eq!(&last[1..], &before[1..], "{} ends moving", sc.name);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A version 2 trolley may ask for a clearance alone, with no acceleration limit: the ideal
/// trolley then keeps that clearance too, from people as from shelves, however wide (here
/// 0.5 m, far beyond the planner's own margins).
#[test]
fn a_clearance_without_an_acceleration_limit_is_kept() {
    let cfg = PlannerConfig::default();
    let mut failures = Vec::new();
    let dynamic = public_scenarios()
        .into_iter()
        .filter(|sc| !sc.dynamic_obstacles.is_empty());
    let mut n = 0;
    for mut sc in dynamic {
        sc.trolley.clearance = Some(0.5);
        sc.trolley.max_accel = None;
        n += 1;
        let r = plan(&sc, &cfg, FieldKind::Improved).unwrap_or_else(|e| panic!("{}: {e}", sc.name));
        let (reached, min_c, problems) = check(&sc, &r);
        if !reached || !problems.is_empty() {
            failures.push(format!(
                "{}: reached {reached}, clearance {min_c:.3}, {problems:?}",
                sc.name
            ));
        }
    }
    assert!(n >= 3, "only {n} public scenarios with people");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn classic_baseline_is_truthful_and_never_collides() {
    let cfg = PlannerConfig::default();
    let mut reached = 0;
    for sc in public_scenarios() {
        let r = plan(&sc, &cfg, FieldKind::Classic).unwrap();
        let (ok, min_c, problems) = check(&sc, &r);
        assert!(min_c >= 0.0, "{} collides: {min_c}", sc.name);
        assert!(problems.is_empty(), "{}: {problems:?}", sc.name);
        reached += usize::from(ok);
    }
    // The textbook failures (collinear minimum, U trap) must show: the baseline is classical.
    assert!(
        reached < 10,
        "the classic field should not solve every scenario"
    );
}

#[test]
fn improved_arrives_near_the_earliest_time_on_a_near_shortest_path() {
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(scenarios::dir().join("expected.json")).unwrap(),
    )
    .unwrap();
    for sc in public_scenarios() {
        let r = plan(&sc, &PlannerConfig::default(), FieldKind::Improved).unwrap();
        let e = &expected[&sc.name];
        let (earliest, shortest) = (
            e["earliest_s"].as_f64().unwrap(),
            e["shortest_m"].as_f64().unwrap(),
        );
        let t = f64::from(r.time_s.unwrap());
        let len = f64::from(r.path_length_m);
        assert!(
            t <= earliest * 1.25 + 1.0,
            "{}: {t} s vs earliest {earliest} s",
            sc.name
        );
        assert!(
            len <= shortest * 1.15 + 0.5,
            "{}: {len} m vs shortest {shortest} m",
            sc.name
        );
    }
}

// ---- malformed scenarios ----

fn base() -> Scenario {
    Scenario {
        name: "t".into(),
        description: String::new(),
        bounds: [[0.0, 0.0], [10.0, 10.0]],
        dt: 0.25,
        max_time_s: 30.0,
        trolley: TrolleySpec {
            start: [1.0, 1.0],
            radius: 0.25,
            max_speed: 1.2,
            max_accel: None,
            clearance: None,
        },
        goals: vec![Goal {
            at: [8.0, 8.0],
            tolerance: 0.2,
            hold_while_occupied: None,
        }],
        static_obstacles: vec![],
        dynamic_obstacles: vec![],
    }
}

fn rect(x0: f32, y0: f32, x1: f32, y1: f32) -> Shape {
    Shape::Polygon(vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
}

#[test]
fn malformed_scenarios_get_clear_errors() {
    let cfg = PlannerConfig::default();
    let e = plan_json("{ not json", &cfg, FieldKind::Improved).unwrap_err();
    assert!(matches!(e, PlanError::Json(_)), "{e}");
    let e = plan_json(r#"{"name":"x"}"#, &cfg, FieldKind::Improved).unwrap_err();
    assert!(matches!(e, PlanError::Json(_)), "{e}");

    let mut sc = base();
    sc.static_obstacles = vec![
        rect(4.0, 4.0, 5.0, 5.0),
        Shape::Polygon(vec![[2.0, 2.0], [3.0, 3.0], [3.0, 2.0], [2.0, 3.0]]),
    ];
    let e = plan(&sc, &cfg, FieldKind::Improved).unwrap_err();
    assert!(e.to_string().contains("static_obstacles[1]"), "{e}");
    assert!(e.to_string().contains("not simple"), "{e}");

    let mut sc = base();
    sc.static_obstacles = vec![rect(0.5, 0.5, 2.0, 2.0)];
    let e = plan(&sc, &cfg, FieldKind::Improved).unwrap_err();
    assert!(matches!(e, PlanError::StartBlocked { .. }), "{e}");

    let mut sc = base();
    sc.dynamic_obstacles = vec![MovingShape {
        shape: Shape::Circle {
            center: [1.2, 1.0],
            radius: 0.3,
        },
        velocity: [0.0, 0.0],
        start_after_s: 0.0,
        stop_after_s: None,
        kind: ObstacleKind::Person,
    }];
    assert!(matches!(
        plan(&sc, &cfg, FieldKind::Improved),
        Err(PlanError::StartBlocked { .. })
    ));

    // A goal walled in on every side.
    let mut sc = base();
    sc.static_obstacles = vec![
        rect(6.5, 6.5, 9.5, 7.0),
        rect(6.5, 9.0, 9.5, 9.5),
        rect(6.5, 7.0, 7.0, 9.0),
        rect(9.0, 7.0, 9.5, 9.0),
    ];
    let e = plan(&sc, &cfg, FieldKind::Improved).unwrap_err();
    assert!(matches!(e, PlanError::Unreachable { index: 0, .. }), "{e}");

    let mut sc = base();
    sc.goals[0].at = [4.5, 4.5];
    sc.static_obstacles = vec![rect(4.0, 4.0, 5.0, 5.0)];
    assert!(matches!(
        plan(&sc, &cfg, FieldKind::Improved),
        Err(PlanError::GoalBlocked { index: 0, .. })
    ));

    for (dt, max_t) in [(0.0, 10.0), (f32::NAN, 10.0), (0.1, -1.0), (1e-9, 1e9)] {
        let mut sc = base();
        sc.dt = dt;
        sc.max_time_s = max_t;
        assert!(
            plan(&sc, &cfg, FieldKind::Improved).is_err(),
            "dt={dt} max={max_t}"
        );
    }
    let mut sc = base();
    sc.goals.clear();
    assert!(plan(&sc, &cfg, FieldKind::Improved).is_err());
    let mut sc = base();
    sc.trolley.radius = -0.1;
    assert!(plan(&sc, &cfg, FieldKind::Improved).is_err());
}

#[test]
fn a_goal_nobody_leaves_is_not_reached_and_the_run_stops_at_max_time() {
    // A person stands on the goal for ever: the trolley waits near it, and gives up in time.
    let mut sc = base();
    sc.dynamic_obstacles = vec![MovingShape {
        shape: Shape::Circle {
            center: [8.0, 8.0],
            radius: 0.4,
        },
        velocity: [0.0, 0.0],
        start_after_s: 0.0,
        stop_after_s: None,
        kind: ObstacleKind::Person,
    }];
    for kind in [FieldKind::Improved, FieldKind::Classic] {
        let r = plan(&sc, &PlannerConfig::default(), kind).unwrap();
        let (reached, min_c, problems) = check(&sc, &r);
        assert!(!reached && !r.reached && r.time_s.is_none());
        assert!(min_c >= 0.0 && problems.is_empty(), "{problems:?}");
        assert!(r.path.last().unwrap()[0] <= sc.max_time_s);
        assert_eq!(r.path.len(), (sc.max_time_s / sc.dt) as usize + 1);
    }
}

#[test]
fn hold_rule_waits_for_the_till_to_clear() {
    // Second leg held while a trolley sits at the till until t = 10 s, then drives off.
    let mut sc = base();
    sc.goals = vec![
        Goal {
            at: [3.0, 5.0],
            tolerance: 0.3,
            hold_while_occupied: None,
        },
        Goal {
            at: [8.0, 5.0],
            tolerance: 0.3,
            hold_while_occupied: Some(HoldZone {
                center: [8.0, 5.0],
                radius: 2.0,
            }),
        },
    ];
    sc.dynamic_obstacles = vec![MovingShape {
        shape: rect(7.6, 4.6, 8.4, 5.4),
        velocity: [0.0, 1.0],
        start_after_s: 10.0,
        stop_after_s: Some(14.0),
        kind: ObstacleKind::Trolley,
    }];
    let r = plan(&sc, &PlannerConfig::default(), FieldKind::Improved).unwrap();
    let (reached, min_c, problems) = check(&sc, &r);
    assert!(
        reached && min_c >= 0.0 && problems.is_empty(),
        "{problems:?}"
    );
    // It cannot leave before the zone clears (the other trolley is > 2 m off after t ≈ 11.6 s).
    assert!(r.time_s.unwrap() > 12.0, "{:?}", r.time_s);
}

// ---- property tests on generated floors ----

/// A floor of gondola rows with aisles, a cross aisle top and bottom, bins, a concave bay and
/// walking people; the start bottom-left, the goal chosen among free places.
#[derive(Debug, Clone)]
struct Floor {
    sc: Scenario,
}

fn floor() -> impl Strategy<Value = Floor> {
    (
        2usize..6,                                                              // gondola columns
        prop::collection::vec(0.0f32..1.0, 0..4), // bins (relative positions)
        prop::collection::vec((0.0f32..1.0, 0.3f32..0.9, any::<bool>()), 0..4), // people
        0usize..4,                                // goal choice
        any::<bool>(),                            // concave bay present
        any::<bool>(),                            // serpentine: rows alternately touch a wall
    )
        .prop_map(|(cols, bins, people, goal_pick, bay, serpentine)| {
            let aisle = 2.0f32;
            let width = 4.0 + cols as f32 * (1.0 + aisle) + 8.0;
            let height = 16.0f32;
            let mut statics = Vec::new();
            let mut xs = Vec::new();
            for c in 0..cols {
                let x = 3.0 + c as f32 * (1.0 + aisle);
                xs.push(x);
                let (y0, y1) = match (serpentine, c % 2) {
                    (false, _) => (4.0, 12.0),
                    (true, 0) => (0.0, 12.0),
                    (true, _) => (4.0, 16.0),
                };
                statics.push(rect(x, y0, x + 1.0, y1));
            }
            let x_end = 3.0 + cols as f32 * (1.0 + aisle);
            // Concave bay opening west, east of the rows: goal may sit behind or inside it.
            if bay {
                let bx = x_end + 1.5;
                statics.push(rect(bx, 5.0, bx + 3.0, 5.5));
                statics.push(rect(bx, 10.5, bx + 3.0, 11.0));
                statics.push(rect(bx + 2.5, 5.5, bx + 3.0, 10.5));
            }
            for (k, b) in bins.iter().enumerate() {
                // Bins in the bottom cross aisle, spaced out.
                let x = 3.0 + b * (x_end - 3.0);
                let y = if k % 2 == 0 { 2.0 } else { 14.0 };
                statics.push(Shape::Circle {
                    center: [x, y],
                    radius: 0.35,
                });
            }
            let goals = [
                [x_end + 5.5, 8.0],        // behind the bay's back wall (or open floor)
                [x_end + 3.0, 8.0],        // inside the bay (or open floor)
                [xs[cols / 2] + 2.0, 8.0], // inside an aisle
                [width - 1.5, 14.5],
            ];
            let dynamic = people
                .iter()
                .map(|&(fx, v, up)| MovingShape {
                    // Walk up or down an aisle, then stop (people pause to shop).
                    shape: Shape::Circle {
                        center: [
                            xs[((fx * cols as f32) as usize).min(cols - 1)] + 2.0,
                            if up { 1.0 } else { 15.0 },
                        ],
                        radius: 0.3,
                    },
                    velocity: [0.0, if up { v } else { -v }],
                    start_after_s: 0.0,
                    stop_after_s: Some(12.0),
                    kind: ObstacleKind::Person,
                })
                .collect();
            Floor {
                sc: Scenario {
                    name: "generated".into(),
                    description: String::new(),
                    bounds: [[0.0, 0.0], [width, height]],
                    dt: 0.25,
                    max_time_s: 240.0,
                    trolley: TrolleySpec {
                        start: [1.0, 1.0],
                        radius: 0.25,
                        max_speed: 1.2,
                        max_accel: None,
                        clearance: None,
                    },
                    goals: vec![Goal {
                        at: goals[goal_pick],
                        tolerance: 0.2,
                        hold_while_occupied: None,
                    }],
                    static_obstacles: statics,
                    dynamic_obstacles: dynamic,
                },
            }
        })
}

/// People may pause anywhere but on the goal itself (that goal would not be reachable).
fn goal_left_free(sc: &Scenario) -> bool {
    let g = sc.goals[0].at;
    sc.dynamic_obstacles.iter().all(|m| {
        let (dx, dy) = offset(m, 1e9);
        let Shape::Circle { center: c, .. } = m.shape else {
            return true;
        };
        (f64::from(c[0]) + dx - f64::from(g[0])).hypot(f64::from(c[1]) + dy - f64::from(g[1])) > 1.2
    })
}

// ---- a feasibility oracle, independent of the planner ----

/// Whether a scenario can be solved at all, and how early: the set of grid cells the trolley
/// can occupy grows by one move per macro step and is cut by the obstacles of that moment,
/// each inflated by the trolley's radius plus `margin_m` (reachable-set propagation in
/// space-time, as an outside checker does it). A floor it cannot solve is not held against the
/// planner. Single-goal scenarios without a hold rule only. Answers the earliest arrival [s].
fn feasible(sc: &Scenario, margin_m: f64) -> Option<f64> {
    const CELL: f64 = 0.1;
    assert_eq!(sc.goals.len(), 1, "the oracle takes one goal");
    assert!(sc.goals[0].hold_while_occupied.is_none());
    let [lo, hi] = sc.bounds.map(|p| p.map(f64::from));
    let (w, h) = (
        ((hi[0] - lo[0]) / CELL).floor() as usize,
        ((hi[1] - lo[1]) / CELL).floor() as usize,
    );
    let centre = |i: usize, j: usize| {
        (
            lo[0] + (j as f64 + 0.5) * CELL,
            lo[1] + (i as f64 + 0.5) * CELL,
        )
    };
    let r = f64::from(sc.trolley.radius) + margin_m;
    let static_free: Vec<bool> = (0..h * w)
        .map(|k| {
            let (x, y) = centre(k / w, k % w);
            let walls = (x - lo[0]).min(hi[0] - x).min(y - lo[1]).min(hi[1] - y);
            walls >= r && sc.static_obstacles.iter().all(|s| signed(s, x, y) >= r)
        })
        .collect();
    let (vmax, dt) = (f64::from(sc.trolley.max_speed), f64::from(sc.dt));
    let m = (CELL * 1.5 / (vmax * dt)).ceil().max(1.0);
    let step = m * dt;
    let reach = vmax * step / CELL;
    let offsets: Vec<(i64, i64)> = {
        let k = reach.floor() as i64;
        (-k..=k)
            .flat_map(|dy| (-k..=k).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= reach * reach + 1e-6)
            .collect()
    };
    let free_at = |t: f64| -> Vec<bool> {
        let mut free = static_free.clone();
        for o in &sc.dynamic_obstacles {
            for tt in [t, t - step / 2.0] {
                let (ox, oy) = offset(o, tt.max(0.0));
                let Shape::Circle { center, radius } = &o.shape else {
                    panic!("the oracle takes round people");
                };
                let (cx, cy) = (f64::from(center[0]) + ox, f64::from(center[1]) + oy);
                let rr = f64::from(*radius) + r;
                for (k, cell) in free.iter_mut().enumerate() {
                    let (x, y) = centre(k / w, k % w);
                    if (x - cx).abs() < rr && (y - cy).abs() < rr && (x - cx).hypot(y - cy) < rr {
                        *cell = false;
                    }
                }
            }
        }
        free
    };
    let [sx, sy] = sc.trolley.start.map(f64::from);
    let (i0, j0) = (
        ((sy - lo[1]) / CELL) as usize,
        ((sx - lo[0]) / CELL) as usize,
    );
    if i0 >= h || j0 >= w || !static_free[i0 * w + j0] {
        return None;
    }
    let g = &sc.goals[0];
    let (gx, gy, tol) = (
        f64::from(g.at[0]),
        f64::from(g.at[1]),
        f64::from(g.tolerance),
    );
    let in_goal: Vec<bool> = (0..h * w)
        .map(|k| {
            let (x, y) = centre(k / w, k % w);
            (x - gx).hypot(y - gy) <= tol
        })
        .collect();
    let mut set = vec![false; h * w];
    set[i0 * w + j0] = true;
    let steps = (f64::from(sc.max_time_s) / step) as usize;
    for k in 1..=steps {
        let t = k as f64 * step;
        let free = free_at(t);
        let mut next = vec![false; h * w];
        for (idx, _) in set.iter().enumerate().filter(|(_, s)| **s) {
            let (i, j) = ((idx / w) as i64, (idx % w) as i64);
            for &(dx, dy) in &offsets {
                let (ii, jj) = (i + dy, j + dx);
                if ii >= 0 && jj >= 0 && (ii as usize) < h && (jj as usize) < w {
                    let n = ii as usize * w + jj as usize;
                    next[n] = next[n] || free[n];
                }
            }
        }
        if next.iter().zip(&in_goal).any(|(a, b)| *a && *b) {
            return Some(t);
        }
        if !next.iter().any(|c| *c) {
            return None;
        }
        set = next;
    }
    None
}

/// A store aisle with people walking straight at the trolley, up to 1.5 m/s: two gondola rows
/// make an aisle (some too narrow to pass a person in, some with a side gap to step into),
/// the trolley starts in it near one end, the goal lies at or beyond the other, and one or two
/// people come down the aisle on the trolley's line. A version 2 scenario: `max_accel` 1.5,
/// `clearance` 0.05.
fn head_on() -> impl Strategy<Value = Floor> {
    (
        1.4f32..3.2,                                                           // aisle width
        10.0f32..18.0,                                                         // aisle length
        prop::collection::vec((1.0f32..1.5, 0.0f32..4.0, -0.2f32..0.2), 1..3), // people
        any::<bool>(),                                                         // a side gap
        0usize..2,                                                             // goal choice
    )
        .prop_map(|(aisle, length, people, gap, goal_pick)| {
            let (x0, y0) = (3.0f32, 3.0f32);
            let (x1, y1) = (x0 + length, y0 + aisle);
            let yc = y0 + aisle / 2.0;
            let mut statics = Vec::new();
            let mid = x0 + length / 2.0;
            if gap {
                statics.push(rect(x0, y0 - 1.0, mid - 0.9, y0));
                statics.push(rect(mid + 0.9, y0 - 1.0, x1, y0));
            } else {
                statics.push(rect(x0, y0 - 1.0, x1, y0));
            }
            statics.push(rect(x0, y1, x1, y1 + 1.0));
            let goals = [[x1 + 3.0, yc], [x1 - 1.0, yc]];
            let dynamic = people
                .iter()
                .enumerate()
                .map(|(k, &(speed, delay, off))| {
                    let start = x1 + 1.0 + 2.5 * k as f32;
                    // Walking west down the aisle until the floor's west side, then standing.
                    let walk = (start - 1.0) / speed;
                    MovingShape {
                        shape: Shape::Circle {
                            center: [start, yc + off],
                            radius: 0.3,
                        },
                        velocity: [-speed, 0.0],
                        start_after_s: delay,
                        stop_after_s: Some(delay + walk),
                        kind: ObstacleKind::Person,
                    }
                })
                .collect();
            Floor {
                sc: Scenario {
                    name: "head-on".into(),
                    description: String::new(),
                    bounds: [[0.0, 0.0], [x1 + 6.0, y1 + 3.0]],
                    dt: 0.1,
                    max_time_s: 120.0,
                    trolley: TrolleySpec {
                        start: [x0 + 1.0, yc],
                        radius: 0.25,
                        max_speed: 1.2,
                        max_accel: Some(1.5),
                        clearance: Some(0.05),
                    },
                    goals: vec![Goal {
                        at: goals[goal_pick],
                        tolerance: 0.2,
                        hold_while_occupied: None,
                    }],
                    static_obstacles: statics,
                    dynamic_obstacles: dynamic,
                },
            }
        })
}

#[test]
fn the_oracle_tells_solvable_from_unsolvable() {
    // An aisle a person fills, and a trolley that cannot get out of it before the person
    // arrives: no way. The same aisle, wide: a way.
    let narrow = |aisle: f32| {
        let mut sc = base();
        sc.bounds = [[0.0, 0.0], [20.0, aisle]];
        sc.trolley.start = [10.0, aisle / 2.0];
        sc.goals[0].at = [19.0, aisle / 2.0];
        sc.dynamic_obstacles = vec![MovingShape {
            shape: Shape::Circle {
                center: [13.0, aisle / 2.0],
                radius: 0.3,
            },
            velocity: [-1.5, 0.0],
            start_after_s: 0.0,
            stop_after_s: None,
            kind: ObstacleKind::Person,
        }];
        sc
    };
    assert_eq!(feasible(&narrow(1.2), 0.05), None);
    assert!(feasible(&narrow(2.4), 0.05).is_some());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 600, ..ProptestConfig::default() })]

    #[test]
    fn generated_floors_are_solved_without_collision(f in floor()) {
        prop_assume!(goal_left_free(&f.sc));
        let r = plan(&f.sc, &PlannerConfig::default(), FieldKind::Improved);
        let r = r.map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let (reached, min_c, problems) = check(&f.sc, &r);
        prop_assert!(reached, "not reached: {:?}", f.sc);
        prop_assert!(min_c >= 0.0, "collides {min_c}");
        prop_assert!(problems.is_empty(), "{problems:?}");
    }

    /// The same floors driven by a physical trolley (version 2: 1.5 m/s², 5 cm margin).
    #[test]
    fn generated_floors_are_solved_by_a_physical_trolley(f in floor()) {
        prop_assume!(goal_left_free(&f.sc));
        let sc = physical(&f.sc);
        let r = plan(&sc, &PlannerConfig::default(), FieldKind::Improved);
        let r = r.map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let (reached, min_c, problems) = check(&sc, &r);
        prop_assert!(reached, "not reached: {}", serde_json::to_string(&sc).unwrap());
        prop_assert!(
            problems.is_empty(),
            "clearance {min_c}: {problems:?}\n{}",
            serde_json::to_string(&sc).unwrap()
        );
    }

    #[test]
    fn malformed_polygons_never_panic(pts in prop::collection::vec((-5.0f32..5.0, -5.0f32..5.0), 0..7)) {
        let mut sc = base();
        sc.static_obstacles = vec![Shape::Polygon(pts.iter().map(|&(x, y)| [x + 5.0, y + 5.0]).collect())];
        // Any outcome but a panic: an error, or a truthful result.
        if let Ok(r) = plan(&sc, &PlannerConfig::default(), FieldKind::Improved) {
            let (_, _, problems) = check(&sc, &r);
            prop_assert!(problems.is_empty(), "{problems:?}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// People walking straight at the trolley, up to 1.5 m/s, in aisles where the oracle finds
    /// a way that keeps 5 cm: the planner finds one too, drivable and keeping the margin.
    ///
    /// The floors that once broke it (a refuge left while the next person came on, or while
    /// the trolley still rushed into it; a refuge from the first person in the second one's
    /// path; the only room a band a few centimetres wide beside a path) are seeds in
    /// `scenarios.proptest-regressions`, run first every time.
    #[test]
    fn people_walking_straight_at_the_trolley_are_let_by(f in head_on()) {
        prop_assume!(feasible(&f.sc, 0.05).is_some());
        let r = plan(&f.sc, &PlannerConfig::default(), FieldKind::Improved);
        let r = r.map_err(|e| TestCaseError::fail(format!("{e}")))?;
        let (reached, min_c, problems) = check(&f.sc, &r);
        prop_assert!(reached, "not reached: {}", serde_json::to_string(&f.sc).unwrap());
        prop_assert!(
            problems.is_empty(),
            "clearance {min_c}: {problems:?}\n{}",
            serde_json::to_string(&f.sc).unwrap()
        );
    }
}

/// The experiment behind `PlannerConfig::gnron_exponent`'s default (docs/planner.md, "Choosing the GNRON exponent n"):
/// `cargo test --release --test scenarios -- --ignored --nocapture experiment`.
#[test]
#[ignore = "an experiment that prints a table, not a check"]
fn experiment_gnron_exponent() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let floors: Vec<Scenario> = (0..200)
        .map(|_| floor().new_tree(&mut runner).unwrap().current().sc)
        .filter(goal_left_free)
        .collect();
    let public = public_scenarios();
    println!(
        "| route guide | n | public reached | mean time [s] | mean length [m] \
         | floors reached | mean time [s] | mean length [m] | min clearance [m] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for guide in [true, false] {
        for n in [1.0, 1.5, 2.0, 3.0] {
            let cfg = PlannerConfig {
                gnron_exponent: n,
                use_route_guide: guide,
                ..PlannerConfig::default()
            };
            let mut row = Vec::new();
            let mut min_c = f64::INFINITY;
            for set in [&public, &floors] {
                let (mut reached, mut t, mut len) = (0, 0.0, 0.0);
                for sc in set.iter() {
                    let Ok(r) = plan(sc, &cfg, FieldKind::Improved) else {
                        continue;
                    };
                    min_c = min_c.min(f64::from(r.min_clearance_m));
                    if r.reached {
                        reached += 1;
                        t += f64::from(r.time_s.unwrap());
                        len += f64::from(r.path_length_m);
                    }
                }
                let k = f64::from(reached.max(1));
                row.push(format!(
                    "{reached}/{} | {:.2} | {:.2}",
                    set.len(),
                    t / k,
                    len / k
                ));
            }
            println!(
                "| {} | {n} | {} | {} | {min_c:.3} |",
                if guide { "on" } else { "off" },
                row[0],
                row[1]
            );
        }
    }
}

#[test]
fn rhg_escapes_the_textbook_minima_without_the_route_guide() {
    // The report's field alone, aimed straight at the goal: RHG must get it out of the
    // collinear minimum and the U trap.
    let cfg = PlannerConfig {
        use_route_guide: false,
        ..PlannerConfig::default()
    };
    for sc in public_scenarios() {
        let r = plan(&sc, &cfg, FieldKind::Improved).unwrap();
        let (reached, min_c, problems) = check(&sc, &r);
        assert!(
            reached && min_c >= 0.0 && problems.is_empty(),
            "{}: {problems:?}",
            sc.name
        );
        if sc.name == "classic-collinear-local-minimum" || sc.name == "classic-u-trap" {
            assert!(r.local_minimum_escapes >= 1, "{}: no escape", sc.name);
        }
    }
}

#[test]
fn a_person_walking_into_a_waiting_trolley_is_dodged() {
    // The trolley holds at its first goal (the till is occupied for ever); a person walks
    // straight at it. Waiting must give way to getting out of the way.
    let mut sc = base();
    sc.trolley.start = [5.0, 5.0];
    sc.goals = vec![
        Goal {
            at: [5.0, 5.0],
            tolerance: 0.3,
            hold_while_occupied: None,
        },
        Goal {
            at: [9.0, 9.0],
            tolerance: 0.2,
            hold_while_occupied: Some(HoldZone {
                center: [9.0, 9.0],
                radius: 2.0,
            }),
        },
    ];
    sc.dynamic_obstacles = vec![
        MovingShape {
            shape: Shape::Circle {
                center: [9.0, 9.0],
                radius: 0.3,
            },
            velocity: [0.0, 0.0],
            start_after_s: 0.0,
            stop_after_s: None,
            kind: ObstacleKind::Trolley,
        },
        MovingShape {
            shape: Shape::Circle {
                center: [1.0, 5.0],
                radius: 0.3,
            },
            velocity: [0.8, 0.0],
            start_after_s: 0.0,
            stop_after_s: None,
            kind: ObstacleKind::Person,
        },
    ];
    let r = plan(&sc, &PlannerConfig::default(), FieldKind::Improved).unwrap();
    let (_, min_c, _) = check(&sc, &r);
    assert!(min_c >= 0.0, "collides: {min_c}");
    assert!(!r.reached);
}

#[test]
fn long_steps_do_not_jump_thin_walls() {
    // dt = 2 s at 1.2 m/s: 2.4 m steps against a 5 cm barrier with a way round it.
    let mut sc = base();
    sc.dt = 2.0;
    sc.max_time_s = 120.0;
    sc.trolley.start = [2.0, 5.0];
    sc.goals[0].at = [8.0, 5.0];
    sc.goals[0].tolerance = 0.5;
    sc.static_obstacles = vec![rect(4.975, 0.0, 5.025, 8.0)];
    // The field alone (no route guide) aims straight at the barrier: only the safety layer's
    // sampling along each step stands in the way.
    let cfg = PlannerConfig {
        use_route_guide: false,
        ..PlannerConfig::default()
    };
    let r = plan(&sc, &cfg, FieldKind::Improved).unwrap();
    for w in r.path.windows(2) {
        let [_, x0, y0] = w[0].map(f64::from);
        let [t1, x1, y1] = w[1].map(f64::from);
        for k in 0..=100 {
            let s = f64::from(k) / 100.0;
            let c = clearance(&sc, x0 + s * (x1 - x0), y0 + s * (y1 - y0), t1);
            assert!(
                c >= 0.0,
                "step to t={t1} passes through the barrier ({c:.3} m)"
            );
        }
    }
}
