//! The `tillway` binary: parse the command line and hand over to the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// tillway: the backend of a supermarket whose trolleys drive themselves to the till.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the server (the default). Settings come from the environment; see docs/configuration.md.
    Serve,
    /// Import products from a CSV file into the database (all rows or none), then exit.
    /// Run it while the server is stopped: a running server does not see the new rows.
    Import {
        /// The CSV file (`gtin,name,unit_price_minor,price_per_kg_minor,vat_rate_bp,min_age,active`).
        file: std::path::PathBuf,
    },
    /// Run planner scenarios offline and print one Result JSON per scenario.
    Simulate(tillway::simulate::SimulateArgs),
    /// Drive one trolley as a simulated physical device against a running server, printing its
    /// true pose and counters as one JSON line a second; Ctrl-C ends it.
    Device(tillway::device::args::DeviceArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.command.unwrap_or(Command::Serve) {
        Command::Serve => tillway::app::serve_from_env().map(|()| ExitCode::SUCCESS),
        Command::Import { file } => {
            tillway::app::import_from_env(&file).map(|()| ExitCode::SUCCESS)
        }
        Command::Simulate(args) => tillway::simulate::run(args),
        Command::Device(args) => tillway::device::run(args),
    };
    match outcome {
        Ok(code) => code,
        Err(e) => {
            eprintln!("tillway: {e:#}");
            ExitCode::FAILURE
        }
    }
}
