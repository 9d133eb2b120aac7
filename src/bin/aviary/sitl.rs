//! `aviary sitl`: the whole stack on loopback — sitl_mock, the coordinator and the daemons as
//! separate processes over real UDP (one `aviary uav` per UAV, or past 16 UAVs a few hosting
//! many each, see `aviary::sitl::hosts`) — then the simulator's checks and plots on the mock's
//! ground truth. Every child is stopped on success, failure and Ctrl-C alike.

use anyhow::{bail, Context};
use aviary::cvt::distributed::FormationMode;
use aviary::fleet::TransportKind;
use aviary::sim::output::write_flight;
use aviary::sim::Trajectory;
use aviary::sitl::ports::PortProbes;
use aviary::sitl::{derive_fleet, set_loopback_transport, spawn_file, summarize_sitl, SitlAddrs};
use aviary::world::scenario::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{ExitCode, Stdio};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio_util::sync::CancellationToken;

#[derive(clap::Args, Debug)]
pub struct SitlArgs {
    /// Scenario file (TOML), e.g. config/case1.toml.
    pub scenario: PathBuf,
    /// Output folder: trajectory.csv, summary.json, plots, fleet.toml, goals.csv, logs/, tlogs/,
    /// mission_clock/ (each daemon's mission clock on its autopilot's, which the checks place
    /// the scripted obstacles on).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Run simulated time this many times faster than the wall clock (sitl_mock, coordinator and
    /// daemons all follow it).
    #[arg(long, default_value_t = 1.0)]
    pub time_scale: f64,
    /// Which autopilot sitl_mock imitates: px4 or ardupilot.
    #[arg(long, default_value = "px4", value_parser = ["px4", "ardupilot"])]
    pub autopilot: String,
    /// Seed of the start positions (default: the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Extra simulated seconds after the scenario's duration for take-off and hand-over.
    #[arg(long, default_value_t = 10.0)]
    pub startup_s: f64,
    /// Skip the plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Fly an unsigned fleet. Default: a fresh MAVLink 2 signing key for every run, written into
    /// DIR/fleet.toml (`signing_key_hex`, `sign_autopilot_links = true`) and given to sitl_mock,
    /// so every swarm and autopilot frame is signed and unsigned or forged ones are dropped.
    #[arg(long)]
    pub unsigned: bool,
    /// How swarm traffic travels (the fleet file's `swarm.transport`): `unicast` (one datagram
    /// per peer), `multicast` (once to a group on loopback, 239.255.77.1 on a free port) or
    /// `broadcast` (once to 127.255.255.255 on a free port). Written into DIR/fleet.toml.
    #[arg(long, default_value = "unicast", value_parser = ["unicast", "multicast", "broadcast"])]
    pub swarm_transport: String,
    /// The daemons' control floor, Hz, [10, 1000] (the fleet file's `rates.control_hz`). Each
    /// daemon also steps on every position fix, so a slower loop needs `--telemetry-hz` too.
    #[arg(long, value_name = "HZ", default_value_t = aviary::fleet::config::Rates::default().control_hz)]
    pub control_hz: f64,
    /// Position telemetry each daemon asks of its autopilot, Hz, [1, 1000] (the fleet file's
    /// `rates.telemetry_hz`).
    #[arg(long, value_name = "HZ", default_value_t = aviary::fleet::config::Rates::default().telemetry_hz)]
    pub telemetry_hz: f64,
    /// Fault: added one-way latency on every autopilot link, each direction, ms of simulated
    /// time (sitl_mock's --latency-ms).
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::non_negative_ms)]
    pub autopilot_latency_ms: f64,
    /// Fault: probability of losing each autopilot-link datagram, each direction, 0..1
    /// (sitl_mock's --drop-rate).
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::probability)]
    pub autopilot_drop: f64,
    /// Fault: added latency on every swarm datagram (states, goals, heartbeats), ms of
    /// simulated time, applied once at its receiver.
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::non_negative_ms)]
    pub swarm_latency_ms: f64,
    /// Fault: extra swarm latency drawn uniformly in [0, this] per datagram (reorders), ms.
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::non_negative_ms)]
    pub swarm_jitter_ms: f64,
    /// Fault: probability of losing each swarm datagram, 0..1.
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::probability)]
    pub swarm_drop: f64,
    /// Fault: each daemon's clock is offset by a value drawn in [-S, S] s (seeded).
    #[arg(long, default_value_t = 0.0, value_parser = crate::faults::clock_offset_s)]
    pub clock_skew_s: f64,
    /// Fly without a coordinator process: the fleet file says `formation.mode =
    /// "distributed"` and the daemons compute the formation themselves. goals.csv is then
    /// the daemons' flown goals (daemon_goals.csv).
    #[arg(long, conflicts_with = "kill_coordinator_at")]
    pub no_coordinator: bool,
    /// SIGKILL the coordinator once its goals reach this mission time, s (> 0): the daemons
    /// fly on under `formation.mode = "fallback"`. summary.json records when, and the largest
    /// jump of any UAV's flown goal around the hand-over.
    #[arg(long, value_name = "S", value_parser = positive_s)]
    pub kill_coordinator_at: Option<f64>,
    /// With `--kill-coordinator-at`: start the coordinator again this many simulated s after
    /// the kill (a fresh process on the same fleet file and mission file: it resumes the
    /// mission from the daemons' clock). Its log is logs/coordinator-2.log.
    #[arg(long, value_name = "S", value_parser = positive_s, requires = "kill_coordinator_at")]
    pub restart_coordinator_after: Option<f64>,
    /// Give the coordinator a ground-station link (the fleet file's `[gcs] link`), e.g.
    /// `udpin:127.0.0.1:14550` for `mavproxy.py --master=udpout:127.0.0.1:14550
    /// --target-system=250`: the station uploads a mission (kept in DIR/mission.waypoints) and
    /// starts it with MISSION_START; the barrier waits for it, and the scenario's duration
    /// counts from the mission's start. The link takes unsigned frames (a station cannot know
    /// the run's fresh key); it listens on loopback only if HOST is 127.0.0.1.
    #[arg(long, value_name = "LINK")]
    pub gcs: Option<String>,
    /// With `--gcs`: how long to wait for the mission to start, simulated s; past it the run
    /// fails.
    #[arg(long, default_value_t = 300.0, value_parser = positive_s)]
    pub gcs_wait_s: f64,
    /// How many `aviary uav` processes host the daemons: `auto` (one per UAV up to 16 UAVs;
    /// beyond, one per core, each hosting its share: a process per daemon costs a runtime
    /// and threads, and past a few dozen the machine spends its time switching between them)
    /// or a number P >= 1 (more than N is N). Every daemon has its own sockets, state and tasks either way;
    /// logs/uav-N.log holds daemon N's lines (a host's whole log is logs/uavs-A-B.log).
    #[arg(long, default_value = "auto", value_name = "auto|P", value_parser = uav_processes)]
    pub uav_processes: UavProcesses,
}

/// The scheduling priority (nice) of the daemons' processes: below the mock's and the
/// coordinator's. On 2 cores with 32 UAVs it cut the mock's late physics ticks from 874 to 366
/// and the daemons' late steps from 2.2 % to 0.8 % (scripts/bench_fleet.sh).
const DAEMON_NICE: i32 = 5;

impl SitlArgs {
    /// The fleet file's `[rates]`: the defaults with the daemons' loop as asked.
    fn rates(&self) -> aviary::fleet::config::Rates {
        aviary::fleet::config::Rates {
            control_hz: self.control_hz,
            telemetry_hz: self.telemetry_hz,
            ..Default::default()
        }
    }
}

/// `--uav-processes`: None for `auto`.
#[derive(Debug, Clone, Copy)]
pub struct UavProcesses(Option<usize>);

fn uav_processes(v: &str) -> Result<UavProcesses, String> {
    match v {
        "auto" => Ok(UavProcesses(None)),
        _ => match v.parse::<usize>() {
            Ok(p) if p >= 1 => Ok(UavProcesses(Some(p))),
            _ => Err(format!("{v}: expected auto or a number of processes >= 1")),
        },
    }
}

/// The route of the mission a ground station uploaded (`--gcs`): DIR/mission.waypoints as the
/// fleet file DIR/fleet.toml flies it.
fn uploaded_route(out: &Path) -> anyhow::Result<aviary::cvt::route::Route> {
    let fleet = aviary::fleet::FleetConfig::load(&out.join("fleet.toml"))?;
    let file = out.join("mission.waypoints");
    let items = aviary::mission::store::load(&file)?
        .with_context(|| format!("--gcs: no mission was uploaded ({})", file.display()))?;
    let plan =
        aviary::mission::Plan::from_items(&items, &aviary::mission::PlanRules::for_fleet(&fleet))
            .with_context(|| format!("{}", file.display()))?;
    Ok(plan.route)
}

fn positive_s(v: &str) -> Result<f64, String> {
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("{v}: must be a number of seconds > 0")),
    }
}

/// Children, stopped in reverse order of start; dropped children are killed (kill_on_drop).
struct Stack {
    children: Vec<(String, Child)>,
    /// Each child's log, by name.
    logs: Vec<(String, PathBuf)>,
}

impl Stack {
    /// SIGKILL to the child `name` (no shutdown of its own), reaped and removed from the
    /// children, so the stack does not count it as exited early.
    async fn kill(&mut self, name: &str) -> anyhow::Result<()> {
        let i = self
            .children
            .iter()
            .position(|(n, _)| n == name)
            .with_context(|| format!("no {name} to kill"))?;
        let (_, mut c) = self.children.remove(i);
        c.kill().await.with_context(|| format!("killing {name}"))?;
        Ok(())
    }

    fn spawn(&mut self, name: &str, mut cmd: Command, log: &Path) -> anyhow::Result<()> {
        let file =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        cmd.stderr(Stdio::from(file))
            .stdin(Stdio::null())
            .kill_on_drop(true);
        // The log files say what happened (mode changes, failsafes, counters), not only warnings.
        if std::env::var_os("RUST_LOG").is_none() {
            cmd.env("RUST_LOG", "info");
        }
        // If aviary itself dies, the kernel tells the child too: nothing is left behind.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        let child = cmd.spawn().with_context(|| format!("starting {name}"))?;
        self.children.push((name.to_string(), child));
        self.logs.push((name.to_string(), log.to_path_buf()));
        Ok(())
    }

    /// The first child that has exited, if any, with its log.
    fn exited(&mut self) -> Option<(String, std::process::ExitStatus, PathBuf)> {
        let (name, status) = self
            .children
            .iter_mut()
            .find_map(|(n, c)| c.try_wait().ok().flatten().map(|s| (n.clone(), s)))?;
        let log = self
            .logs
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, p)| p.clone())
            .unwrap_or_default();
        Some((name, status, log))
    }

    /// SIGTERM to the daemons and the coordinator first, and wait: the daemons leave their
    /// vehicles holding, which needs the mock to answer. Then the mock. Whatever does not stop
    /// within 10 s of its SIGTERM is killed.
    async fn stop(&mut self) {
        let mock_first = self.children.first().is_some_and(|(n, _)| n == "sitl_mock");
        let split = usize::from(mock_first);
        let (mock, rest) = self.children.split_at_mut(split);
        Self::stop_group(rest).await;
        Self::stop_group(mock).await;
        self.children.clear();
    }

    async fn stop_group(group: &mut [(String, Child)]) {
        for (_, c) in group.iter().rev() {
            if let Some(pid) = c.id() {
                unsafe {
                    libc::kill(pid as i32, libc::SIGTERM);
                }
            }
        }
        for (name, c) in group.iter_mut().rev() {
            match tokio::time::timeout(Duration::from_secs(10), c.wait()).await {
                Ok(Ok(status)) => tracing::info!(%name, ?status, "stopped"),
                _ => {
                    tracing::warn!(%name, "did not stop on SIGTERM; killing");
                    let _ = c.kill().await;
                }
            }
        }
    }
}

/// The last lines of a child's log, for an error that says why it stopped.
/// The formation mode the run's fleet file flew, for summary.json.
fn fleet_mode(path: &Path) -> String {
    aviary::fleet::FleetConfig::load(path)
        .map(|f| f.formation_mode().as_str().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

fn log_tail(path: &Path, lines: usize) -> String {
    match std::fs::read_to_string(path) {
        Ok(text) => {
            let all: Vec<&str> = text.lines().collect();
            all[all.len().saturating_sub(lines)..].join("\n")
        }
        Err(e) => format!("({} unreadable: {e})", path.display()),
    }
}

/// `--swarm-transport`'s value (clap allows only these three).
fn transport_kind(v: &str) -> TransportKind {
    match v {
        "multicast" => TransportKind::Multicast,
        "broadcast" => TransportKind::Broadcast,
        _ => TransportKind::Unicast,
    }
}

fn sibling(name: &str, env: &str) -> anyhow::Result<PathBuf> {
    if let Ok(p) = std::env::var(env) {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().context("locating the aviary binary")?;
    let p = exe.with_file_name(name);
    if !p.is_file() {
        bail!(
            "{} not found next to {} (build the workspace, or set {env})",
            name,
            exe.display()
        );
    }
    Ok(p)
}

pub fn run(args: SitlArgs) -> anyhow::Result<ExitCode> {
    if !(args.time_scale.is_finite() && args.time_scale > 0.0 && args.time_scale <= 100.0) {
        return Err(crate::BadInput("--time-scale must be in (0, 100]".into()).into());
    }
    if let Some(link) = &args.gcs {
        // The fleet file's rule for `[gcs] link`, checked before anything starts.
        use aviary::link::LinkAddress;
        match LinkAddress::parse(link) {
            Ok(LinkAddress::UdpIn { .. } | LinkAddress::UdpOut { .. }) => {}
            Ok(_) => {
                return Err(crate::BadInput(format!(
                "--gcs {link}: must be udpin:HOST:PORT or udpout:HOST:PORT (the GCS link is UDP)"
            ))
                .into())
            }
            Err(e) => return Err(crate::BadInput(format!("--gcs: {e}")).into()),
        }
    }
    // The rates go into the fleet file with the default timeouts: checked as its validation
    // will, before anything starts.
    if let Err((key, msg)) = args
        .rates()
        .check(&aviary::fleet::config::Timeouts::default())
    {
        return Err(crate::BadInput(format!(
            "--control-hz {} --telemetry-hz {}: {key}: {msg}",
            args.control_hz, args.telemetry_hz
        ))
        .into());
    }
    let scn = Scenario::load(&args.scenario)?;
    if scn.n_uavs() > 249 {
        return Err(crate::BadInput(format!(
            "{}: swarm.n_uavs: {} UAVs do not fit one MAVLink network (254 system ids, 250 is the \
             coordinator); split the fleet into several networks",
            args.scenario.display(),
            scn.n_uavs()
        ))
        .into());
    }
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(fly(args, scn))
}

async fn fly(args: SitlArgs, mut scn: Scenario) -> anyhow::Result<ExitCode> {
    let out = &args.out;
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    // Every link is recorded: each daemon's autopilot and swarm links, the coordinator's swarm.
    let tlogs = out.join("tlogs");
    std::fs::create_dir_all(&tlogs).with_context(|| format!("creating {}", tlogs.display()))?;
    // A host's group recording of an earlier run into the same folder (other hosts, or none)
    // would be merged into this one's by the flight replayer: gone before the run.
    for entry in
        std::fs::read_dir(&tlogs).with_context(|| format!("reading {}", tlogs.display()))?
    {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with("uav-host-") && name.ends_with(".tlog") {
            std::fs::remove_file(&path)
                .with_context(|| format!("removing the stale {}", path.display()))?;
        }
    }
    let seed = args.seed.unwrap_or(scn.file.seed);
    let n = scn.n_uavs();
    let k = args.time_scale;
    let started = std::time::Instant::now();

    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let start = aviary::sim::run::start_positions(&scn, &mut rng)?;
    let spawn = out.join("spawn.csv");
    std::fs::write(&spawn, spawn_file(&start))
        .with_context(|| format!("writing {}", spawn.display()))?;
    let truth = out.join("truth.csv");
    let _ = std::fs::remove_file(&truth);

    // Secure by default: a fresh key per run (the thread RNG is a CSPRNG seeded by the OS).
    let key_hex: Option<String> = (!args.unsigned).then(|| {
        let key: [u8; 32] = rand::random();
        key.iter().map(|b| format!("{b:02x}")).collect()
    });
    let mut stack = Stack {
        children: Vec::new(),
        logs: Vec::new(),
    };
    let goals_path = out.join("goals.csv");
    let _ = std::fs::remove_file(&goals_path);
    let daemon_goals = out.join("daemon_goals");
    // Each daemon's mission clock on its autopilot's: where it placed the scripted obstacles.
    let daemon_clocks = out.join("mission_clock");
    let mut killed_at: Option<f64> = None;
    // The processes hosting the daemons, each a contiguous range of ids.
    let cores = std::thread::available_parallelism().map_or(2, |c| c.get());
    let hosts = aviary::sitl::hosts::groups(
        n,
        args.uav_processes
            .0
            .unwrap_or_else(|| aviary::sitl::hosts::auto_processes(n, cores)),
    );
    // SIGINT/SIGTERM from here on, wherever the run is (starting the stack, flying, between
    // two ticks): the flight below ends, the stack is stopped as always, the run fails.
    let root = CancellationToken::new();
    let signals = tokio::spawn(
        crate::signals::cancel_on_signal(root.clone())
            .context("installing the SIGINT/SIGTERM handlers")?,
    );
    let flight = async {
        // 1. The mock autopilots, on ephemeral ports; they print `vehicle I udp ADDR` then `ready`.
        let mut cmd = Command::new(sibling("sitl_mock", "SITL_MOCK_BIN")?);
        cmd.args([
            "--vehicles",
            &n.to_string(),
            "--autopilot",
            &args.autopilot,
            "--base-port",
            "0",
        ])
        .args([
            "--spawn-file",
            spawn.to_str().unwrap(),
            "--truth-csv",
            truth.to_str().unwrap(),
        ])
        .args(["--time-scale", &k.to_string(), "--seed", &seed.to_string()])
        .args(["--truth-period", &scn.file.dt_s.to_string()])
        .args(["--latency-ms", &args.autopilot_latency_ms.to_string()])
        .args(["--drop-rate", &args.autopilot_drop.to_string()])
        .stdout(Stdio::piped());
        if let Some(k) = &key_hex {
            cmd.args(["--signing-key", k]);
        }
        // The failsafe and limit parameters the README has users set on their vehicles
        // (`aviary preflight` judges them), set as a SITL parameter file would.
        let kind = if args.autopilot == "ardupilot" {
            aviary::link::driver::Autopilot::ArduPilot
        } else {
            aviary::link::driver::Autopilot::Px4
        };
        let timeouts = aviary::fleet::config::Timeouts::default();
        for (name, value) in
            aviary::preflight::recommended_params_for(kind, &scn.file.limits, &timeouts)
        {
            cmd.arg(format!("--param={name}={value}"));
        }
        stack.spawn("sitl_mock", cmd, &logs.join("sitl_mock.log"))?;
        let stdout = stack.children[0]
            .1
            .stdout
            .take()
            .context("sitl_mock stdout")?;
        let mut lines = BufReader::new(stdout).lines();
        let mut autopilots = vec![None; n];
        let wait_ready = async {
            while let Some(line) = lines.next_line().await? {
                let f: Vec<&str> = line.split_whitespace().collect();
                match f.as_slice() {
                    ["vehicle", id, "udp", addr] => {
                        let id: usize = id.parse()?;
                        autopilots[id - 1] = Some(addr.parse::<SocketAddr>()?);
                    }
                    ["ready"] => return anyhow::Ok(()),
                    _ => {}
                }
            }
            bail!(
                "sitl_mock exited before it was ready (see {})",
                logs.join("sitl_mock.log").display()
            )
        };
        tokio::time::timeout(Duration::from_secs(30), wait_ready)
            .await
            .context("sitl_mock did not get ready in 30 s")??;
        let autopilots: Vec<SocketAddr> = autopilots
            .into_iter()
            .enumerate()
            .map(|(i, a)| a.with_context(|| format!("no address for vehicle {}", i + 1)))
            .collect::<Result<_, _>>()?;

        // 2. The fleet file, kept for the user.
        let mut probes = PortProbes::bind(n + 2).context("finding free UDP ports")?;
        let mut free = probes.addrs();
        let group_probe = free.pop().expect("n + 2 ports");
        let group_port = group_probe.port();
        let coordinator = free.pop().expect("n + 2 ports");
        let addrs = SitlAddrs {
            autopilots,
            coordinator,
            daemons: free,
        };
        let mut fleet = derive_fleet(&scn, &addrs, key_hex.clone());
        fleet.rates = args.rates();
        // Without a coordinator the daemons fly distributed; with one, the scenario's
        // centralised formation (when it says so) or the fleet default, the fallback.
        fleet.formation.mode = Some(if args.no_coordinator {
            FormationMode::Distributed
        } else if scn.file.formation.mode == Some(FormationMode::Centralised) {
            FormationMode::Centralised
        } else {
            FormationMode::Fallback
        });
        set_loopback_transport(
            &mut fleet,
            transport_kind(&args.swarm_transport),
            group_port,
        );
        if let Some(link) = &args.gcs {
            fleet.gcs = Some(aviary::fleet::GcsSection {
                link: link.clone(),
                mission_file: std::path::absolute(out.join("mission.waypoints"))?,
                seq0_is_home: true,
                accept_unsigned: true,
                wait_for_mission_start: true,
            });
        }
        let fleet_path = out.join("fleet.toml");
        std::fs::write(&fleet_path, fleet.to_toml())
            .with_context(|| format!("writing {}", fleet_path.display()))?;

        // 3. Coordinator and daemons (with the swarm faults and clock offsets asked for).
        let me = std::env::current_exe()?;
        let swarm_fault_args: Vec<String> = [
            ("--swarm-latency-ms", args.swarm_latency_ms),
            ("--swarm-jitter-ms", args.swarm_jitter_ms),
            ("--swarm-drop", args.swarm_drop),
        ]
        .iter()
        .filter(|(_, v)| *v > 0.0)
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
        let mut skew_rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5EED);
        let clock_offsets: Vec<f64> = (0..n)
            .map(|_| {
                if args.clock_skew_s > 0.0 {
                    rand::Rng::random_range(&mut skew_rng, -args.clock_skew_s..=args.clock_skew_s)
                } else {
                    0.0
                }
            })
            .collect();
        let coordinator_cmd = |run: &str| {
            let mut cmd = Command::new(&me);
            cmd.args([
                "coordinator",
                "--config",
                fleet_path.to_str().unwrap(),
                "--time-scale",
                &k.to_string(),
            ])
            .args(["--goals-csv", out.join("goals.csv").to_str().unwrap()])
            .args([
                "--tlog",
                tlogs
                    .join(format!("coordinator{run}.tlog"))
                    .to_str()
                    .unwrap(),
            ])
            .args(&swarm_fault_args)
            .stdout(Stdio::null());
            cmd
        };
        let cmd = coordinator_cmd("");
        probes.release(group_probe);
        probes.release(addrs.coordinator);
        if !args.no_coordinator {
            stack.spawn("coordinator", cmd, &logs.join("coordinator.log"))?;
        }
        for dir in [&daemon_goals, &daemon_clocks] {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        for group in &hosts {
            let (a, b) = (*group.start() as usize, *group.end() as usize);
            let several = a != b;
            let mut cmd = Command::new(&me);
            let ids = if several {
                format!("{a}-{b}")
            } else {
                a.to_string()
            };
            let offsets: Vec<String> = clock_offsets[a - 1..b]
                .iter()
                .map(|o| o.to_string())
                .collect();
            let file = |dir: &Path, name: &str| {
                dir.join(if several {
                    name.replace("N", "{id}")
                } else {
                    name.replace("N", &ids)
                })
                .to_str()
                .unwrap()
                .to_string()
            };
            cmd.args([
                "uav",
                "--config",
                fleet_path.to_str().unwrap(),
                "--id",
                &ids,
            ])
            .args(["--time-scale", &k.to_string()])
            .args(["--tlog", &file(&tlogs, "uav-N.tlog")])
            .args(&swarm_fault_args)
            .arg(format!("--clock-offset-s={}", offsets.join(",")))
            .args(["--goals-csv", &file(&daemon_goals, "uav-N.csv")])
            .args(["--mission-clock-csv", &file(&daemon_clocks, "uav-N.csv")])
            .stdout(Stdio::null());
            // The mock stands in for the vehicles' own processors: when the machine is short,
            // the daemons wait, not the physics and the telemetry (a lower priority is always
            // allowed; a failure leaves the priority as it was).
            unsafe {
                cmd.pre_exec(|| {
                    libc::setpriority(libc::PRIO_PROCESS, 0, DAEMON_NICE);
                    Ok(())
                });
            }
            for id in a..=b {
                probes.release(addrs.daemons[id - 1]);
            }
            let (name, log) = if several {
                (format!("uavs {ids}"), format!("uavs-{ids}.log"))
            } else {
                (format!("uav {ids}"), format!("uav-{ids}.log"))
            };
            stack.spawn(&name, cmd, &logs.join(log))?;
        }
        // 4. Fly: the scenario's duration plus the take-off allowance, in simulated time.
        let sim_s = scn.file.duration_s + args.startup_s;
        let wall = Duration::from_secs_f64(sim_s / k);
        let pb = ProgressBar::new(sim_s.round() as u64);
        pb.set_style(
            ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} s ({eta})")
                .expect("template")
                .progress_chars("=> "),
        );
        pb.set_message(format!("{} sitl x{k}", scn.name()));
        if hosts.len() < n {
            pb.println(format!("{n} daemons hosted in {} processes", hosts.len()));
        }
        let t0 = tokio::time::Instant::now();
        // With a ground station the flight lasts the scenario's duration from the mission's
        // start (its first goal row), once that comes.
        let mut wall = if args.gcs.is_some() {
            Duration::from_secs_f64((args.startup_s + args.gcs_wait_s) / k)
        } else {
            wall
        };
        let mut mission_started = args.gcs.is_none();
        let mut killed_wall: Option<Duration> = None;
        let mut restarted = false;
        // With --gcs: when the mission started, simulated s since the stack's start.
        let mut started_at_s: Option<f64> = None;
        let mut tick = tokio::time::interval(Duration::from_millis(200));
        loop {
            tokio::select! {
                _ = root.cancelled() => { pb.finish_and_clear(); bail!("interrupted"); }
                _ = tick.tick() => {}
            }
            let el = t0.elapsed();
            pb.set_position((el.as_secs_f64() * k) as u64);
            if let Some((name, status, log)) = stack.exited() {
                pb.finish_and_clear();
                bail!(
                    "{name} exited early ({status}); the end of {}:\n{}",
                    log.display(),
                    log_tail(&log, 20)
                );
            }
            if let (Some(at), None) = (args.kill_coordinator_at, killed_at) {
                // The coordinator flushes its goals every second: its mission time is the
                // last row's (so the kill comes at most a second late; the time is recorded).
                let t = std::fs::read_to_string(&goals_path)
                    .ok()
                    .and_then(|c| aviary::sitl::last_goal_time_s(&c));
                if let Some(t) = t.filter(|t| *t >= at) {
                    stack.kill("coordinator").await?;
                    tracing::warn!(mission_s = t, "coordinator killed (SIGKILL)");
                    pb.println(format!("coordinator killed at mission time {t:.1} s"));
                    killed_at = Some(t);
                    killed_wall = Some(el);
                }
            }
            if let (Some(after), Some(w), false) =
                (args.restart_coordinator_after, killed_wall, restarted)
            {
                if el >= w + Duration::from_secs_f64(after / k) {
                    stack.spawn(
                        "coordinator",
                        coordinator_cmd("-2"),
                        &logs.join("coordinator-2.log"),
                    )?;
                    pb.println(format!(
                        "coordinator started again {after:.1} s after the kill"
                    ));
                    restarted = true;
                }
            }
            if !mission_started
                && std::fs::read_to_string(&goals_path)
                    .ok()
                    .and_then(|c| aviary::sitl::last_goal_time_s(&c))
                    .is_some()
            {
                mission_started = true;
                started_at_s = Some(el.as_secs_f64() * k);
                wall = el + Duration::from_secs_f64(scn.file.duration_s / k);
                pb.println(format!(
                    "mission started at {:.1} s: flying {:.0} s",
                    el.as_secs_f64() * k,
                    scn.file.duration_s
                ));
            }
            if el >= wall {
                if !mission_started {
                    pb.finish_and_clear();
                    bail!(
                        "--gcs: no mission started within {:.0} s (upload a mission and send MISSION_START to the coordinator, fleet.toml swarm.coordinator_system_id)",
                        args.gcs_wait_s
                    );
                }
                break;
            }
        }
        pb.finish_and_clear();
        anyhow::Ok((killed_at, started_at_s))
    };
    let result = tokio::select! {
        r = flight => r,
        _ = root.cancelled() => Err(anyhow::anyhow!("interrupted")),
    };
    stack.stop().await;
    signals.abort();
    // Each hosted daemon's lines in its own log, as if it had run alone.
    for group in hosts.iter().filter(|g| g.start() != g.end()) {
        let host_log = logs.join(format!("uavs-{}-{}.log", group.start(), group.end()));
        let text = std::fs::read_to_string(&host_log).unwrap_or_default();
        for (id, lines) in aviary::sitl::hosts::split_log(&text, group.clone()) {
            let path = logs.join(format!("uav-{id}.log"));
            // Not fatal: the flight's own outcome (below) matters more than a log copy.
            if let Err(e) = std::fs::write(&path, lines) {
                tracing::warn!(path = %path.display(), error = %e, "could not write a daemon's log");
            }
        }
    }
    let (killed_at, gcs_started_s) = result?;
    if args.gcs.is_some() {
        // The route flown is the ground station's mission: the checks follow it.
        scn.route = std::sync::Arc::new(uploaded_route(out)?);
    }

    // The daemons' flown goals, one file: what the formation flew without (or after) the
    // coordinator.
    let mut merged = String::from("t,id,x,y,z,vx,vy,vz\n");
    for id in 1..=n {
        let path = daemon_goals.join(format!("uav-{id}.csv"));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        for line in text.lines().skip(1) {
            merged.push_str(line);
            merged.push('\n');
        }
    }
    let merged_path = out.join("daemon_goals.csv");
    std::fs::write(&merged_path, &merged)
        .with_context(|| format!("writing {}", merged_path.display()))?;
    if args.no_coordinator {
        std::fs::write(&goals_path, &merged)
            .with_context(|| format!("writing {}", goals_path.display()))?;
    }

    // 5. The same checks and plots as `aviary sim`, on the mock's ground truth.
    let text =
        std::fs::read_to_string(&truth).with_context(|| format!("reading {}", truth.display()))?;
    let mut traj = Trajectory::read_csv(aviary::sitl::trim_incomplete_tail(&text, n).as_bytes())
        .with_context(|| format!("parsing {}", truth.display()))?;
    // The flight is the scenario's duration plus the take-off allowance; what the mock recorded
    // while the stack shut down (vehicles braking into their hold) is not part of it.
    let flown_s = match gcs_started_s {
        Some(t) => t + scn.file.duration_s,
        None => scn.file.duration_s + args.startup_s,
    };
    traj.samples.retain(|s| s.t_s <= flown_s + 1e-9);
    // The final formation is the last one flown: the daemons' when the coordinator was not
    // there at the end.
    let final_from = if args.no_coordinator
        || (killed_at.is_some() && args.restart_coordinator_after.is_none())
    {
        &merged_path
    } else {
        &goals_path
    };
    let goals = std::fs::read_to_string(final_from)
        .ok()
        .and_then(|t| aviary::sitl::final_goals(&t, n));
    // The scenario's obstacles move on the mission clock: each UAV's checked where its daemon
    // placed them, drawn on the mock's clock.
    let clocks = aviary::sitl::mission_clock::FleetClocks::new(
        (1..=n)
            .map(|id| {
                let path = daemon_clocks.join(format!("uav-{id}.csv"));
                aviary::sitl::mission_clock::MissionClock::parse(
                    &std::fs::read_to_string(path).unwrap_or_default(),
                )
            })
            .collect(),
    );
    let (mut summary, scn_mock) = summarize_sitl(&scn, &mut traj, goals.as_ref(), &clocks);
    summary.seed = seed;
    summary.wall_time_s = started.elapsed().as_secs_f64();
    let faults = aviary::sitl::Faults {
        autopilot_latency_ms: args.autopilot_latency_ms,
        autopilot_drop: args.autopilot_drop,
        swarm_latency_ms: args.swarm_latency_ms,
        swarm_jitter_ms: args.swarm_jitter_ms,
        swarm_drop: args.swarm_drop,
        clock_skew_s: args.clock_skew_s,
    };
    summary.faults = (!faults.is_none()).then_some(faults);
    summary.formation_mode = fleet_mode(&out.join("fleet.toml"));
    if args.no_coordinator || args.kill_coordinator_at.is_some() {
        let (from, to) = match killed_at {
            Some(t) => (
                t + aviary::sitl::HANDOVER_WINDOW_S.0,
                t + aviary::sitl::HANDOVER_WINDOW_S.1,
            ),
            // Without a coordinator: the whole flight once the barrier moves.
            None => (scn.file.barrier.start_s, f64::INFINITY),
        };
        let jump = aviary::sitl::largest_goal_jump(&merged, from, to);
        summary.coordinator = Some(aviary::sitl::CoordinatorRun {
            no_coordinator: args.no_coordinator,
            kill_at_mission_s: args.kill_coordinator_at,
            killed_at_mission_s: killed_at,
            restarted_after_s: args.restart_coordinator_after,
            largest_goal_jump_m: jump.map(|j| j.0),
            largest_goal_jump_uav: jump.map(|j| j.1),
            largest_goal_jump_t_s: jump.map(|j| j.2),
        });
        if args.kill_coordinator_at.is_some() && killed_at.is_none() {
            summary.passed = false;
            summary
                .failures
                .push("--kill-coordinator-at: the mission never reached that time".into());
        }
    }
    // How well every daemon kept its deadlines (their shutdown lines in logs/uav-N.log).
    let logs: Vec<(u8, String)> = (1..=n)
        .map(|id| {
            let path = out.join("logs").join(format!("uav-{id}.log"));
            (id as u8, std::fs::read_to_string(path).unwrap_or_default())
        })
        .collect();
    // A daemon steps on every fresh fix, the control rate its floor: its loop's rate is the
    // faster of the two (50 Hz each in the fleet files `aviary sitl` writes).
    let rates = aviary::fleet::FleetConfig::load(&out.join("fleet.toml"))
        .map_or(aviary::fleet::config::Rates::default(), |f| f.rates);
    summary.timing = Some(aviary::sitl::timing::stack_timing(
        logs.iter().map(|(id, t)| (*id, t.as_str())),
        rates.control_hz.max(rates.telemetry_hz) * k,
    ));
    let files = write_flight(out, &scn_mock, &traj, &summary, !args.no_plots)?;
    Ok(crate::sim::report(
        &format!("{} sitl ({}, x{k})", scn.name(), args.autopilot),
        &summary,
        &files,
    ))
}
