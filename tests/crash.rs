//! Crashes lose nothing: many scanners scan concurrently, the real server binary is killed with
//! SIGKILL mid-run and restarted on the same data, and then the bills must hold every
//! acknowledged scan exactly once, every unacknowledged one at most once, and a retry of every
//! scan with its `scan_id` must add nothing beyond the set of distinct scans attempted. The
//! same for payments at three tills at once, whose receipt numbers must then run 1..=N with
//! no gap and no repeat; and for refunds (issue 13): killed mid-refunds, every refund retried
//! after the restart is given once, none beyond what was sold, numbered without a gap.
//!
//! The server runs as a child process: `TILLWAY_BIN` if set (CI: `target/release/tillway`),
//! else the binary cargo built for this test. SQLite always; PostgreSQL with
//! `TEST_DATABASE_URL=postgres://…/postgres` (a fresh `tillway_test_<random>` database, dropped
//! after), skipped with a notice when unset unless `TILLWAY_REQUIRE_POSTGRES=1`.
//!
//! Bounded in time: every network await has a timeout, and so has every phase. Unix only
//! (SIGKILL).

#![cfg(unix)]

mod support;

use std::collections::{BTreeMap, HashMap};
use std::os::unix::process::ExitStatusExt as _;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use serde_json::{Value, json};
use tillway::domain::demo;
use tillway::domain::gtin::{Item, resolve};
use tillway::domain::product::Pricing;
use tokio::time::{sleep, timeout};

use support::http::{REQUEST_TIMEOUT, call, get_ok, send};
use support::process::Server;
use support::{Engine, TestDb};

/// Trolleys the demo store has (1–20), each with its own scanner gun.
const TROLLEYS: u32 = 20;
/// Concurrent scanning tasks per trolley (one scanner gun retrying over flaky Wi-Fi, or the
/// scanner and a cashier on the same bill).
const TASKS_PER_TROLLEY: u32 = 3;
/// Most scans one task sends, so the run ends even if the kill never comes. 20 × 3 × 150 =
/// 9,000 scans at most, 450 per bill: far inside the bill's limits (5,000 events, 999 a line).
const MAX_SCANS_PER_TASK: u32 = 150;
/// The kill comes after a random number of acknowledged scans in this range.
const KILL_AFTER_ACKS: std::ops::Range<usize> = 300..1_200;
/// A whole phase (start, scan, verify, retry).
const PHASE_TIMEOUT: Duration = Duration::from_secs(120);
/// A phase in which trolleys drive across the store (to their tills and the pickup bay, or
/// home to the bay): the fleet's simulated time falls behind on a machine saturated by the
/// other test binaries, and 120 s once proved too short for three trolleys there.
const DRIVE_TIMEOUT: Duration = Duration::from_secs(360);

/// Only one crash run at a time: each one saturates this small machine on its own.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_sigkill_loses_no_acknowledged_scan() {
    let _one = ONE_AT_A_TIME.lock().await;
    let data = tempfile::tempdir().expect("temp dir");
    crash_run("sqlite", data.path(), None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_sigkill_loses_no_acknowledged_scan() {
    let Some(db) = TestDb::fresh(Engine::Postgres).await else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().await;
    crash_run("postgres", db.data_dir.path(), Some(&db.url)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_sigkill_keeps_queues_and_payments() {
    let _one = ONE_AT_A_TIME.lock().await;
    let data = tempfile::tempdir().expect("temp dir");
    trips_run("sqlite", data.path(), None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_sigkill_keeps_queues_and_payments() {
    let Some(db) = TestDb::fresh(Engine::Postgres).await else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().await;
    trips_run("postgres", db.data_dir.path(), Some(&db.url)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_sqlite_sigkill_right_after_collecting_keeps_trolleys_going_home() {
    let _one = ONE_AT_A_TIME.lock().await;
    let data = tempfile::tempdir().expect("temp dir");
    collect_run("sqlite", data.path(), None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_postgres_sigkill_right_after_collecting_keeps_trolleys_going_home() {
    let Some(db) = TestDb::fresh(Engine::Postgres).await else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().await;
    collect_run("postgres", db.data_dir.path(), Some(&db.url)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_sqlite_sigkill_mid_refunds_refunds_each_once() {
    let _one = ONE_AT_A_TIME.lock().await;
    let data = tempfile::tempdir().expect("temp dir");
    refund_run("sqlite", data.path(), None).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn issue_13_postgres_sigkill_mid_refunds_refunds_each_once() {
    let Some(db) = TestDb::fresh(Engine::Postgres).await else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().await;
    refund_run("postgres", db.data_dir.path(), Some(&db.url)).await;
}

/// Fast simulated time (trolleys reach their tills within seconds) and quick tills.
const FAST: &[(&str, &str)] = &[
    ("TILLWAY_SIM_SPEED", "10"),
    ("TILLWAY_TICK_MS", "50"),
    ("TILLWAY_POSE_SAVE_MS", "200"),
];
/// Trolleys sent to the tills (4 per till).
const SHOPPERS: u32 = 12;

/// `(open, serving, queue)` of every till.
async fn queues(http: &reqwest::Client, base: &str, admin: &str) -> Vec<(bool, Value, Vec<u64>)> {
    get_ok(http, base, "/api/v1/tills", admin)
        .await
        .as_array()
        .expect("tills")
        .iter()
        .map(|t| {
            let q = t["queue"]
                .as_array()
                .expect("queue")
                .iter()
                .map(|e| e["trolley"].as_u64().expect("trolley"))
                .collect();
            (t["open"].as_bool().expect("open"), t["serving"].clone(), q)
        })
        .collect()
}

/// One payment attempt.
#[derive(Debug, Clone)]
struct Payment {
    till: u64,
    body: Value,
    outcome: Outcome,
}

/// One till's cashier: pays whoever is at the till, until the stop flag or no answer.
async fn cashier(
    http: reqwest::Client,
    base: String,
    admin: String,
    till: u64,
    acks: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
) -> Vec<Payment> {
    let mut out = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        let Ok(Ok((200, t))) = timeout(
            REQUEST_TIMEOUT,
            call(
                &http,
                reqwest::Method::GET,
                format!("{base}/api/v1/tills/{till}"),
                &admin,
                None,
            ),
        )
        .await
        else {
            break;
        };
        let Some(n) = t["serving"].as_u64() else {
            sleep(Duration::from_millis(50)).await;
            continue;
        };
        let Ok(Ok((200, tr))) = timeout(
            REQUEST_TIMEOUT,
            call(
                &http,
                reqwest::Method::GET,
                format!("{base}/api/v1/trolleys/{n}"),
                &admin,
                None,
            ),
        )
        .await
        else {
            break;
        };
        if tr["phase"] != "at_till" {
            sleep(Duration::from_millis(50)).await;
            continue;
        }
        let Ok(Ok((200, bill))) = timeout(
            REQUEST_TIMEOUT,
            call(
                &http,
                reqwest::Method::GET,
                format!("{base}/api/v1/trolleys/{n}/bill"),
                &admin,
                None,
            ),
        )
        .await
        else {
            break;
        };
        let total = bill["total_minor"].as_i64().expect("total");
        let body = json!({
            "trolley": n, "method": "cash", "amount_minor": total,
            "tendered_minor": total + 100,
            "payment_id": format!("crash-pay-{}", bill["id"]),
        });
        let res = timeout(
            REQUEST_TIMEOUT,
            call(
                &http,
                reqwest::Method::POST,
                format!("{base}/api/v1/tills/{till}/payments"),
                &admin,
                Some(body.clone()),
            ),
        )
        .await;
        let outcome = match res {
            Ok(Ok((201, answer))) => Outcome::Acked(answer),
            Ok(Ok((status, _))) => Outcome::Refused(status),
            _ => Outcome::NoAnswer,
        };
        let dead = matches!(outcome, Outcome::NoAnswer);
        if matches!(outcome, Outcome::Acked(_)) {
            acks.fetch_add(1, Ordering::SeqCst);
        }
        out.push(Payment {
            till,
            body,
            outcome,
        });
        if dead {
            break;
        }
    }
    out
}

/// Trolleys queue at the three tills; a SIGKILL keeps every queue in order; cashiers then pay
/// concurrently and a second SIGKILL mid-payments loses no acknowledged payment and doubles
/// no retried one; and the receipt numbers of all payments are 1..=N, each acknowledged
/// payment's among them (issue 13).
async fn trips_run(engine: &str, data_dir: &Path, database_url: Option<&str>) {
    let codes = plain_codes();
    let http = reqwest::Client::builder()
        .timeout(REQUEST_TIMEOUT)
        .build()
        .expect("http client");
    let mut server = Server::start_with(data_dir, database_url, FAST).await;
    let creds = server.credentials();
    let admin = creds.admin.clone();
    // 1. Fill and check out trolleys 1..=12, in a mixed order.
    let order: Vec<u32> = (1..=SHOPPERS).map(|i| (i * 5) % SHOPPERS + 1).collect();
    for &n in &order {
        let token = support::creds::scanner(&creds, n.into());
        for i in 0..3 {
            let (code, _) = &codes[(n as usize * 3 + i) % codes.len()];
            let (status, body) = call(
                &http,
                reqwest::Method::POST,
                format!("{}/api/v1/trolleys/{n}/bill/scans", server.base),
                &token,
                Some(json!({"scan_id": format!("q-{n}-{i}"), "code": code})),
            )
            .await
            .expect("scan answered");
            assert_eq!(status, 201, "{engine}: scan: {body}");
        }
        let (status, body) = call(
            &http,
            reqwest::Method::POST,
            format!("{}/api/v1/trolleys/{n}/checkout", server.base),
            &token,
            None,
        )
        .await
        .expect("checkout answered");
        assert_eq!(status, 200, "{engine}: checkout of {n}: {body}");
    }
    // Without payments the queues settle: the heads enter their tills, the rest wait.
    let mut before = queues(&http, &server.base, &admin).await;
    let settled = timeout(PHASE_TIMEOUT, async {
        loop {
            sleep(Duration::from_millis(1_500)).await;
            let now = queues(&http, &server.base, &admin).await;
            let heads_in = now.iter().all(|(_, s, q)| s.is_u64() || q.is_empty());
            if now == before && heads_in {
                return now;
            }
            before = now;
        }
    })
    .await
    .expect("the queues settle");
    let queued: usize = settled.iter().map(|(_, _, q)| q.len()).sum();
    assert!(
        queued >= 6,
        "{engine}: only {queued} trolleys queued: {settled:?}"
    );
    let status = server.sigkill().expect("the server was running");
    assert_eq!(status.signal(), Some(9), "{status}");

    // 2. Restart: every queued trolley is still queued, in the same order, at the same till.
    let mut server = Server::start_with(data_dir, database_url, FAST).await;
    let after = queues(&http, &server.base, &admin).await;
    assert_eq!(
        after, settled,
        "{engine}: the queues after the SIGKILL are not the queues before it"
    );
    for (_, _, q) in &after {
        for (i, n) in q.iter().enumerate() {
            let t = get_ok(
                &http,
                &server.base,
                &format!("/api/v1/trolleys/{n}"),
                &admin,
            )
            .await;
            assert_eq!(t["queue_position"], i as u64 + 1, "{engine}: {t}");
            assert!(
                matches!(t["phase"].as_str(), Some("queued" | "to_queue")),
                "{engine}: {t}"
            );
        }
    }
    eprintln!("{engine}: {queued} queued trolleys kept their places across the SIGKILL");

    // 3. Three cashiers pay concurrently; SIGKILL after a few acknowledged payments.
    let kill_after = rand::random_range(2..6usize);
    let acks = Arc::new(AtomicUsize::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let tasks: Vec<_> = (1..=3u64)
        .map(|till| {
            tokio::spawn(cashier(
                http.clone(),
                server.base.clone(),
                admin.clone(),
                till,
                acks.clone(),
                stop.clone(),
            ))
        })
        .collect();
    timeout(PHASE_TIMEOUT, async {
        while acks.load(Ordering::SeqCst) < kill_after {
            sleep(Duration::from_millis(2)).await;
        }
    })
    .await
    .unwrap_or_else(|_| {
        panic!(
            "{engine}: no {kill_after} payments in time:\n{}",
            server.log()
        )
    });
    let status = server.sigkill().expect("the server was running");
    assert_eq!(status.signal(), Some(9), "{status}");
    stop.store(true, Ordering::SeqCst);
    let mut payments: Vec<Payment> = Vec::new();
    for t in tasks {
        let done = timeout(PHASE_TIMEOUT, t).await.expect("cashier ends");
        payments.extend(done.expect("cashier does not panic"));
    }
    let acked: Vec<&Payment> = payments
        .iter()
        .filter(|p| matches!(p.outcome, Outcome::Acked(_)))
        .collect();
    let unexpected: Vec<_> = payments
        .iter()
        .filter(|p| matches!(p.outcome, Outcome::Refused(s) if s != 503))
        .collect();
    assert!(
        unexpected.is_empty(),
        "{engine}: payments refused: {unexpected:?}"
    );
    eprintln!(
        "{engine}: killed after {} acknowledged payments of {} attempts",
        acked.len(),
        payments.len()
    );

    // 4. Restart: every acknowledged payment is on its paid bill once; retrying every
    //    attempt (twice) answers the first answer and pays nothing twice.
    let server = Server::start_with(data_dir, database_url, FAST).await;
    for p in &acked {
        let Outcome::Acked(answer) = &p.outcome else {
            unreachable!()
        };
        let bill = get_ok(
            &http,
            &server.base,
            &format!("/api/v1/bills/{}", answer["bill_id"]),
            &admin,
        )
        .await;
        assert_eq!(bill["state"], "paid", "{engine}: {bill}");
        assert_eq!(
            bill["payment"]["payment_id"], answer["payment_id"],
            "{engine}"
        );
    }
    let mut first: HashMap<String, Value> = HashMap::new();
    for round in 1..=2 {
        for p in &payments {
            let id = p.body["payment_id"].as_str().expect("id").to_owned();
            let (status, answer) = call(
                &http,
                reqwest::Method::POST,
                format!("{}/api/v1/tills/{}/payments", server.base, p.till),
                &admin,
                Some(p.body.clone()),
            )
            .await
            .expect("retry answered");
            assert_eq!(status, 201, "{engine}: retry {round} of {id}: {answer}");
            if let Outcome::Acked(original) = &p.outcome {
                assert_eq!(&answer, original, "{engine}: retry of acknowledged {id}");
            }
            let was = first.entry(id.clone()).or_insert_with(|| answer.clone());
            assert_eq!(&answer, was, "{engine}: retries of {id} differ");
        }
    }
    // Each attempted payment paid exactly one bill, and no trolley's next bill was paid.
    let mut bills = std::collections::HashSet::new();
    for answer in first.values() {
        assert!(
            bills.insert(answer["bill_id"].clone()),
            "{engine}: two payments on one bill"
        );
        let n = answer["trolley"].as_u64().expect("trolley");
        let current = get_ok(
            &http,
            &server.base,
            &format!("/api/v1/trolleys/{n}/bill"),
            &admin,
        )
        .await;
        assert_ne!(current["state"], "paid", "{engine}: {current}");
        assert_ne!(current["id"], answer["bill_id"], "{engine}: {current}");
    }
    eprintln!(
        "{engine}: {} payments recorded once each after the SIGKILL and two retries",
        first.len()
    );

    // 5. Receipts: every payment — acknowledged before the SIGKILL, in flight when it came, or
    //    made by a retry after it — has its own receipt, and their numbers are exactly
    //    1..=N: the kill opened no gap and no number was given twice.
    let mut numbers = std::collections::BTreeSet::new();
    for answer in first.values() {
        let n = answer["receipt_number"].as_i64().expect("receipt_number");
        assert!(numbers.insert(n), "{engine}: receipt number {n} twice");
        let text = receipt_text(&http, &server.base, &answer["bill_id"], &admin).await;
        assert!(
            text.lines()
                .any(|l| l.starts_with(&format!("Receipt {n} "))),
            "{engine}: the receipt of {answer} is not number {n}:\n{text}"
        );
    }
    for p in &acked {
        let Outcome::Acked(answer) = &p.outcome else {
            unreachable!()
        };
        let n = answer["receipt_number"].as_i64().expect("receipt_number");
        assert!(
            numbers.contains(&n),
            "{engine}: acknowledged {answer} lost its receipt"
        );
    }
    let expected: std::collections::BTreeSet<i64> = (1..=first.len() as i64).collect();
    assert_eq!(numbers, expected, "{engine}: receipt numbers have a gap");
    eprintln!(
        "{engine}: receipts 1..={} after the SIGKILL, {} of them acknowledged before it",
        first.len(),
        acked.len()
    );
    drop(server);
}

/// The text receipt of bill `bill` (200, else the test fails).
async fn receipt_text(http: &reqwest::Client, base: &str, bill: &Value, token: &str) -> String {
    let res = timeout(
        REQUEST_TIMEOUT,
        http.get(format!("{base}/api/v1/bills/{bill}/receipt"))
            .bearer_auth(token)
            .header("accept", "text/plain")
            .send(),
    )
    .await
    .expect("receipt in time")
    .expect("receipt answered");
    let status = res.status().as_u16();
    let text = res.text().await.expect("receipt body");
    assert_eq!(status, 200, "receipt of bill {bill}: {text}");
    text
}

/// Issue 13: three trolleys are collected at the pickup bay and the server is killed the moment
/// the last collect is answered. After the restart none is back at the pickup bay: each is
/// returning or parked, they all park, no two overlap, and collecting again is a repeat.
async fn collect_run(engine: &str, data_dir: &Path, database_url: Option<&str>) {
    let codes = plain_codes();
    let http = reqwest::Client::builder()
        .timeout(REQUEST_TIMEOUT)
        .build()
        .expect("http client");
    let mut server = Server::start_with(data_dir, database_url, FAST).await;
    let creds = server.credentials();
    let admin = creds.admin.clone();
    let post = |base: &str, path: String, token: String, body: Option<Value>| {
        let (http, base) = (http.clone(), base.to_owned());
        async move {
            timeout(
                REQUEST_TIMEOUT,
                call(
                    &http,
                    reqwest::Method::POST,
                    format!("{base}{path}"),
                    &token,
                    body,
                ),
            )
            .await
            .expect("answer in time")
            .expect("answered")
        }
    };
    let ours = [1u32, 2, 3];
    for n in ours {
        let token = support::creds::scanner(&creds, n.into());
        let (code, _) = &codes[n as usize % codes.len()];
        let body = json!({"scan_id": format!("c-{n}"), "code": code});
        let scan = post(
            &server.base,
            format!("/api/v1/trolleys/{n}/bill/scans"),
            token.clone(),
            Some(body),
        );
        assert_eq!(scan.await.0, 201, "{engine}");
        let checkout = post(
            &server.base,
            format!("/api/v1/trolleys/{n}/checkout"),
            token,
            None,
        )
        .await;
        assert_eq!(checkout.0, 200, "{engine}: {}", checkout.1);
    }
    // Paid at their tills, in whatever order they get there; then at the pickup bay.
    timeout(DRIVE_TIMEOUT, async {
        loop {
            let mut ready = 0;
            for n in ours {
                let t = get_ok(&http, &server.base, &format!("/api/v1/trolleys/{n}"), &admin).await;
                match t["phase"].as_str() {
                    Some("at_till") => {
                        let bill =
                            get_ok(&http, &server.base, &format!("/api/v1/trolleys/{n}/bill"), &admin)
                                .await;
                        let body = json!({"trolley": n, "method": "card",
                            "amount_minor": bill["total_minor"], "payment_id": format!("c-pay-{n}")});
                        let (status, answer) =
                            post(&server.base, format!("/api/v1/tills/{}/payments", t["till"]), admin.clone(), Some(body))
                                .await;
                        assert_eq!(status, 201, "{engine}: {answer}");
                    }
                    Some("ready_for_pickup") => ready += 1,
                    _ => {}
                }
            }
            if ready == ours.len() {
                return;
            }
            sleep(Duration::from_millis(200)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{engine}: not all at the pickup bay in time"));
    for n in ours {
        let token = support::creds::scanner(&creds, n.into());
        let (status, answer) = post(
            &server.base,
            format!("/api/v1/trolleys/{n}/collect"),
            token,
            None,
        )
        .await;
        assert_eq!(status, 200, "{engine}: {answer}");
        assert_eq!(answer["already_collected"], false, "{engine}: {answer}");
    }
    let status = server.sigkill().expect("the server was running");
    assert_eq!(status.signal(), Some(9), "{status}");

    let server = Server::start_with(data_dir, database_url, FAST).await;
    for n in ours {
        let t = get_ok(
            &http,
            &server.base,
            &format!("/api/v1/trolleys/{n}"),
            &admin,
        )
        .await;
        assert!(
            matches!(t["phase"].as_str(), Some("returning" | "parked")),
            "{engine}: trolley {n} after the SIGKILL: {t}"
        );
    }
    let all = timeout(DRIVE_TIMEOUT, async {
        loop {
            let all = get_ok(&http, &server.base, "/api/v1/trolleys", &admin).await;
            let parked = all
                .as_array()
                .expect("trolleys")
                .iter()
                .filter(|t| t["phase"] == "parked")
                .count();
            if parked == ours.len() {
                return all;
            }
            sleep(Duration::from_millis(200)).await;
        }
    })
    .await
    .unwrap_or_else(|_| panic!("{engine}: not all parked in time:\n{}", server.log()));
    let at: Vec<(u64, f64, f64)> = all
        .as_array()
        .expect("trolleys")
        .iter()
        .map(|t| {
            let p = &t["pose"];
            (
                t["number"].as_u64().unwrap(),
                p["x"].as_f64().unwrap(),
                p["y"].as_f64().unwrap(),
            )
        })
        .collect();
    for (i, a) in at.iter().enumerate() {
        for b in &at[i + 1..] {
            let d = (a.1 - b.1).hypot(a.2 - b.2);
            assert!(
                d >= 0.5,
                "{engine}: trolleys {} and {} overlap: {d} m apart",
                a.0,
                b.0
            );
        }
    }
    for n in ours {
        let token = support::creds::trolley(&creds, n.into());
        let (status, answer) = post(
            &server.base,
            format!("/api/v1/trolleys/{n}/collect"),
            token,
            None,
        )
        .await;
        assert_eq!(status, 200, "{engine}: {answer}");
        assert_eq!(
            answer,
            json!({"trolley": n, "phase": "parked", "already_collected": true}),
            "{engine}"
        );
    }
    eprintln!("{engine}: 3 collected trolleys went home across the SIGKILL and parked apart");
    drop(server);
}

/// Units of each line the refund run's bill sells.
const REFUND_UNITS: u32 = 4;

/// Issue 13: a paid bill of three lines of 4 units; three cashiers refund it unit by unit
/// (one refund per unit, each with its own `refund_id`), and the server is SIGKILLed after a
/// few are acknowledged. After the restart every refund is retried twice with its body: an
/// acknowledged one answers its first answer (200), an unacknowledged one is given now (201)
/// or was given before the kill (200) — each once. Then every line has given back exactly its
/// 4 units and its total, one more unit is 409, and the receipts are 1..=13 with no gap.
async fn refund_run(engine: &str, data_dir: &Path, database_url: Option<&str>) {
    let codes = plain_codes();
    let http = reqwest::Client::builder()
        .timeout(REQUEST_TIMEOUT)
        .build()
        .expect("http client");
    let mut server = Server::start_with(data_dir, database_url, FAST).await;
    let creds = server.credentials();
    let admin = creds.admin.clone();
    let cashier = creds.cashier.clone();
    // 1. A paid bill on trolley 1: three products, 4 units each, paid at its till over REST.
    let scanner = support::creds::scanner(&creds, 1);
    for (i, (code, _)) in codes.iter().take(3).enumerate() {
        let body =
            json!({"scan_id": format!("rf-scan-{i}"), "code": code, "quantity": REFUND_UNITS});
        let (status, answer) = send(
            &http,
            &server.base,
            reqwest::Method::POST,
            "/api/v1/trolleys/1/bill/scans".into(),
            scanner.clone(),
            Some(body),
        )
        .await
        .expect("scan answered");
        assert_eq!(status, 201, "{engine}: {answer}");
    }
    let (status, answer) = send(
        &http,
        &server.base,
        reqwest::Method::POST,
        "/api/v1/trolleys/1/checkout".into(),
        scanner,
        None,
    )
    .await
    .expect("checkout answered");
    assert_eq!(status, 200, "{engine}: {answer}");
    let paid = timeout(DRIVE_TIMEOUT, async {
        loop {
            let t = get_ok(&http, &server.base, "/api/v1/trolleys/1", &admin).await;
            if t["phase"] == "at_till" {
                let bill = get_ok(&http, &server.base, "/api/v1/trolleys/1/bill", &admin).await;
                let body = json!({"trolley": 1, "method": "card",
                    "amount_minor": bill["total_minor"], "payment_id": "rf-pay"});
                let (status, answer) = send(
                    &http,
                    &server.base,
                    reqwest::Method::POST,
                    format!("/api/v1/tills/{}/payments", t["till"]),
                    admin.clone(),
                    Some(body),
                )
                .await
                .expect("payment answered");
                assert_eq!(status, 201, "{engine}: {answer}");
                return answer;
            }
            sleep(Duration::from_millis(200)).await;
        }
    })
    .await
    .unwrap_or_else(|_| {
        panic!(
            "{engine}: trolley 1 never reached its till:\n{}",
            server.log()
        )
    });
    let bill_id = paid["bill_id"].as_i64().expect("bill_id");
    let sale_number = paid["receipt_number"].as_i64().expect("receipt_number");
    let bill = get_ok(
        &http,
        &server.base,
        &format!("/api/v1/bills/{bill_id}"),
        &admin,
    )
    .await;
    let lines: Vec<(i64, i64)> = bill["lines"]
        .as_array()
        .expect("lines")
        .iter()
        .map(|l| {
            (
                l["line"].as_i64().expect("line"),
                l["line_total_minor"].as_i64().expect("total"),
            )
        })
        .collect();
    assert_eq!(lines.len(), 3, "{engine}: {bill}");
    let path = format!("/api/v1/bills/{bill_id}/refunds");
    let body_of = |line: i64, unit: u32| {
        json!({"refund_id": format!("rf-{line}-{unit}"), "lines": [{"line": line, "quantity": 1}],
               "reason": "crash test", "method": if unit.is_multiple_of(2) { "cash" } else { "card" }})
    };

    // 2. Three cashiers refund a line each, unit by unit; SIGKILL after a few acknowledgements.
    let kill_after = rand::random_range(2..7usize);
    let acks = Arc::new(AtomicUsize::new(0));
    let tasks: Vec<_> = lines
        .iter()
        .map(|&(line, _)| {
            let (http, acks, base, path, token) = (
                http.clone(),
                acks.clone(),
                server.base.clone(),
                path.clone(),
                cashier.clone(),
            );
            tokio::spawn(async move {
                let mut out = Vec::new();
                for unit in 1..=REFUND_UNITS {
                    let body = body_of(line, unit);
                    let outcome = match send(
                        &http,
                        &base,
                        reqwest::Method::POST,
                        path.clone(),
                        token.clone(),
                        Some(body.clone()),
                    )
                    .await
                    {
                        Some((201, answer)) => Outcome::Acked(answer),
                        Some((status, _)) => Outcome::Refused(status),
                        None => Outcome::NoAnswer,
                    };
                    let dead = matches!(outcome, Outcome::NoAnswer);
                    if matches!(outcome, Outcome::Acked(_)) {
                        acks.fetch_add(1, Ordering::SeqCst);
                    }
                    out.push((body, outcome));
                    if dead {
                        break;
                    }
                }
                out
            })
        })
        .collect();
    timeout(PHASE_TIMEOUT, async {
        while acks.load(Ordering::SeqCst) < kill_after {
            sleep(Duration::from_millis(1)).await;
        }
    })
    .await
    .unwrap_or_else(|_| {
        panic!(
            "{engine}: no {kill_after} refunds in time:\n{}",
            server.log()
        )
    });
    let status = server.sigkill().expect("the server was running");
    assert_eq!(status.signal(), Some(9), "{status}");
    let mut attempts: Vec<(Value, Outcome)> = Vec::new();
    for t in tasks {
        attempts.extend(
            timeout(PHASE_TIMEOUT, t)
                .await
                .expect("cashier ends")
                .expect("no panic"),
        );
    }
    let refused: Vec<_> = attempts
        .iter()
        .filter(|(_, o)| matches!(o, Outcome::Refused(s) if *s != 503))
        .collect();
    assert!(refused.is_empty(), "{engine}: refunds refused: {refused:?}");
    let acked = attempts
        .iter()
        .filter(|(_, o)| matches!(o, Outcome::Acked(_)))
        .count();
    eprintln!(
        "{engine}: killed after {acked} acknowledged refunds of {} attempts",
        attempts.len()
    );

    // 3. Restart; every refund (attempted or not yet) twice with its body.
    let server = Server::start_with(data_dir, database_url, FAST).await;
    let mut answers: Vec<Value> = Vec::new();
    for &(line, _) in &lines {
        for unit in 1..=REFUND_UNITS {
            let body = body_of(line, unit);
            let before = attempts
                .iter()
                .find(|(b, _)| *b == body)
                .map(|(_, o)| o.clone());
            let (s1, first) = send(
                &http,
                &server.base,
                reqwest::Method::POST,
                path.clone(),
                cashier.clone(),
                Some(body.clone()),
            )
            .await
            .expect("retry answered");
            let (s2, second) = send(
                &http,
                &server.base,
                reqwest::Method::POST,
                path.clone(),
                admin.clone(),
                Some(body.clone()),
            )
            .await
            .expect("retry answered");
            match &before {
                Some(Outcome::Acked(original)) => {
                    assert_eq!(s1, 200, "{engine}: retry of acknowledged {body}: {first}");
                    assert_eq!(&first, original, "{engine}: retry of acknowledged {body}");
                }
                _ => assert!(s1 == 200 || s1 == 201, "{engine}: {body}: {s1} {first}"),
            }
            assert_eq!(s2, 200, "{engine}: second retry of {body}: {second}");
            assert_eq!(second, first, "{engine}: retries of {body} differ");
            answers.push(first);
        }
    }

    // 4. Each refund given once; each line exactly its units and its total; nothing more.
    let list = get_ok(&http, &server.base, &path, &admin).await;
    let list = list.as_array().expect("refunds");
    assert_eq!(
        list.len(),
        lines.len() * REFUND_UNITS as usize,
        "{engine}: {list:?}"
    );
    for a in &answers {
        let stored: Vec<&Value> = list
            .iter()
            .filter(|r| r["refund_id"] == a["refund_id"])
            .collect();
        assert_eq!(
            stored,
            vec![a],
            "{engine}: {} stored once, as answered",
            a["refund_id"]
        );
    }
    for &(line, total) in &lines {
        let (units, amount) = list
            .iter()
            .flat_map(|r| r["lines"].as_array().expect("lines").iter())
            .filter(|l| l["line"] == line)
            .fold((0, 0), |(u, m), l| {
                (
                    u + l["quantity"].as_i64().unwrap(),
                    m + l["amount_minor"].as_i64().unwrap(),
                )
            });
        assert_eq!(
            (units, amount),
            (i64::from(REFUND_UNITS), total),
            "{engine}: line {line}"
        );
    }
    let more = json!({"refund_id": "rf-more", "lines": [{"line": lines[0].0, "quantity": 1}],
                      "reason": "one too many", "method": "cash"});
    let (status, answer) = send(
        &http,
        &server.base,
        reqwest::Method::POST,
        path.clone(),
        cashier.clone(),
        Some(more),
    )
    .await
    .expect("answered");
    assert_eq!(status, 409, "{engine}: {answer}");
    let mut numbers: Vec<i64> = list
        .iter()
        .map(|r| r["receipt_number"].as_i64().expect("number"))
        .collect();
    numbers.push(sale_number);
    numbers.sort_unstable();
    assert_eq!(
        numbers,
        (1..=numbers.len() as i64).collect::<Vec<_>>(),
        "{engine}: receipt numbers"
    );
    let res = timeout(
        REQUEST_TIMEOUT,
        http.get(format!(
            "{}/api/v1/refunds/{}/receipt",
            server.base,
            answers[0]["refund_id"].as_str().unwrap()
        ))
        .bearer_auth(&admin)
        .header("accept", "text/plain")
        .send(),
    )
    .await
    .expect("receipt in time")
    .expect("receipt answered");
    assert_eq!(res.status(), 200, "{engine}");
    let text = res.text().await.expect("receipt body");
    assert!(
        text.lines()
            .any(|l| l.starts_with(&format!("Refund of receipt {sale_number} "))),
        "{engine}: the refund receipt does not name sale {sale_number}:\n{text}"
    );
    eprintln!(
        "{engine}: {} refunds given once each across the SIGKILL, receipts 1..={}",
        list.len(),
        numbers.len()
    );
    drop(server);
}

/// What one scan request came back with.
#[derive(Debug, Clone)]
enum Outcome {
    /// 201: committed, by the server's word. The body is kept to compare with retries.
    Acked(Value),
    /// An answer that is not 201 (only 503 is legitimate here): not acknowledged.
    Refused(u16),
    /// No answer at all (connection refused or reset, timeout): not acknowledged.
    NoAnswer,
}

/// One scan attempt.
#[derive(Debug, Clone)]
struct Attempt {
    trolley: u32,
    scan_id: String,
    code: String,
    /// The GTIN-14 the code resolves to: what the bill line shows.
    gtin: String,
    outcome: Outcome,
}

async fn crash_run(engine: &str, data_dir: &Path, database_url: Option<&str>) {
    let codes = plain_codes();
    assert!(codes.len() >= 20, "the demo catalogue has plain items");
    let http = reqwest::Client::builder()
        .timeout(REQUEST_TIMEOUT)
        .pool_max_idle_per_host(128)
        .build()
        .expect("http client");

    // 1. Start, scan from 60 tasks, SIGKILL after a random number of acknowledgements.
    let mut server = Server::start(data_dir, database_url).await;
    let creds = server.credentials();
    let kill_after = rand::random_range(KILL_AFTER_ACKS);
    let acks = Arc::new(AtomicUsize::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let mut tasks = Vec::new();
    for trolley in 1..=TROLLEYS {
        let token = support::creds::scanner(&creds, trolley.into());
        for worker in 0..TASKS_PER_TROLLEY {
            tasks.push(tokio::spawn(scanner(
                http.clone(),
                server.base.clone(),
                token.clone(),
                trolley,
                worker,
                codes.clone(),
                acks.clone(),
                stop.clone(),
            )));
        }
    }
    let waited = timeout(PHASE_TIMEOUT, async {
        while acks.load(Ordering::SeqCst) < kill_after && !tasks.iter().all(|t| t.is_finished()) {
            sleep(Duration::from_millis(2)).await;
        }
    })
    .await;
    assert!(waited.is_ok(), "no {kill_after} acknowledgements in time");
    let acked_at_kill = acks.load(Ordering::SeqCst);
    let status = server.sigkill().expect("the server was running");
    assert_eq!(
        status.signal(),
        Some(9),
        "the server died of SIGKILL mid-run, not of its own accord: {status}"
    );
    stop.store(true, Ordering::SeqCst);
    let mut attempts: Vec<Attempt> = Vec::new();
    for t in tasks {
        let done = timeout(PHASE_TIMEOUT, t).await.expect("scanner task ends");
        attempts.extend(done.expect("scanner task does not panic"));
    }
    let acked = attempts
        .iter()
        .filter(|a| matches!(a.outcome, Outcome::Acked(_)))
        .count();
    let refused = attempts
        .iter()
        .filter(|a| matches!(a.outcome, Outcome::Refused(_)))
        .count();
    let unanswered = attempts.len() - acked - refused;
    eprintln!(
        "{engine}: killed after {acked_at_kill} acks (target {kill_after}); \
         {} attempts: {acked} acknowledged, {refused} refused, {unanswered} unanswered",
        attempts.len()
    );
    assert!(acked > 0, "the run acknowledged nothing before the kill");
    if unanswered == 0 {
        // Legal (every request in flight was answered before the kill), but then this run
        // proved less than it could: say so rather than fail.
        eprintln!("notice: {engine}: the kill left no request unanswered");
    }
    let unexpected: Vec<_> = attempts
        .iter()
        .filter(|a| matches!(a.outcome, Outcome::Refused(s) if s != 503))
        .map(|a| (&a.scan_id, &a.outcome))
        .collect();
    assert!(
        unexpected.is_empty(),
        "valid scans were refused with something other than 503: {unexpected:?}"
    );

    // 2. Restart on the same data: acknowledged scans once each, the rest at most once.
    let mut server = Server::start(data_dir, database_url).await;
    let creds = server.credentials();
    let admin = creds.admin.clone();
    let acked_per = count(
        attempts
            .iter()
            .filter(|a| matches!(a.outcome, Outcome::Acked(_))),
    );
    let unacked_per = count(
        attempts
            .iter()
            .filter(|a| !matches!(a.outcome, Outcome::Acked(_))),
    );
    let mut committed_unacked = 0u64;
    for trolley in 1..=TROLLEYS {
        let on_bill = bill_quantities(&http, &server.base, &admin, trolley).await;
        for (gtin, &q) in &on_bill {
            let key = (trolley, gtin.clone());
            let a = acked_per.get(&key).copied().unwrap_or(0);
            let u = unacked_per.get(&key).copied().unwrap_or(0);
            assert!(
                a + u > 0,
                "{engine}: trolley {trolley} has {q} × {gtin}, which no scanner sent"
            );
            assert!(
                q >= a,
                "{engine}: trolley {trolley} lost acknowledged scans of {gtin}: {q} on the bill, {a} acknowledged"
            );
            assert!(
                q <= a + u,
                "{engine}: trolley {trolley} has {q} × {gtin}, more than the {a} acknowledged + {u} unacknowledged attempts"
            );
            committed_unacked += q - a;
        }
        for ((t, gtin), &a) in &acked_per {
            if *t == trolley {
                assert!(
                    on_bill.contains_key(gtin),
                    "{engine}: trolley {trolley} lost all {a} acknowledged scans of {gtin}"
                );
            }
        }
    }
    eprintln!(
        "{engine}: after restart every acknowledged scan is on its bill; \
         {committed_unacked} unacknowledged scans had been committed"
    );

    // 3. Retry every scan, twice, with its scan_id: the first answers come back unchanged and
    //    the bills end up with exactly the distinct scans attempted.
    let tokens: HashMap<u32, String> = (1..=TROLLEYS)
        .map(|n| (n, support::creds::scanner(&creds, n.into())))
        .collect();
    let mut first_answers: HashMap<String, Value> = HashMap::new();
    for round in 1..=2 {
        let answers = retry_all(&http, &server.base, &tokens, &attempts).await;
        for (a, (status, body)) in attempts.iter().zip(answers) {
            assert_eq!(
                status, 201,
                "{engine}: retry {round} of {} ({:?}) answered {status}: {body}",
                a.scan_id, a.outcome
            );
            if let Outcome::Acked(original) = &a.outcome {
                assert_eq!(
                    &body, original,
                    "{engine}: retry of acknowledged {} gave a different answer",
                    a.scan_id
                );
            }
            match first_answers.get(&a.scan_id) {
                Some(first) => assert_eq!(
                    &body, first,
                    "{engine}: second retry of {} gave a different answer",
                    a.scan_id
                ),
                None => {
                    first_answers.insert(a.scan_id.clone(), body);
                }
            }
        }
    }
    let attempted_per = count(attempts.iter());
    for trolley in 1..=TROLLEYS {
        let on_bill = bill_quantities(&http, &server.base, &admin, trolley).await;
        let expected: BTreeMap<String, u64> = attempted_per
            .iter()
            .filter(|((t, _), _)| *t == trolley)
            .map(|((_, g), &n)| (g.clone(), n))
            .collect();
        assert_eq!(
            on_bill, expected,
            "{engine}: trolley {trolley}'s bill after retries is not the set of distinct scans attempted"
        );
    }
    eprintln!(
        "{engine}: after two retries of all {} scans every bill equals the distinct scans attempted",
        attempts.len()
    );
    let _ = server.sigkill();
}

/// One scanner task: scans with fresh `scan_id`s until the server stops answering (the kill),
/// the stop flag, or its quota.
#[expect(
    clippy::too_many_arguments,
    reason = "one task's whole setup, passed once"
)]
async fn scanner(
    http: reqwest::Client,
    base: String,
    token: String,
    trolley: u32,
    worker: u32,
    codes: Arc<Vec<(String, String)>>,
    acks: Arc<AtomicUsize>,
    stop: Arc<AtomicBool>,
) -> Vec<Attempt> {
    let url = format!("{base}/api/v1/trolleys/{trolley}/bill/scans");
    let mut out = Vec::new();
    for i in 0..MAX_SCANS_PER_TASK {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let (code, gtin) = &codes[((trolley * 7 + worker * 13 + i) as usize) % codes.len()];
        let scan_id = format!("crash-{trolley}-{worker}-{i}");
        let res = http
            .post(&url)
            .bearer_auth(&token)
            .json(&json!({ "scan_id": scan_id, "code": code }))
            .send()
            .await;
        let outcome = match res {
            Ok(r) => {
                let status = r.status().as_u16();
                match r.json::<Value>().await {
                    Ok(body) if status == 201 => Outcome::Acked(body),
                    // The body was cut off: the server died after the status line.
                    Err(_) if status == 201 => Outcome::NoAnswer,
                    _ => Outcome::Refused(status),
                }
            }
            Err(_) => Outcome::NoAnswer,
        };
        let dead = matches!(outcome, Outcome::NoAnswer);
        if matches!(outcome, Outcome::Acked(_)) {
            acks.fetch_add(1, Ordering::SeqCst);
        }
        out.push(Attempt {
            trolley,
            scan_id,
            code: code.clone(),
            gtin: gtin.clone(),
            outcome,
        });
        if dead {
            break;
        }
    }
    out
}

/// Sends every attempt again (same `scan_id`, same code), 64 at a time; answers in order.
async fn retry_all(
    http: &reqwest::Client,
    base: &str,
    tokens: &HashMap<u32, String>,
    attempts: &[Attempt],
) -> Vec<(u16, Value)> {
    use futures::StreamExt as _;
    let answers = futures::stream::iter(attempts.iter().map(|a| {
        let req = http
            .post(format!("{base}/api/v1/trolleys/{}/bill/scans", a.trolley))
            .bearer_auth(&tokens[&a.trolley])
            .json(&json!({ "scan_id": a.scan_id, "code": a.code }));
        async move {
            let r = req.send().await.expect("retry gets an answer");
            let status = r.status().as_u16();
            let body: Value = r.json().await.expect("retry answer is JSON");
            (status, body)
        }
    }))
    .buffered(64)
    .collect::<Vec<_>>();
    timeout(PHASE_TIMEOUT, answers)
        .await
        .expect("retries finish in time")
}

/// Units per GTIN on trolley `n`'s bill (which must be open and add up).
async fn bill_quantities(
    http: &reqwest::Client,
    base: &str,
    admin: &str,
    n: u32,
) -> BTreeMap<String, u64> {
    let res = timeout(
        REQUEST_TIMEOUT,
        http.get(format!("{base}/api/v1/trolleys/{n}/bill"))
            .bearer_auth(admin)
            .send(),
    )
    .await
    .expect("bill in time")
    .expect("bill answered");
    assert_eq!(res.status(), 200, "GET bill of trolley {n}");
    let bill: Value = res.json().await.expect("bill JSON");
    assert_eq!(bill["state"], "open", "trolley {n}: {bill}");
    let mut out = BTreeMap::new();
    let mut sum = 0i64;
    for line in bill["lines"].as_array().expect("lines") {
        let gtin = line["gtin"].as_str().expect("line gtin").to_owned();
        let q = line["quantity"]
            .as_u64()
            .expect("plain items have a quantity");
        *out.entry(gtin).or_insert(0) += q;
        sum += line["line_total_minor"].as_i64().expect("line total");
    }
    assert_eq!(
        Some(sum),
        bill["total_minor"].as_i64(),
        "trolley {n}: lines add up to the total"
    );
    out
}

/// Attempts per (trolley, GTIN), each scan_id once.
fn count<'a>(attempts: impl Iterator<Item = &'a Attempt>) -> HashMap<(u32, String), u64> {
    let mut seen = std::collections::HashSet::new();
    let mut out = HashMap::new();
    for a in attempts {
        if seen.insert((a.trolley, a.scan_id.clone())) {
            *out.entry((a.trolley, a.gtin.clone())).or_insert(0) += 1;
        }
    }
    out
}

/// `(code as a scanner reads it, GTIN-14 on the bill)` of the demo catalogue's plain items:
/// sold per piece, no age limit, resolving to themselves.
fn plain_codes() -> Arc<Vec<(String, String)>> {
    let layouts = demo::label_layouts();
    let codes = demo::catalogue()
        .into_iter()
        .filter(|p| matches!(p.pricing, Pricing::Unit(_)) && p.min_age.is_none() && p.active)
        .filter_map(|p| {
            let code = p.gtin.short_form().to_owned();
            match resolve(&code, &layouts).ok()?.item {
                Item::Product { gtin } if gtin == p.gtin => {
                    Some((code, p.gtin.as_str().to_owned()))
                }
                _ => None,
            }
        })
        .take(40)
        .collect();
    Arc::new(codes)
}
