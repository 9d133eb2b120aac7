//! The `aviary` command: a thin CLI over the library. Exit codes: 0 success, 1 a run that failed
//! its checks or a runtime error, 2 bad input (a scenario or config file, a bad argument).

mod coordinator;
mod sim;
mod sitl;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Aviary: collision-free multi-UAV formation control for PX4 and ArduPilot fleets.
#[derive(Parser, Debug)]
#[command(name = "aviary", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Headless simulation of the whole controller (no sockets): trajectory.csv, summary.json, plots.
    Sim(sim::SimArgs),
    /// The formation coordinator: receives UAV states, sends each UAV its CVT goal.
    Coordinator(coordinator::Args),
    /// The whole stack on loopback: sitl_mock, the coordinator and one daemon per UAV as processes.
    Sitl(sitl::SitlArgs),
}

/// An error that is the user's input's fault: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match cli.command {
        Command::Sim(args) => sim::run(args),
        Command::Coordinator(args) => coordinator::run(args),
        Command::Sitl(args) => sitl::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("aviary: error: {e:#}");
            let bad_input = e
                .downcast_ref::<aviary::world::scenario::ScenarioError>()
                .is_some()
                || e.downcast_ref::<aviary::fleet::FleetError>().is_some()
                || e.downcast_ref::<BadInput>().is_some();
            ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}
