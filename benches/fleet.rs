//! 1,000 simulated trolleys at 10 Hz: share of ticks on time, CPU and memory.
//!
//! The demo store is 60 × 40 m; a thousand trolleys do not fit in it, so the bench runs a chain
//! of stores in one process (`BENCH_STORES`, default 11: a demo store has 99 start places, so ten
//! hold only 990; each store is its own `Fleet` on the demo map)
//! with `BENCH_TROLLEYS` trolleys in all (default 1,000). In every store each trolley has a
//! simulated shopper who walks the aisles (a person in every planner's world), pushes it from
//! shelf to shelf, checks out; a simulated cashier takes payment and customers collect their
//! trolleys: the whole living store, in real time (`sim_speed` 1).
//!
//! Run: `cargo bench --bench fleet` (env: `BENCH_TROLLEYS`, `BENCH_STORES`, `BENCH_SECONDS`,
//! `BENCH_WARMUP_SECONDS`). A tick is on time when it starts at most 10 ms (a tenth of the
//! period) after its schedule. CPU from `/proc/self/stat` (utime + stime, at the usual 100 clock
//! ticks per second), memory from `/proc/self/status` (VmRSS, VmHWM).

use std::time::{Duration, Instant};

use tillway::geometry::{Real, demo_store};
use tillway::runtime::fleet::sim::{self, DirectCashier, DirectShop};
use tillway::runtime::fleet::{Fleet, FleetConfig, SimConfig};
use tokio_util::sync::CancellationToken;
use tokio_util::task::TaskTracker;

const ON_TIME_MS: u64 = 10;
const CLOCK_TICKS_PER_S: f64 = 100.0;

fn env(key: &str, default: u64) -> u64 {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// utime + stime of this process [s].
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // rest[0] is field 3 (state): utime is field 14, stime 15.
    (ticks(11) + ticks(12)) / CLOCK_TICKS_PER_S
}

/// (VmRSS, VmHWM) [MiB].
fn memory_mib() -> (f64, f64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = |key: &str| {
        status
            .lines()
            .find(|l| l.starts_with(key))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (kib("VmRSS:") / 1024.0, kib("VmHWM:") / 1024.0)
}

/// Start places: aisle points, then bay and pickup spots, at least 1.2 m apart.
fn starts(fleet: &Fleet, n: usize) -> Vec<[Real; 2]> {
    let m = fleet.map();
    let mut out: Vec<[Real; 2]> = Vec::new();
    for p in m.aisles.iter().chain(&m.bay).chain(&m.pickup) {
        if out.len() == n {
            break;
        }
        if out
            .iter()
            .all(|q| ((q[0] - p.x).powi(2) + (q[1] - p.y).powi(2)).sqrt() >= 1.2)
        {
            out.push([p.x, p.y]);
        }
    }
    out
}

fn main() {
    let trolleys = env("BENCH_TROLLEYS", 1_000) as usize;
    let stores = env("BENCH_STORES", 11).max(1) as usize;
    let seconds = env("BENCH_SECONDS", 30);
    let warmup = env("BENCH_WARMUP_SECONDS", 5);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async move {
        let token = CancellationToken::new();
        let tasks = TaskTracker::new();
        let cfg = FleetConfig::default();
        let mut fleets = Vec::new();
        let mut placed = 0;
        for s in 0..stores {
            let fleet = Fleet::start(
                cfg.clone(),
                demo_store(),
                1,
                (),
                token.clone(),
                tasks.clone(),
            )
            .await
            .expect("fleet");
            let want = trolleys / stores + usize::from(s < trolleys % stores);
            let places = starts(&fleet, want);
            for (k, p) in places.iter().enumerate() {
                fleet
                    .add_trolley(k as u32 + 1, Some(*p))
                    .await
                    .expect("trolley");
            }
            placed += places.len();
            let sim_cfg = SimConfig {
                shoppers: places.len(),
                seed: s as u64,
                ..SimConfig::default()
            };
            sim::spawn(
                &fleet,
                sim_cfg,
                DirectShop::new(fleet.clone()),
                DirectCashier(fleet.clone()),
            );
            fleets.push(fleet);
        }
        println!(
            "fleet bench: {placed} trolleys (and as many shoppers) in {stores} demo stores, \
             tick {} ms, {} worker threads",
            cfg.tick_ms,
            std::thread::available_parallelism().map_or(1, |n| n.get())
        );
        tokio::time::sleep(Duration::from_secs(warmup)).await;
        for f in &fleets {
            f.tick_stats().reset();
        }
        let (cpu0, wall0) = (cpu_s(), Instant::now());
        tokio::time::sleep(Duration::from_secs(seconds)).await;
        let (cpu1, wall) = (cpu_s(), wall0.elapsed().as_secs_f64());
        let (rss, hwm) = memory_mib();
        let mut ticks = 0;
        let mut on_time = 0;
        let mut p99 = 0;
        let mut max = 0;
        let mut busy = 0.0;
        let mut busy_max: f64 = 0.0;
        let mut moving = 0;
        let mut modes = std::collections::BTreeMap::new();
        for f in &fleets {
            let r = f.tick_stats().report(ON_TIME_MS);
            ticks += r.ticks;
            on_time += r.on_time;
            p99 = p99.max(r.late_p99_ms);
            max = max.max(r.late_max_ms);
            busy += r.busy_mean_us * r.ticks as f64;
            busy_max = busy_max.max(r.busy_max_us);
            if let Ok(s) = f.snapshot().await {
                moving += s
                    .trolleys
                    .iter()
                    .filter(|t| t.phase.phase.is_some_and(|p| !p.is_over()))
                    .count();
                for t in &s.trolleys {
                    let m = f
                        .drive_mode(t.number)
                        .map_or("none".into(), |m| format!("{m:?}"));
                    *modes.entry(m).or_insert(0u32) += 1;
                }
            }
        }
        let expected = placed as f64 * wall * 1_000.0 / cfg.tick_ms as f64;
        println!("measured over {wall:.1} s after {warmup} s warm-up:");
        println!(
            "  ticks run          {ticks} of {expected:.0} scheduled ({:.2} %)",
            100.0 * ticks as f64 / expected
        );
        println!(
            "  on time (≤ {ON_TIME_MS} ms)   {:.2} %   (lateness p99 {p99} ms, max {max} ms)",
            100.0 * on_time as f64 / ticks.max(1) as f64
        );
        println!(
            "  work per tick      mean {:.1} µs, max {:.0} µs",
            busy / ticks.max(1) as f64,
            busy_max
        );
        println!(
            "  CPU                {:.1} s in {wall:.1} s = {:.0} % of one core",
            cpu1 - cpu0,
            100.0 * (cpu1 - cpu0) / wall
        );
        println!("  memory             VmRSS {rss:.1} MiB, VmHWM {hwm:.1} MiB");
        println!("  trolleys on a trip {moving} at the end; last step: {modes:?}");
        token.cancel();
        tasks.close();
        let _ = tokio::time::timeout(Duration::from_secs(10), tasks.wait()).await;
    });
}
