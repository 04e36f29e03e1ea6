//! The tillway workloads: start the real server on a backend, set it up, and drive its routes.

use std::net::SocketAddr;

use anyhow::Context;
use rand::seq::IndexedRandom;
use rand::{SeedableRng, rngs::StdRng};
use serde_json::json;

use crate::client::{Conn, RequestBuilder};
use crate::drive::{self, CpuUse, RouteResult, Step, Workload};
use crate::report::{Ceiling, Table};
use crate::server::{PgDb, Server};
use crate::setup::{self, Scanner};
use crate::{Backend, Opts};

/// A tillway workload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// Code resolution only.
    Codes,
    /// Durable scans only.
    Scans,
    /// Resolve, scan, read the bill.
    Mix,
}

const CODES: &str = "GET /api/v1/codes/{code}";
const SCANS: &str = "POST /api/v1/trolleys/{n}/bill/scans";
const BILL: &str = "GET /api/v1/trolleys/{n}/bill";

impl Which {
    /// The routes this workload reports, with the ceiling each is compared with.
    fn routes(self) -> Vec<(String, Ceiling)> {
        match self {
            Which::Codes => vec![(CODES.into(), Ceiling::Http)],
            Which::Scans => vec![(SCANS.into(), Ceiling::Db)],
            Which::Mix => vec![
                (format!("mix: {CODES}"), Ceiling::Http),
                (format!("mix: {SCANS}"), Ceiling::Db),
                (format!("mix: {BILL}"), Ceiling::Http),
            ],
        }
    }
}

/// Starts tillway on `backend`, sets it up and runs each workload, adding rows to `table`;
/// anything that fails becomes a "not run" row with the reason.
pub async fn run_backend(opts: &Opts, backend: Backend, which: &[Which], table: &mut Table) {
    let mut pg = None;
    let started = start(opts, backend, &mut pg).await;
    let (mut server, target) = match started {
        Ok(s) => s,
        Err(e) => {
            for w in which {
                for (route, ceiling) in w.routes() {
                    table.not_run(&route, backend, ceiling, &format!("{e:#}"));
                }
            }
            return;
        }
    };
    for (i, w) in which.iter().enumerate() {
        let before = commit_counters(target.addr).await;
        let result = drive_workload(opts, *w, &target, server.pid(), i).await;
        if let (Some((c0, n0)), Some((c1, n1))) = (before, commit_counters(target.addr).await)
            && c1 > c0
        {
            table.note(format!(
                "{w:?} on {}: the server's bill writer made {} commits for {} commands, {:.1} per commit (/metrics, warm-up included)",
                backend.label(),
                c1 - c0,
                n1 - n0,
                (n1 - n0) / (c1 - c0)
            ));
        }
        let alive = server.check_alive();
        let routes = w.routes();
        match (result, alive) {
            (Ok((results, cpu)), Ok(())) => {
                if let Some(c) = cpu {
                    table.note(format!("{w:?} on {}: {}", backend.label(), c.describe()));
                }
                for (r, (route, ceiling)) in results.into_iter().zip(routes) {
                    table.row(&route, backend, ceiling, r);
                }
            }
            (Err(e), _) | (_, Err(e)) => {
                for (route, ceiling) in routes {
                    table.not_run(&route, backend, ceiling, &format!("{e:#}"));
                }
            }
        }
    }
    drop(server);
    drop(pg);
}

/// `tillway_bill_commits_total` and `tillway_bill_committed_commands_total` from `/metrics`,
/// each summed over its label sets; `None` if the server does not export them.
async fn commit_counters(addr: SocketAddr) -> Option<(f64, f64)> {
    let mut conn = Conn::connect(addr).await.ok()?;
    let res = conn
        .send(&RequestBuilder::new(addr, None).get("/metrics"))
        .await
        .ok()?;
    if res.status != 200 {
        return None;
    }
    let text = res.text();
    let sum = |name: &str| -> Option<f64> {
        let values: Vec<f64> = text
            .lines()
            .filter(|l| {
                l.strip_prefix(name)
                    .is_some_and(|rest| rest.starts_with([' ', '{']))
            })
            .filter_map(|l| l.rsplit(' ').next()?.parse().ok())
            .collect();
        (!values.is_empty()).then(|| values.iter().sum())
    };
    Some((
        sum("tillway_bill_commits_total")?,
        sum("tillway_bill_committed_commands_total")?,
    ))
}

/// A tillway set up for load.
struct Target {
    addr: SocketAddr,
    codes: Vec<String>,
    admin: String,
}

async fn start(
    opts: &Opts,
    backend: Backend,
    pg: &mut Option<PgDb>,
) -> anyhow::Result<(Server, Target)> {
    anyhow::ensure!(
        opts.server.exists(),
        "{} does not exist; run `cargo build --release` first",
        opts.server.display()
    );
    // A closed loop drives each scanner as fast as the server answers (~800 code lookups a
    // second each on the quiet 2-core VM), past the default per-device limit of 500/s that
    // a real scanner never nears: lift it, so the figures are the server's, limiter included.
    // No living demo: simulated shoppers would check out (and freeze) the measured bills.
    let mut envs = vec![
        ("TILLWAY_DEVICE_RATE_PER_S", "1000000".to_owned()),
        ("TILLWAY_SIM_SHOPPERS", "0".to_owned()),
        ("TILLWAY_SIM_CASHIER", "0".to_owned()),
    ];
    if backend == Backend::Postgres {
        let db = PgDb::create(&opts.postgres, "server").await?;
        envs.push(("DATABASE_URL", db.url.clone()));
        *pg = Some(db);
    }
    eprintln!(
        "load: starting {} on {} (core 0)",
        opts.server.display(),
        backend.label()
    );
    let mut server = Server::spawn(&opts.server, &["serve"], &envs, 0)?;
    server
        .wait_ready("/api/v1/health")
        .await
        .context("waiting for GET /api/v1/health")?;
    let creds = setup::read_credentials(server.dir.path()).await?;
    let codes = setup::import_catalogue(server.addr, &creds.admin, opts.products).await?;
    server.check_alive()?;
    let target = Target {
        addr: server.addr,
        codes,
        admin: creds.admin,
    };
    Ok((server, target))
}

async fn drive_workload(
    opts: &Opts,
    which: Which,
    t: &Target,
    server_pid: u32,
    run: usize,
) -> anyhow::Result<(Vec<RouteResult>, Option<CpuUse>)> {
    eprintln!("load: {which:?}");
    // Each mode gets trolleys (and so bills) of its own: a mode after `scans` must not find
    // its bills already full ("too many scans on this bill", 409, on a fast server).
    let count = opts.connections as u32;
    let first = opts.first_trolley + run as u32 * count;
    let scanners: Vec<Scanner> = setup::create_scanners(t.addr, &t.admin, first, count).await?;
    let routes: Vec<String> = which.routes().into_iter().map(|(r, _)| r).collect();
    let names: Vec<&str> = routes.iter().map(String::as_str).collect();
    let workloads = scanners
        .iter()
        .enumerate()
        .map(|(i, scanner)| workload(opts, which, t, scanner, (run * 1000 + i) as u64))
        .collect();
    drive::run(t.addr, server_pid, &names, opts.timing(), workloads).await
}

/// One connection's requests, as scanner `scanner`. `seed` differs per connection and run, so
/// scan ids never repeat on one server.
fn workload(opts: &Opts, which: Which, t: &Target, scanner: &Scanner, seed: u64) -> Workload {
    let mut rng = StdRng::seed_from_u64(seed);
    let basket: Vec<String> = if opts.basket == 0 {
        t.codes.clone()
    } else {
        t.codes
            .choose_multiple(&mut rng, opts.basket)
            .cloned()
            .collect()
    };
    let all_codes = t.codes.clone();
    let req = RequestBuilder::new(t.addr, Some(&scanner.token));
    let scan_path = format!("/api/v1/trolleys/{}/bill/scans", scanner.trolley);
    let bill_path = format!("/api/v1/trolleys/{}/bill", scanner.trolley);
    let mut seq: u64 = 0;
    let mut phase = 0u8;
    let mut code = String::new();
    Box::new(move || {
        let mut scan = |code: &str| {
            seq += 1;
            let body = json!({ "scan_id": format!("load-{seed}-{seq}"), "code": code });
            req.post_json(&scan_path, &body)
        };
        match which {
            Which::Codes => {
                let code = all_codes.choose(&mut rng).expect("catalogue is not empty");
                Step {
                    route: 0,
                    request: req.get(&format!("/api/v1/codes/{code}")),
                    expect: 200,
                }
            }
            Which::Scans => {
                let code = basket.choose(&mut rng).expect("basket is not empty");
                Step {
                    route: 0,
                    request: scan(code),
                    expect: 201,
                }
            }
            Which::Mix => {
                // (resolve a code, scan it) four times, then read the bill: 4:4:1.
                phase = (phase + 1) % 9;
                match phase {
                    1 | 3 | 5 | 7 => {
                        code = basket
                            .choose(&mut rng)
                            .expect("basket is not empty")
                            .clone();
                        Step {
                            route: 0,
                            request: req.get(&format!("/api/v1/codes/{code}")),
                            expect: 200,
                        }
                    }
                    2 | 4 | 6 | 8 => Step {
                        route: 1,
                        request: scan(&code),
                        expect: 201,
                    },
                    _ => Step {
                        route: 2,
                        request: req.get(&bill_path),
                        expect: 200,
                    },
                }
            }
        }
    })
}
