//! tillway's own load tool: drives the real release server over loopback and prints a table.
//!
//! ```text
//! cargo build --release && cargo bench --bench load -- all
//! cargo bench --bench load -- codes|scans|mix [--backend sqlite|postgres]
//! cargo bench --bench load -- ceiling-http|ceiling-sqlite|ceiling-postgres
//! cargo bench --bench load -- ws [--trolleys 200 --dashboards 20]
//!   options: --duration 10 --warmup 2 --connections 64 --products 100000 --basket 40
//!            --server target/release/tillway --postgres postgres://postgres@127.0.0.1:5432
//! ```
//!
//! On the 2-core machine the server (tillway, or the bare axum ceiling) runs pinned to core 0
//! with `taskset -c 0`; this tool pins itself to core 1 and runs everything on one thread.
//! Each server is a child in a temporary data directory (and, for PostgreSQL, a fresh database
//! it creates and drops), killed on exit, on panic and on Ctrl-C/SIGTERM.
//!
//! Without a mode (as `cargo test --all-targets` runs it) it only runs its self-checks.

#[path = "load/ceiling.rs"]
mod ceiling;
#[path = "load/client.rs"]
mod client;
#[path = "load/drive.rs"]
mod drive;
#[path = "load/report.rs"]
mod report;
#[path = "load/server.rs"]
mod server;
#[path = "load/setup.rs"]
mod setup;
#[path = "load/tillway.rs"]
mod tillway;
#[path = "load/ws.rs"]
mod ws;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};

use crate::drive::Timing;
use crate::report::Table;

/// Load tool for tillway (run through `cargo bench --bench load -- <mode>`).
#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    mode: Option<Mode>,
    #[command(flatten)]
    opts: Opts,
}

/// Options shared by every mode.
#[derive(Debug, Clone, clap::Args)]
pub struct Opts {
    /// Measured seconds per mode.
    #[arg(long, global = true, default_value_t = 10.0)]
    duration: f64,
    /// Warm-up seconds per mode, discarded.
    #[arg(long, global = true, default_value_t = 2.0)]
    warmup: f64,
    /// Concurrent keep-alive connections (and scanners, one trolley each).
    #[arg(long, global = true, default_value_t = 64)]
    connections: usize,
    /// Products imported into the catalogue.
    #[arg(long, global = true, default_value_t = 100_000)]
    products: usize,
    /// Distinct products each scanner scans from (keeps a bill to a shopping trolley's size;
    /// 0 = the whole catalogue).
    #[arg(long, global = true, default_value_t = 40)]
    basket: usize,
    /// Number of the first load trolley (the demo store has 1–20).
    #[arg(long, global = true, default_value_t = 21)]
    first_trolley: u32,
    /// Backend of the tillway server for codes/scans/mix.
    #[arg(long, global = true, value_enum, default_value_t = Backend::Sqlite)]
    backend: Backend,
    /// The tillway release binary.
    #[arg(long, global = true, default_value = env!("CARGO_BIN_EXE_tillway"))]
    server: PathBuf,
    /// PostgreSQL server URL without a database name; a fresh database is created and dropped.
    #[arg(
        long,
        global = true,
        default_value = "postgres://postgres@127.0.0.1:5432"
    )]
    postgres: String,
    /// Trolley WebSocket clients of the `ws` mode.
    #[arg(long, global = true, default_value_t = 200)]
    trolleys: u32,
    /// Dashboard WebSocket clients of the `ws` mode.
    #[arg(long, global = true, default_value_t = 20)]
    dashboards: usize,
    /// `cargo bench` appends this; ignored.
    #[arg(long, global = true, hide = true)]
    bench: bool,
}

impl Opts {
    fn timing(&self) -> Timing {
        Timing {
            warmup: Duration::from_secs_f64(self.warmup),
            duration: Duration::from_secs_f64(self.duration),
        }
    }
}

/// Database behind the tillway server.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// SQLite file in the server's data directory (tillway's default).
    Sqlite,
    /// A fresh PostgreSQL database.
    Postgres,
}

impl Backend {
    /// Label in the table.
    pub fn label(self) -> &'static str {
        match self {
            Backend::Sqlite => "sqlite",
            Backend::Postgres => "postgres",
        }
    }
}

#[derive(Debug, Clone, Copy, Subcommand)]
enum Mode {
    /// `GET /api/v1/codes/{code}` with random catalogue codes.
    Codes,
    /// `POST /api/v1/trolleys/{n}/bill/scans`, one scanner per connection and trolley.
    Scans,
    /// Scanner mix: resolve a code, scan it, and read the bill after every fourth scan.
    Mix,
    /// A bare axum route, the HTTP ceiling.
    CeilingHttp,
    /// Single-row durable commits on SQLite (WAL, synchronous=FULL).
    CeilingSqlite,
    /// Single-row commits on PostgreSQL.
    CeilingPostgres,
    /// Everything, on SQLite and then PostgreSQL, in one table.
    All,
    /// WebSockets: waypoint latency to the trolley sockets and dashboard fan-out (SQLite).
    Ws,
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some(ceiling::SERVE_ARG) {
        return exit(ceiling::serve_http(
            args.get(2).map(String::as_str).unwrap_or("127.0.0.1:0"),
        ));
    }
    let cli = Cli::parse();
    let Some(mode) = cli.mode else {
        return exit(selfcheck());
    };
    pin_to_core(1);
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return exit(Err(e.into())),
    };
    exit(rt.block_on(async {
        tokio::select! {
            r = run(mode, cli.opts) => r,
            s = interrupted() => Err(anyhow::anyhow!("interrupted by {s}; children killed")),
        }
    }))
}

fn exit(r: anyhow::Result<()>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("load: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Pins this thread (and so every thread it starts later) to `core`.
fn pin_to_core(core: usize) {
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    match ids.into_iter().find(|c| c.id == core) {
        Some(id) if core_affinity::set_for_current(id) => {}
        _ => eprintln!("load: warning: could not pin the load generator to core {core}"),
    }
}

async fn interrupted() -> &'static str {
    let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => return std::future::pending().await,
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => "Ctrl-C",
        _ = term.recv() => "SIGTERM",
    }
}

async fn run(mode: Mode, opts: Opts) -> anyhow::Result<()> {
    if matches!(mode, Mode::Ws) {
        // Its own setup and table (no HTTP connections, no ceilings).
        return ws::run(&opts).await;
    }
    let timing = opts.timing();
    let mut table = Table::default();
    let load_before = loadavg();
    eprintln!(
        "load: {mode:?}: {} connections, {:.1} s warm-up + {:.1} s measured per mode",
        opts.connections, opts.warmup, opts.duration
    );
    match mode {
        Mode::Ws => {}
        Mode::CeilingHttp => table.ceiling_http(ceiling::http(timing, opts.connections).await),
        Mode::CeilingSqlite => {
            let dir = tempfile::Builder::new().prefix("tillway-load-").tempdir()?;
            table.ceiling_db(Backend::Sqlite, ceiling::sqlite(dir.path(), timing).await);
        }
        Mode::CeilingPostgres => table.ceiling_db(
            Backend::Postgres,
            ceiling::postgres(&opts.postgres, timing).await,
        ),
        Mode::Codes | Mode::Scans | Mode::Mix => {
            let which = match mode {
                Mode::Codes => tillway::Which::Codes,
                Mode::Scans => tillway::Which::Scans,
                _ => tillway::Which::Mix,
            };
            tillway::run_backend(&opts, opts.backend, &[which], &mut table).await;
        }
        Mode::All => {
            table.ceiling_http(ceiling::http(timing, opts.connections).await);
            let dir = tempfile::Builder::new().prefix("tillway-load-").tempdir()?;
            table.ceiling_db(Backend::Sqlite, ceiling::sqlite(dir.path(), timing).await);
            let all = [
                tillway::Which::Codes,
                tillway::Which::Scans,
                tillway::Which::Mix,
            ];
            tillway::run_backend(&opts, Backend::Sqlite, &all, &mut table).await;
            table.ceiling_db(
                Backend::Postgres,
                ceiling::postgres(&opts.postgres, timing).await,
            );
            tillway::run_backend(&opts, Backend::Postgres, &all, &mut table).await;
        }
    }
    table.note(format!(
        "machine: {} cores; load average (1, 5, 15 min) {load_before} at start, {} at end; {}",
        std::fs::read_to_string("/proc/cpuinfo").map_or(0, |s| s
            .lines()
            .filter(|l| l.starts_with("processor"))
            .count()),
        loadavg(),
        autogroup()
    ));
    println!("{}", table.render());
    let missing = table.not_run_count();
    anyhow::ensure!(
        missing == 0,
        "{missing} row(s) not run; reasons under the table"
    );
    Ok(())
}

/// Whether the kernel shares CPU between sessions (autogroup): then this run's processes get one
/// session's share however many other sessions are busy, and `nice` cannot change that.
fn autogroup() -> &'static str {
    match std::fs::read_to_string("/proc/sys/kernel/sched_autogroup_enabled")
        .as_deref()
        .map(str::trim)
    {
        Ok("1") => "autogroup scheduling on (CPU shared per session)",
        Ok(_) => "autogroup scheduling off",
        Err(_) => "autogroup unknown",
    }
}

/// The first three fields of `/proc/loadavg`: other work on the machine skews every figure.
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn selfcheck() -> anyhow::Result<()> {
    type Check = fn() -> Result<(), String>;
    let checks: [(&str, Check); 3] = [
        ("client", client::selfcheck),
        ("setup", setup::selfcheck),
        ("ws", ws::selfcheck),
    ];
    let mut failed = 0;
    for (name, check) in checks {
        if let Err(e) = check() {
            eprintln!("load self-check {name}: {e}");
            failed += 1;
        }
    }
    println!("load: {} passed, {failed} failed", checks.len() - failed);
    println!("load: run a mode with `cargo bench --bench load -- <mode>` (see --help)");
    anyhow::ensure!(failed == 0, "self-check failed");
    Ok(())
}
