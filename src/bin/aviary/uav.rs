//! `aviary uav`: the daemon on one UAV's companion computer, or (`--id 1-40`) one process
//! hosting the daemons of several simulated UAVs, each with its own sockets, state and tasks
//! (on a multicast or broadcast fleet they hear the group through the host's one tap).

use crate::BadInput;
use anyhow::Context;
use aviary::clock::ScaledClock;
use aviary::fleet::{FleetConfig, FleetError};
use aviary::swarm::fleet_udp::{self, FleetSwarmError, Member};
use aviary::swarm::GroupTap;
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
    /// This UAV's id (its [[uav]].id, = the MAVLink system id of the vehicle and of this
    /// daemon). For simulation, several (`1-40`, `1,3,7-9`): this process then hosts one daemon
    /// per id, each with its own autopilot link, swarm socket, state and tasks; `--tlog` and
    /// `--goals-csv` must then hold `{id}`.
    #[arg(long, value_name = "N|A-B,...", value_parser = parse_ids)]
    pub id: Ids,
    /// Simulated seconds per wall second, matching `sitl_mock --time-scale` (or PX4 lockstep
    /// speed-up): every period of the daemon is divided by K. 1 on real vehicles.
    #[arg(long, value_name = "K", default_value_t = 1.0)]
    pub time_scale: f64,
    /// Record every MAVLink frame of the autopilot link and the swarm link to this .tlog
    /// (8-byte big-endian microseconds before each frame; pymavlink's mavlogdump reads it).
    /// `{id}` in the path is replaced by the UAV's id. A host of several daemons on a
    /// multicast or broadcast fleet hears the group once and records it once, in the same
    /// path with `{id}` = `host-A-B` (its lowest and highest id): each daemon's own .tlog then
    /// holds its autopilot link, what it sends and what its own socket receives.
    #[arg(long, value_name = "PATH")]
    pub tlog: Option<String>,
    /// Write the formation target of every control step (the coordinator's goal carried on,
    /// or this daemon's own generator in the distributed modes) to this CSV once the mission
    /// clock runs: header `t,id,x,y,z,vx,vy,vz`, `t` the mission time (s), fleet ENU. `{id}` in
    /// the path is replaced by the UAV's id.
    #[arg(long, value_name = "PATH")]
    pub goals_csv: Option<String>,
    /// Write this daemon's mission clock against its autopilot's clock to this CSV
    /// (`t_autopilot_s,mission_s`, 10 rows per autopilot second): the clock it places the
    /// scenario's scripted obstacles on, so a check of the autopilot's ground truth places them
    /// where this daemon saw them. `{id}` in the path is replaced by the UAV's id.
    #[arg(long, value_name = "PATH")]
    pub mission_clock_csv: Option<String>,
    /// With several ids: the threads of the runtime they share (1 = all on one thread).
    #[arg(long, value_name = "T", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub host_threads: u16,
    /// With several ids on a multicast or broadcast fleet: give each daemon its own socket on
    /// the group (the kernel then delivers every datagram once per daemon, and each daemon
    /// checks every frame itself) instead of the host's one hearing of the group, its frames
    /// checked once and handed to all of them (once per host, as one companion computer would
    /// hear it). For comparison only.
    #[arg(long)]
    pub own_group_sockets: bool,
    #[command(flatten)]
    pub faults: crate::faults::SwarmFaultArgs,
    /// Test only: this daemon's clock reads this many seconds more than the others'
    /// (`aviary sitl --clock-skew-s`); with several ids, one value for all or one per id
    /// (comma-separated, in the order of `--id`).
    #[arg(long, hide = true, value_delimiter = ',', allow_hyphen_values = true, value_parser = crate::faults::clock_offset_s)]
    pub clock_offset_s: Vec<f64>,
}

/// The ids of `--id`, in the order given, without repeats.
#[derive(Debug, Clone, PartialEq)]
pub struct Ids(pub Vec<u8>);

/// `N`, `A-B` or a comma-separated list of those; ids 1..=255.
pub fn parse_ids(s: &str) -> Result<Ids, String> {
    let one = |t: &str| -> Result<u8, String> {
        match t.trim().parse::<u8>() {
            Ok(v) if v >= 1 => Ok(v),
            _ => Err(format!("{t:?}: expected a UAV id in 1..=255")),
        }
    };
    let mut ids: Vec<u8> = Vec::new();
    for part in s.split(',') {
        let range = match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (one(a)?, one(b)?);
                if a > b {
                    return Err(format!("{part:?}: the range runs backwards"));
                }
                a..=b
            }
            None => {
                let v = one(part)?;
                v..=v
            }
        };
        for id in range {
            if ids.contains(&id) {
                return Err(format!("{s:?}: UAV {id} is named twice"));
            }
            ids.push(id);
        }
    }
    Ok(Ids(ids))
}

/// `template` for UAV `id`: `{id}` replaced; with several ids a path without `{id}` would have
/// every daemon write the same file.
fn path_for(
    flag: &str,
    template: &Option<String>,
    id: u8,
    several: bool,
) -> Result<Option<PathBuf>, BadInput> {
    match template {
        None => Ok(None),
        Some(t) if several && !t.contains("{id}") => Err(BadInput(format!(
            "{flag} {t}: with several --id the path must hold {{id}} (one file per UAV)"
        ))),
        Some(t) => Ok(Some(PathBuf::from(t.replace("{id}", &id.to_string())))),
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(args.time_scale.is_finite() && args.time_scale > 0.0 && args.time_scale <= 1000.0) {
        return Err(BadInput(format!(
            "--time-scale {}: must be in (0, 1000]",
            args.time_scale
        ))
        .into());
    }
    let ids = args.id.0.clone();
    let several = ids.len() > 1;
    let offsets: Vec<f64> = match args.clock_offset_s.len() {
        0 => vec![0.0; ids.len()],
        1 => vec![args.clock_offset_s[0]; ids.len()],
        n if n == ids.len() => args.clock_offset_s.clone(),
        n => {
            return Err(BadInput(format!(
                "--clock-offset-s: {n} values for {} ids (give one, or one per id)",
                ids.len()
            ))
            .into())
        }
    };
    let fleet = FleetConfig::load(&args.config)?;
    for &id in &ids {
        if fleet.uav(id).is_none() {
            return Err(FleetError::NoSuchUav {
                path: args.config.clone(),
                id,
            }
            .into());
        }
    }
    let mut paths = Vec::with_capacity(ids.len());
    for &id in &ids {
        paths.push((
            path_for("--tlog", &args.tlog, id, several)?,
            path_for("--goals-csv", &args.goals_csv, id, several)?,
            path_for("--mission-clock-csv", &args.mission_clock_csv, id, several)?,
        ));
    }
    // One daemon keeps the two workers it always had. A host runs its daemons on one thread
    // (`--host-threads`): `aviary sitl` starts one host per core, and threads of one host
    // waking each other for every datagram cost more than they share.
    let workers = if several {
        usize::from(args.host_threads)
    } else {
        2
    };
    let rt = if workers <= 1 {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
    } else {
        tokio::runtime::Builder::new_multi_thread()
            .worker_threads(workers)
            .enable_all()
            .build()
    }
    .context("starting the tokio runtime")?;
    rt.block_on(async move {
        let cancel = CancellationToken::new();
        tokio::spawn(
            crate::signals::cancel_on_signal(cancel.clone())
                .context("installing the SIGINT/SIGTERM handlers")?,
        );
        let fleet = std::sync::Arc::new(fleet);
        // A host on a group hears it once, through one tap per interface of its daemons'
        // addresses, and hands every datagram to each of them.
        let share_group = several && fleet.group().is_some() && !args.own_group_sockets;
        let mut taps = std::collections::BTreeMap::<std::net::IpAddr, GroupTap>::new();
        let mut daemons = tokio::task::JoinSet::new();
        let mut writers = Vec::new();
        let mut tap_writers = Vec::new();
        let mut failed: Option<anyhow::Error> = None;
        for ((&id, (tlog_path, goals_csv, mission_clock_csv)), offset) in ids.iter().zip(paths).zip(offsets) {
            // Lines logged while setting daemon `id` up (its tlog writer's too) carry its id.
            let span = tracing::info_span!("daemon", uav = id);
            let setup = async {
                // States go to every other daemon and to the coordinator, or once to the group.
                let own = fleet.uav(id).expect("checked above").swarm_addr;
                if share_group && !taps.contains_key(&own.ip()) {
                    match fleet_udp::open_tap(&fleet, own, args.time_scale) {
                        Ok(Some(mut tap)) => {
                            // The group heard once, recorded once: `{id}` = host-A-B (its
                            // daemons' ids), the interface too when the host has several.
                            if let Some(t) = &args.tlog {
                                let lo = ids.iter().min().expect("one id at least");
                                let hi = ids.iter().max().expect("one id at least");
                                let mut name = format!("host-{lo}-{hi}");
                                if !taps.is_empty() {
                                    name.push_str(&format!("-{}", own.ip()));
                                }
                                let path = PathBuf::from(t.replace("{id}", &name));
                                // `{id}` may name a folder of its own (one per daemon).
                                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                                    std::fs::create_dir_all(dir).map_err(|e| {
                                        BadInput(format!("{}: cannot create: {e}", dir.display()))
                                    })?;
                                }
                                // Its writer's lines are the host's, not this daemon's.
                                let (sink, w) = tracing::info_span!(parent: None, "tap")
                                    .in_scope(|| aviary::tlog::open(&path))
                                    .map_err(|e| anyhow::Error::from(BadInput(format!("{e:#}"))))?;
                                tap.set_tlog(sink);
                                tap_writers.push((path, w));
                            }
                            taps.insert(own.ip(), tap);
                        }
                        Ok(None) => {}
                        Err(e) => {
                            return Err(BadInput(format!("{}: {e}", args.config.display())).into())
                        }
                    }
                }
                let tap = taps.get(&own.ip());
                let mut swarm = match fleet_udp::bind_hosted(&fleet, Member::Uav(id), tap).await {
                    Ok(s) => s,
                    // The fleet file's group does not work on this host: the file's fault (2).
                    Err(e @ FleetSwarmError::Group(_)) => {
                        return Err(BadInput(format!("{}: {e}", args.config.display())).into())
                    }
                    Err(e) => {
                        return Err(anyhow::Error::new(e)
                            .context(format!("uav {id}: setting up the swarm endpoint")))
                    }
                };
                let tlog = match &tlog_path {
                    Some(path) => Some(span.in_scope(|| aviary::tlog::open(path)).map_err(|e| {
                        anyhow::Error::from(BadInput(format!("uav {id}: {e:#}")))
                    })?),
                    None => None,
                };
                if let Some((sink, _)) = &tlog {
                    swarm.set_tlog(sink.clone());
                }
                if let Some(f) = args.faults.to_faults(args.time_scale) {
                    swarm.set_faults(f, id as u64);
                    tracing::warn!(uav = id, faults = ?f, "injecting swarm faults on receive (test run)");
                }
                anyhow::Ok((swarm, tlog.unzip()))
            };
            let (swarm, (sink, writer)) = match tracing::Instrument::instrument(setup, span.clone()).await {
                Ok(v) => v,
                Err(e) => {
                    // The daemons already started are stopped the one way (their vehicles
                    // left safe) before the host exits.
                    failed = Some(e);
                    break;
                }
            };
            writers.extend(writer.map(|w| (id, w)));
            let fleet = fleet.clone();
            let cancel = cancel.clone();
            daemons.spawn(async move {
                let r = aviary::uav::run::run_with(
                    &fleet,
                    id,
                    ScaledClock::with_offset(args.time_scale, offset),
                    swarm,
                    cancel,
                    aviary::uav::run::DaemonOptions {
                        tlog: sink,
                        goals_csv,
                        mission_clock_csv,
                        control_stall_s: None,
                    },
                )
                .await;
                (id, r)
            });
        }
        if failed.is_some() {
            cancel.cancel();
        } else if several {
            tracing::info!(
                daemons = ids.len(),
                workers,
                group_taps = taps.len(),
                "hosting daemons in one process"
            );
        }
        // The taps outlive the daemons (stopped after them), so no daemon sees its group
        // closed while it shuts down.
        let taps_cancel = CancellationToken::new();
        let mut taps_running = tokio::task::JoinSet::new();
        for (ip, tap) in std::mem::take(&mut taps) {
            let group = tap.group();
            let stop = taps_cancel.clone();
            taps_running.spawn(async move { (ip, group, tap.run(stop).await) });
        }
        // A daemon that cannot start takes the host down: the others are stopped the one way,
        // each leaving its vehicle safe, and the error names the UAV. So does a tap that
        // cannot read its group any more.
        loop {
            let (uav, error) = tokio::select! {
                joined = daemons.join_next() => match joined {
                    None => break,
                    Some(Ok((_, Ok(())))) => continue,
                    Some(Ok((id, Err(e)))) => {
                        (Some(id), anyhow::Error::new(e).context(format!("uav {id}: daemon")))
                    }
                    Some(Err(e)) => (None, anyhow::anyhow!("a daemon task panicked: {e}")),
                },
                Some(tap) = taps_running.join_next(), if !taps_running.is_empty() => match tap {
                    Ok((ip, group, Ok(_))) => (None, anyhow::anyhow!("the tap of {group} on {ip} ended")),
                    Ok((ip, group, Err(e))) => {
                        (None, anyhow::Error::new(e).context(format!("reading the swarm group {group} on {ip}")))
                    }
                    Err(e) => (None, anyhow::anyhow!("a group tap panicked: {e}")),
                },
            };
            tracing::error!(uav, error = %format!("{error:#}"), "daemon failed: stopping the others");
            cancel.cancel();
            failed.get_or_insert(error);
        }
        taps_cancel.cancel();
        while taps_running.join_next().await.is_some() {}
        // Every sink is gone with the tasks: the writers flush and end. A daemon's failure is
        // the error to report; a tlog's comes after it.
        for (id, w) in writers {
            let written = w
                .await
                .with_context(|| format!("uav {id}: tlog writer"))
                .and_then(|r| r.with_context(|| format!("uav {id}: writing the tlog")));
            if let Err(e) = written {
                tracing::error!(uav = id, error = %format!("{e:#}"), "tlog not complete");
                failed.get_or_insert(e);
            }
        }
        // The taps have ended, their sinks with them.
        for (path, w) in tap_writers {
            let written = w
                .await
                .with_context(|| format!("{}: tlog writer", path.display()))
                .and_then(|r| r.with_context(|| format!("{}: writing the tlog", path.display())));
            if let Err(e) = written {
                tracing::error!(error = %format!("{e:#}"), "tlog not complete");
                failed.get_or_insert(e);
            }
        }
        match failed {
            Some(e) => Err(e),
            None => Ok(ExitCode::SUCCESS),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_take_single_ranges_and_lists_in_order() {
        assert_eq!(parse_ids("7"), Ok(Ids(vec![7])));
        assert_eq!(parse_ids("1-4"), Ok(Ids(vec![1, 2, 3, 4])));
        assert_eq!(parse_ids("9,1-2, 5"), Ok(Ids(vec![9, 1, 2, 5])));
        assert_eq!(parse_ids("200-255").map(|i| i.0.len()), Ok(56));
    }

    #[test]
    fn bad_ids_say_what_is_wrong() {
        for (bad, says) in [
            ("0", "1..=255"),
            ("256", "1..=255"),
            ("x", "1..=255"),
            ("", "1..=255"),
            ("5-2", "backwards"),
            ("1-3,2", "twice"),
            ("1,,2", "1..=255"),
        ] {
            let e = parse_ids(bad).unwrap_err();
            assert!(e.contains(says), "{bad:?}: {e}");
        }
    }

    #[test]
    fn several_ids_need_a_path_per_uav() {
        let t = Some("out/uav-{id}.tlog".to_string());
        assert_eq!(
            path_for("--tlog", &t, 12, true).unwrap(),
            Some(PathBuf::from("out/uav-12.tlog"))
        );
        let plain = Some("out/uav.tlog".to_string());
        assert_eq!(
            path_for("--tlog", &plain, 3, false).unwrap(),
            Some(PathBuf::from("out/uav.tlog"))
        );
        let e = path_for("--goals-csv", &plain, 3, true).unwrap_err();
        assert!(
            e.0.contains("--goals-csv") && e.0.contains("{id}"),
            "{}",
            e.0
        );
        assert_eq!(path_for("--tlog", &None, 3, true).unwrap(), None);
    }
}
