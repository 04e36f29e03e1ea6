//! What the test binaries share: a database made per test ([`db`]), the real server in this
//! process with typed calls ([`app`]) or as a child process ([`process`]) with plain HTTP calls
//! ([`http`]), the demo credentials ([`creds`]), the `api.yaml` contract every answer is checked
//! against ([`contract`]), picks from the demo catalogue ([`demo`]) and the public scenario files
//! ([`scenarios`]).
//!
//! Each test binary that needs it includes it with `mod support;` (`tests/api/main.rs` with
//! `#[path = "../support/mod.rs"]`). Cargo builds no test target of its own from a subfolder
//! with a `mod.rs`.

// Every binary compiles all of this module and uses only a part of it, a different part in each,
// so each would warn about the rest: unused items, re-exports and `on_both!`. The crate's usual
// `#[expect]` cannot say that: an expectation fulfilled in one binary is unfulfilled in the next.
// One `allow` here, for the shared module only, is the honest choice.
#![allow(dead_code, unused_imports, unused_macros)]

pub mod app;
pub mod contract;
pub mod creds;
pub mod db;
pub mod demo;
pub mod fleet;
pub mod http;
pub mod process;
pub mod scenarios;

pub use app::{Reply, TestApp, checkout, checkout_ok, fill, fill_and_check_out, scan, scan_ok};
pub use contract::contract;
pub use db::{Engine, TestDb};

/// Defines one `sqlite` and one `postgres` test per listed `async fn name(app: TestApp)`.
macro_rules! on_both {
    ($($name:ident),* $(,)?) => { $(
        mod $name {
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn sqlite() {
                let app = crate::support::TestApp::spawn(crate::support::Engine::Sqlite).await;
                super::$name(app.expect("sqlite always runs")).await;
            }
            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn postgres() {
                if let Some(app) =
                    crate::support::TestApp::spawn(crate::support::Engine::Postgres).await
                {
                    super::$name(app).await;
                }
            }
        }
    )* };
}
pub(crate) use on_both;
