//! Planner benchmarks: one step in the report's 60 × 40 m store with 20 moving obstacles (issue
//! 3: ≤ 2 µs median), the same step for a physical trolley (issue 11: ≤ 5 µs median), a whole
//! plan of `paper-4.2-supermarket-dynamic` (≤ 1 ms), and building the route guide of a
//! 60-gondola store (≤ 50 ms).
//!
//! `cargo bench --bench planner`
#![expect(missing_docs, reason = "criterion_group! generates an undocumented fn")]

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::{Point2, Vector2};
use tillway::geometry::demo_store;
use tillway::geometry::shape::Obstacle;
use tillway::geometry::store_map::TrolleyProfile;
use tillway::planner::scenario::{ObstacleKind, Scenario};
use tillway::planner::{
    FieldKind, MotionProfile, MovingObstacle, Planner, PlannerConfig, StaticWorld, WorldView, plan,
};

const SCENARIOS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/scenarios");

/// The demo store (the report's 60 × 40 m floor) with 20 people: six within 2 m of the trolley
/// (the field's moving range), the rest spread over the floor.
fn store_with_people() -> (StaticWorld, Vec<MovingObstacle>) {
    let cfg = PlannerConfig::default();
    let map = demo_store().validate().expect("demo store is valid");
    let world = StaticWorld::new(map.min, map.max, map.obstacles, 0.25, &cfg);
    let mut people = Vec::new();
    for k in 0..20 {
        let a = k as f32 * 2.399_963; // golden angle: spread out, deterministic
        let r = if k < 6 {
            1.4 + 0.1 * k as f32
        } else {
            3.0 + 1.3 * k as f32
        };
        let c = [20.0 + r * a.cos(), 20.0 + r * a.sin() * 0.6];
        let v = Vector2::new(-a.sin(), a.cos()) * 0.8;
        let shape = Obstacle::circle(c, 0.3).expect("valid circle");
        people.push(MovingObstacle::sensed(shape, v, ObstacleKind::Person, 0.1));
    }
    (world, people)
}

/// Times one step of a trolley with `profile` crossing the store among the 20 people, after
/// `warm_steps` steps from rest (so the velocity and history are realistic).
fn bench_one_step(c: &mut Criterion, name: &str, profile: MotionProfile, warm_steps: usize) {
    let (world, people) = store_with_people();
    let cfg = PlannerConfig::default();
    let mut planner = Planner::new(cfg, FieldKind::Improved, Point2::new(20.0, 20.0), profile);
    planner
        .set_goal(&world, Point2::new(58.5, 20.0), 0.3)
        .expect("till reachable");
    let view = WorldView {
        statics: &world,
        moving: &people,
    };
    for _ in 0..warm_steps {
        planner.step(&view, 0.1);
    }
    c.bench_function(name, |b| {
        b.iter_batched_ref(
            || planner.clone(),
            |p| black_box(p.step(black_box(&view), 0.1)),
            BatchSize::SmallInput,
        )
    });
}

fn bench_step(c: &mut Criterion) {
    bench_one_step(
        c,
        "planner step, 60x40 m store, 20 moving obstacles",
        MotionProfile::ideal(1.2),
        5,
    );
}

/// The same step for a physical trolley (issue 11, target ≤ 5 µs median): the demo map's
/// trolley profile (1.0 m/s, 1.0 m/s² up, 1.2 m/s² braking, 150 ms pose latency, 2 cm σ,
/// margins 0.10 / 0.10 / 0.30 m), cruising at top speed after a second and a half from rest
/// (it speeds up at 1 m/s²), so the braking envelope, the horizon and the give-way checks all
/// run.
fn bench_physical_step(c: &mut Criterion) {
    bench_one_step(
        c,
        "planner step, physical trolley, 60x40 m store, 20 people",
        MotionProfile::of_trolleys(&TrolleyProfile::default()),
        15,
    );
}

fn bench_plan(c: &mut Criterion) {
    let text = std::fs::read_to_string(format!("{SCENARIOS}/paper-4.2-supermarket-dynamic.json"))
        .expect("scenario file");
    let sc: Scenario = serde_json::from_str(&text).expect("scenario");
    let cfg = PlannerConfig::default();
    c.bench_function("plan paper-4.2-supermarket-dynamic", |b| {
        b.iter(|| black_box(plan(black_box(&sc), &cfg, FieldKind::Improved).expect("plans")))
    });
}

fn bench_route_guide(c: &mut Criterion) {
    // 60 gondolas, 1 × 4.5 m: ten columns of six on the 60 × 40 m floor.
    let mut obstacles = Vec::new();
    for i in 0..10 {
        for j in 0..6 {
            let (x, y) = (4.0 + 5.2 * i as f32, 2.0 + 6.2 * j as f32);
            obstacles.push(Obstacle::rect(x, y, x + 1.0, y + 4.5).expect("valid rect"));
        }
    }
    assert_eq!(obstacles.len(), 60);
    let cfg = PlannerConfig::default();
    let (min, max) = (Point2::new(0.0, 0.0), Point2::new(60.0, 40.0));
    let world = StaticWorld::new(min, max, obstacles.clone(), 0.25, &cfg);
    assert!(
        world
            .route()
            .route(&world, Point2::new(1.0, 1.0), Point2::new(58.0, 38.0))
            .is_some()
    );
    c.bench_function("build route guide, 60-gondola store", |b| {
        b.iter_batched(
            || obstacles.clone(),
            |obs| black_box(StaticWorld::new(min, max, obs, 0.25, &cfg)),
            BatchSize::SmallInput,
        )
    });
}

criterion_group!(
    benches,
    bench_step,
    bench_physical_step,
    bench_plan,
    bench_route_guide
);
criterion_main!(benches);
