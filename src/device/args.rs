//! The command line of `tillway device`: flags in, a [`DeviceConfig`] out.
//!
//! PURE: parsing only; running it is [`super::run`].

use super::DeviceConfig;
use super::body::{BodyConfig, Limits};
use super::driver::DriverConfig;
use super::link::LinkConfig;
use super::protocol::Protocol;

/// Command-line arguments of `tillway device`: one simulated trolley against a running server.
#[derive(Debug, Clone, clap::Args)]
pub struct DeviceArgs {
    /// The server's base URL.
    #[arg(long, default_value = "http://127.0.0.1:8080")]
    pub server: String,
    /// The trolley's number.
    #[arg(long)]
    pub trolley: u32,
    /// The trolley's token (`tw_…`, in demo-credentials.json under `trolleys`). The
    /// environment keeps it out of the process list.
    #[arg(long, env = "TILLWAY_DEVICE_TOKEN", hide_env_values = true)]
    pub token: String,
    /// Acceleration limit [m/s²].
    #[arg(long, default_value_t = 1.5)]
    pub accel: f64,
    /// Braking limit [m/s²].
    #[arg(long, default_value_t = 1.5)]
    pub brake: f64,
    /// Top speed [m/s].
    #[arg(long, default_value_t = 1.2)]
    pub max_speed: f64,
    /// Each pose leaves this long after it was measured [ms].
    #[arg(long, default_value_t = 0)]
    pub lag_ms: u64,
    /// Standard deviation of the pose noise on each axis [m].
    #[arg(long, default_value_t = 0.0)]
    pub noise_m: f64,
    /// Probability that a pose is dropped [0–1].
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Lose the connection about this often (jittered ±50 %; 0: never) [s].
    #[arg(long, default_value_t = 0.0)]
    pub disconnect_every_s: f64,
    /// For this long each time [ms].
    #[arg(long, default_value_t = 0)]
    pub disconnect_ms: u64,
    /// The device clock's offset from the true clock [ms] (e.g. 987654).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub clock_offset_ms: i64,
    /// Protocol 1 (poses without `t_ms`, no clock answers: a server before issue 11) or 2.
    #[arg(long, default_value = "2")]
    pub protocol: Protocol,
    /// Where the trolley stands at the start, `x,y` [m]; else where the server has it.
    #[arg(long, value_parser = parse_xy, allow_negative_numbers = true)]
    pub start: Option<[f64; 2]>,
    /// Seed of the noise, drops and disconnect jitter.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A pose every this long [ms].
    #[arg(long, default_value_t = 100)]
    pub pose_period_ms: u64,
    /// The server's planning tick (`TILLWAY_TICK_MS`): a protocol-1 waypoint is to be reached
    /// this long after it was planned [ms].
    #[arg(long, default_value_t = 100)]
    pub tick_ms: u64,
    /// Print a line every this long [ms].
    #[arg(long, default_value_t = 1_000)]
    pub print_every_ms: u64,
}

impl DeviceArgs {
    /// The device these flags describe (checked when it is spawned).
    pub fn config(&self) -> DeviceConfig {
        let mut cfg = DeviceConfig::new(&self.server, self.trolley, &self.token);
        cfg.start = self.start;
        cfg.driver = DriverConfig {
            body: BodyConfig {
                limits: Limits {
                    max_speed_mps: self.max_speed,
                    accel_mps2: self.accel,
                    brake_mps2: self.brake,
                },
                ..BodyConfig::default()
            },
            link: LinkConfig {
                pose_period_ms: self.pose_period_ms,
                lag_ms: self.lag_ms,
                noise_m: self.noise_m,
                drop_p: self.drop,
                disconnect_every_s: self.disconnect_every_s,
                disconnect_ms: self.disconnect_ms,
            },
            protocol: self.protocol,
            clock_offset_ms: self.clock_offset_ms,
            tick_ms: self.tick_ms,
            seed: self.seed,
        };
        cfg
    }
}

/// `x,y` in metres, e.g. `44,20` or `-1.5,3`.
pub fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let bad = || format!("`{s}`: expected x,y in metres, e.g. 44.0,20.0");
    let (x, y) = s.split_once(',').ok_or_else(bad)?;
    let x: f64 = x.trim().parse().map_err(|_| bad())?;
    let y: f64 = y.trim().parse().map_err(|_| bad())?;
    if !(x.is_finite() && y.is_finite()) {
        return Err(bad());
    }
    Ok([x, y])
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: DeviceArgs,
    }

    #[test]
    fn flags_become_a_device() {
        let cli = Cli::try_parse_from([
            "device",
            "--trolley",
            "3",
            "--token",
            "tw_x",
            "--lag-ms",
            "150",
            "--noise-m",
            "0.02",
            "--drop",
            "0.05",
            "--clock-offset-ms",
            "-5000",
            "--protocol",
            "1",
            "--start",
            "44,-2.5",
            "--seed",
            "7",
        ])
        .unwrap();
        let cfg = cli.args.config();
        assert_eq!(cfg.trolley, 3);
        assert_eq!(cfg.server, "http://127.0.0.1:8080");
        assert_eq!(cfg.start, Some([44.0, -2.5]));
        let d = cfg.driver;
        assert_eq!(d.protocol, Protocol::V1);
        assert_eq!(d.clock_offset_ms, -5_000);
        assert_eq!(
            (d.link.lag_ms, d.link.noise_m, d.link.drop_p),
            (150, 0.02, 0.05)
        );
        assert_eq!(d.body.limits, Limits::default());
        assert_eq!(d.seed, 7);
        assert!(
            !format!("{cfg:?}").contains("tw_x"),
            "the token stays out of logs"
        );
    }

    #[test]
    fn positions_parse_or_are_refused() {
        assert_eq!(parse_xy("1.5, 2"), Ok([1.5, 2.0]));
        for bad in ["", "1", "1,", "a,b", "1,2,3", "inf,0", "NaN,1"] {
            assert!(parse_xy(bad).is_err(), "{bad}");
        }
    }
}
