//! `aviary coordinator`: the formation coordinator on the fleet's swarm network.

use crate::BadInput;
use anyhow::Context;
use aviary::coordinator::run::{run as run_coordinator, RunError, RunOptions};
use aviary::fleet::FleetConfig;
use std::path::PathBuf;
use std::process::ExitCode;
use tokio_util::sync::CancellationToken;

/// Receives every UAV's state on `swarm.coordinator_addr`, deploys the formation (probabilistic
/// Lloyd CVT of the moving barrier, redeployed when UAVs join or are lost) and sends each UAV its
/// goal at `rates.goal_hz`. With a `[gcs]` section in the fleet file it is also a ground
/// station's mission endpoint on `gcs.link` (MAVLink mission protocol, MISSION_START,
/// DO_PAUSE_CONTINUE, the swarm's telemetry relayed), keeping the mission in
/// `gcs.mission_file`. Stops cleanly on SIGINT/SIGTERM.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Fleet file (TOML): swarm addresses, UAVs, barrier, rates, timeouts, signing key.
    #[arg(long, value_name = "FLEET.toml")]
    pub config: PathBuf,
    /// Time scale K: run K times faster than real time (simulated seconds = K x wall seconds).
    /// Must match `sitl_mock --time-scale` and the daemons'.
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Write every goal sent to this CSV (header `t,id,x,y,z,vx,vy,vz`; `t` in scaled seconds
    /// since the barrier started; fleet ENU metres and m/s).
    #[arg(long, value_name = "PATH")]
    pub goals_csv: Option<PathBuf>,
    /// Seed of Lloyd's random sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Record every swarm frame sent and received to this .tlog (8-byte big-endian microseconds
    /// before each frame; pymavlink's mavlogdump reads it).
    #[arg(long, value_name = "PATH")]
    pub tlog: Option<PathBuf>,
    #[command(flatten)]
    pub faults: crate::faults::SwarmFaultArgs,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(args.time_scale.is_finite() && args.time_scale > 0.0) {
        return Err(BadInput(format!(
            "--time-scale: must be finite and > 0, got {}",
            args.time_scale
        ))
        .into());
    }
    let cfg = FleetConfig::load(&args.config)?;
    let config_path = args.config.clone();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let (sink, writer) = match &args.tlog {
            Some(path) => {
                let (s, w) = aviary::tlog::open(path).map_err(|e| BadInput(format!("{e:#}")))?;
                (Some(s), Some(w))
            }
            None => (None, None),
        };
        let root = CancellationToken::new();
        let signals = tokio::spawn(crate::signals::cancel_on_signal(root.clone())?);
        let opts = RunOptions {
            time_scale: args.time_scale,
            goals_csv: args.goals_csv,
            seed: args.seed,
            on_bound: None,
            tlog: sink,
            swarm_faults: args.faults.to_faults(args.time_scale),
        };
        let r = run_coordinator(cfg, opts, root).await;
        signals.abort();
        if let Some(w) = writer {
            w.await
                .context("tlog writer")?
                .context("writing the tlog")?;
        }
        match r {
            Ok(_) => Ok(ExitCode::SUCCESS),
            Err(e @ RunError::GoalsCsv { .. }) | Err(e @ RunError::TimeScale(_)) => {
                Err(BadInput(e.to_string()).into())
            }
            // The fleet file's group does not work on this host: the file's fault (exit 2).
            Err(e @ RunError::Group(_)) => {
                Err(BadInput(format!("{}: {e}", config_path.display())).into())
            }
            // A saved mission that does not load, or a GCS link that cannot be bound: the
            // fleet file's (or the mission file's) fault.
            Err(e @ (RunError::Mission(_) | RunError::Gcs(_))) => {
                Err(BadInput(format!("{}: {e}", config_path.display())).into())
            }
            Err(e) => Err(e.into()),
        }
    })
}
