//! The server binary as a child process on a free port, to kill with SIGKILL and start again on
//! the same data.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::Duration;

use tillway::runtime::seed::Credentials;
use tokio::time::sleep;

use super::creds;

/// The server binary as a child process; SIGKILLed when dropped.
pub struct Server {
    child: Option<Child>,
    pub base: String,
    data_dir: PathBuf,
}

impl Server {
    /// Starts the binary on a free port and waits until `/api/v1/ready` answers 200.
    pub async fn start(data_dir: &Path, database_url: Option<&str>) -> Server {
        Self::start_with(data_dir, database_url, &[]).await
    }

    /// [`Server::start`] with extra settings.
    pub async fn start_with(
        data_dir: &Path,
        database_url: Option<&str>,
        extra: &[(&str, &str)],
    ) -> Server {
        let bin = std::env::var_os("TILLWAY_BIN")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_tillway")));
        let port = free_port();
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(data_dir.join("server.log"))
            .expect("server log");
        let mut cmd = Command::new(&bin);
        cmd.arg("serve")
            .env("TILLWAY_BIND", format!("127.0.0.1:{port}"))
            .env("TILLWAY_DATA_DIR", data_dir)
            .env("TILLWAY_DEMO", "1")
            // No living demo: simulated shoppers would check out the bills being scanned.
            .env("TILLWAY_SIM_SHOPPERS", "0")
            .env("TILLWAY_SIM_CASHIER", "0")
            .env("RUST_LOG", "warn")
            .env_remove("TILLWAY_PUBLIC_URL")
            .env_remove("TILLWAY_DEMO_PRODUCTS")
            .envs(extra.iter().copied())
            .stdin(Stdio::null())
            .stdout(log.try_clone().expect("log handle"))
            .stderr(log);
        match database_url {
            Some(url) => cmd.env("DATABASE_URL", url),
            None => cmd.env_remove("DATABASE_URL"),
        };
        let child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("starting {}: {e}", bin.display()));
        let mut server = Server {
            child: Some(child),
            base: format!("http://127.0.0.1:{port}"),
            data_dir: data_dir.to_owned(),
        };
        let probe = reqwest::Client::builder()
            .timeout(Duration::from_secs(2))
            .build()
            .expect("http client");
        for _ in 0..600 {
            if let Some(status) = server
                .child
                .as_mut()
                .and_then(|c| c.try_wait().ok().flatten())
            {
                panic!("the server exited with {status}:\n{}", server.log());
            }
            let url = format!("{}/api/v1/ready", server.base);
            if let Ok(r) = probe.get(url).send().await
                && r.status() == 200
            {
                return server;
            }
            sleep(Duration::from_millis(100)).await;
        }
        panic!("the server was not ready in 60 s:\n{}", server.log());
    }

    /// The demo credentials it wrote into its data dir, whose `base_url` is where it listens.
    pub fn credentials(&self) -> Credentials {
        let path = self.data_dir.join("demo-credentials.json");
        let creds =
            creds::read(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        assert_eq!(creds.base_url, self.base, "base_url follows the bind");
        creds
    }

    /// What it wrote to stdout and stderr, across restarts on the same data dir.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.data_dir.join("server.log")).unwrap_or_default()
    }

    /// SIGKILL (what `Child::kill` sends on Unix) and reap; how it ended, if it was running.
    pub fn sigkill(&mut self) -> Option<ExitStatus> {
        let mut c = self.child.take()?;
        let _ = c.kill();
        c.wait().ok()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.sigkill();
    }
}

/// A port nobody listens on right now (the OS's pick, released at once).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}
