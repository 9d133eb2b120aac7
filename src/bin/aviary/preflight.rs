//! `aviary preflight`: the library's preflight checks over the real link, printed one line per
//! check (or as JSON); the exit code says whether anything failed.

use anyhow::Context;
use aviary::fleet::{FleetConfig, FleetError};
use aviary::preflight::{self, Options, Report, Status};
use aviary::world::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

/// `aviary preflight` options (the long help is on the subcommand in main.rs).
#[derive(clap::Args, Debug)]
#[command(group(clap::ArgGroup::new("which").required(true).args(["id", "all"])))]
pub struct Args {
    /// The fleet file (TOML), as given to `aviary uav` and `aviary coordinator`.
    #[arg(long, value_name = "FLEET.toml")]
    pub config: PathBuf,
    /// Check UAV N (its [[uav]].id): its link, parameters, position and its swarm port. Run it
    /// on that UAV's companion computer before its daemon starts (the port must be free).
    #[arg(long, value_name = "N")]
    pub id: Option<u8>,
    /// Check every UAV of the fleet file whose link this machine reaches (links, parameters,
    /// positions, and no system id on two links); the swarm ports are not listened to.
    #[arg(long)]
    pub all: bool,
    /// Print one JSON document ({"status", "uavs": [{"uav", "status", "checks": [{"name",
    /// "status", "detail", "fix"}]}]}) instead of text lines.
    #[arg(long)]
    pub json: bool,
    /// A scenario file whose buildings the vehicles must not stand in (besides the fleet file's).
    #[arg(long, value_name = "SCENARIO.toml")]
    pub scenario: Option<PathBuf>,
    /// Do not try OFFBOARD/GUIDED on a disarmed vehicle (the mode line then warns).
    #[arg(long)]
    pub no_mode_check: bool,
    /// With --id: do not listen on the swarm port.
    #[arg(long)]
    pub no_swarm: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let fleet = FleetConfig::load(&args.config)?;
    if let Some(id) = args.id {
        if fleet.uav(id).is_none() {
            return Err(FleetError::NoSuchUav {
                path: args.config.clone(),
                id,
            }
            .into());
        }
    }
    let mut opts = Options {
        swarm: !args.no_swarm,
        ..Options::default()
    };
    opts.gather.try_mode = !args.no_mode_check;
    if let Some(path) = &args.scenario {
        opts.scenario_buildings = Scenario::load(path)?.buildings;
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let reports: Vec<Report> = rt.block_on(async {
        match args.id {
            Some(id) => preflight::check_uav(&fleet, id, &opts)
                .await
                .map(|r| vec![r]),
            None => Ok(preflight::check_all(&fleet, &opts).await),
        }
    })?;
    let status = reports.iter().map(|r| r.status).max().unwrap_or(Status::Ok);
    if args.json {
        let doc = serde_json::json!({ "status": status, "uavs": reports });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        for r in &reports {
            for l in r.lines() {
                println!("{l}");
            }
        }
        let n = |s| reports.iter().filter(|r| r.status == s).count();
        println!(
            "preflight: {status} ({} UAVs: {} OK, {} WARN, {} FAIL)",
            reports.len(),
            n(Status::Ok),
            n(Status::Warn),
            n(Status::Fail)
        );
    }
    Ok(if status == Status::Fail {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
