//! `aviary uav`: the daemon on one UAV's companion computer.

use crate::BadInput;
use anyhow::Context;
use aviary::clock::ScaledClock;
use aviary::fleet::{FleetConfig, FleetError};
use aviary::swarm::fleet_udp::{self, FleetSwarmError, Member};
use std::path::PathBuf;
use std::process::ExitCode;
use tokio_util::sync::CancellationToken;

/// `aviary uav` options (the long help is on the subcommand in main.rs).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The fleet file (TOML): origin, [[uav]] links and swarm addresses, rates, timeouts, gains,
    /// limits, buildings and obstacles.
    #[arg(long, value_name = "FLEET.toml")]
    pub config: PathBuf,
    /// This UAV's id (its [[uav]].id, = the MAVLink system id of the vehicle and of this daemon).
    #[arg(long, value_name = "N")]
    pub id: u8,
    /// Simulated seconds per wall second, matching `sitl_mock --time-scale` (or PX4 lockstep
    /// speed-up): every period of the daemon is divided by K. 1 on real vehicles.
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Record every MAVLink frame of the autopilot link and the swarm link to this .tlog
    /// (8-byte big-endian microseconds before each frame; pymavlink's mavlogdump reads it).
    #[arg(long, value_name = "PATH")]
    pub tlog: Option<PathBuf>,
    /// Write the formation target of every control step (the coordinator's goal carried on,
    /// or this daemon's own generator in the distributed modes) to this CSV once the mission
    /// clock runs: header `t,id,x,y,z,vx,vy,vz`, `t` the mission time (s), fleet ENU.
    #[arg(long, value_name = "PATH")]
    pub goals_csv: Option<PathBuf>,
    #[command(flatten)]
    pub faults: crate::faults::SwarmFaultArgs,
    /// Test only: this daemon's clock reads this many seconds more than the others'
    /// (`aviary sitl --clock-skew-s`).
    #[arg(long, hide = true, default_value_t = 0.0, allow_hyphen_values = true, value_parser = crate::faults::clock_offset_s)]
    pub clock_offset_s: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(args.time_scale.is_finite() && args.time_scale > 0.0 && args.time_scale <= 1000.0) {
        return Err(BadInput(format!(
            "--time-scale {}: must be in (0, 1000]",
            args.time_scale
        ))
        .into());
    }
    let fleet = FleetConfig::load(&args.config)?;
    let Some(uav) = fleet.uav(args.id).cloned() else {
        return Err(FleetError::NoSuchUav {
            path: args.config.clone(),
            id: args.id,
        }
        .into());
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(async move {
        // States go to every other daemon and to the coordinator, or once to the group.
        let mut swarm = match fleet_udp::bind(&fleet, Member::Uav(uav.id)).await {
            Ok(s) => s,
            // The fleet file's group does not work on this host: the file's fault (exit 2).
            Err(e @ FleetSwarmError::Group(_)) => {
                return Err(BadInput(format!("{}: {e}", args.config.display())).into())
            }
            Err(e) => return Err(e).context("setting up the swarm endpoint"),
        };
        let tlog = match &args.tlog {
            Some(path) => Some(aviary::tlog::open(path).map_err(|e| BadInput(format!("{e:#}")))?),
            None => None,
        };
        if let Some((sink, _)) = &tlog {
            swarm.set_tlog(sink.clone());
        }
        if let Some(f) = args.faults.to_faults(args.time_scale) {
            swarm.set_faults(f, uav.id as u64);
            tracing::warn!(faults = ?f, "injecting swarm faults on receive (test run)");
        }
        let cancel = CancellationToken::new();
        let on_signal = cancel.clone();
        tokio::spawn(async move {
            wait_for_signal().await;
            tracing::info!("signal received: shutting down");
            on_signal.cancel();
        });
        let (sink, writer) = tlog.unzip();
        aviary::uav::run::run_with(
            &fleet,
            uav.id,
            ScaledClock::with_offset(args.time_scale, args.clock_offset_s),
            swarm,
            cancel,
            aviary::uav::run::DaemonOptions {
                tlog: sink,
                goals_csv: args.goals_csv.clone(),
                control_stall_s: None,
            },
        )
        .await
        .context("uav daemon")?;
        // Every sink is gone with the tasks: the writer flushes and ends.
        if let Some(w) = writer {
            w.await
                .context("tlog writer")?
                .context("writing the tlog")?;
        }
        Ok(ExitCode::SUCCESS)
    })
}

async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
