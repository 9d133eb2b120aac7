//! `aviary sim`: one flight or a Monte-Carlo batch of a scenario, headless.

use anyhow::Context;
use aviary::cvt::distributed::FormationMode;
use aviary::sim::montecarlo::run_many;
use aviary::sim::output::{write_flight, write_json};
use aviary::sim::simulate;
use aviary::world::scenario::{NoiseSpec, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct SimArgs {
    /// Scenario file (TOML), e.g. config/case1.toml.
    pub scenario: PathBuf,
    /// Output folder: trajectory.csv, summary.json and plots (montecarlo.json with --runs).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// Seed of the start positions, Lloyd sampling and noise (default: the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Monte-Carlo: fly this many seeds (seed, seed+1, ...) in parallel and write montecarlo.json.
    #[arg(long)]
    pub runs: Option<usize>,
    /// Skip the plots (faster).
    #[arg(long)]
    pub no_plots: bool,
    /// Overrides `[noise] position_sigma_m`: position measurement noise, m.
    #[arg(long)]
    pub position_sigma_m: Option<f64>,
    /// Overrides `[noise] actuator_tau_s`: first-order actuator lag, s.
    #[arg(long)]
    pub actuator_tau_s: Option<f64>,
    /// Overrides `[noise] autopilot_latency_s`: autopilot link delay each way, ms.
    #[arg(long)]
    pub autopilot_latency_ms: Option<f64>,
    /// Overrides `[noise] swarm_latency_s`: age of the neighbours' states, ms.
    #[arg(long)]
    pub swarm_latency_ms: Option<f64>,
    /// Overrides `[noise] gust_sigma_mps2`: wind gusts, m/s^2 per axis.
    #[arg(long)]
    pub gust_mps2: Option<f64>,
    /// Overrides `[noise] gust_tau_s`: the gusts' correlation time, s.
    #[arg(long)]
    pub gust_tau_s: Option<f64>,
    /// Overrides `[noise] goal_swap_interval_s`: every S seconds two UAVs' goals are
    /// exchanged (goal churn).
    #[arg(long, value_name = "S")]
    pub goal_swap_interval_s: Option<f64>,
    /// Who computes the formation, overriding the scenario's `[formation] mode` (default: the
    /// scenario's, "centralised" when it has none): the coordinator's planner, or every UAV
    /// its own generator from the generators of the UAVs within
    /// `[formation.distributed] comm_range_m`.
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
}

impl SimArgs {
    /// The scenario's `[noise]` with the flags given on top.
    fn noise(&self, mut n: NoiseSpec) -> NoiseSpec {
        let set = |dst: &mut f64, v: Option<f64>, scale: f64| {
            if let Some(v) = v {
                *dst = v * scale;
            }
        };
        set(&mut n.position_sigma_m, self.position_sigma_m, 1.0);
        set(&mut n.actuator_tau_s, self.actuator_tau_s, 1.0);
        set(&mut n.autopilot_latency_s, self.autopilot_latency_ms, 1e-3);
        set(&mut n.swarm_latency_s, self.swarm_latency_ms, 1e-3);
        set(&mut n.gust_sigma_mps2, self.gust_mps2, 1.0);
        set(&mut n.gust_tau_s, self.gust_tau_s, 1.0);
        set(&mut n.goal_swap_interval_s, self.goal_swap_interval_s, 1.0);
        n
    }
}

/// `--mode`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ModeArg {
    Centralised,
    Distributed,
}

impl From<ModeArg> for FormationMode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Centralised => FormationMode::Centralised,
            ModeArg::Distributed => FormationMode::Distributed,
        }
    }
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

pub fn run(args: SimArgs) -> anyhow::Result<ExitCode> {
    // A batch tool: `aviary sim ... | head` ends quietly, like other Unix tools, instead of
    // panicking in println. (Only here: the daemons must survive a peer closing a TCP link.)
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let mut scn = Scenario::load(&args.scenario)?;
    scn.set_noise(args.noise(scn.file.noise))?;
    if let Some(m) = args.mode {
        scn.file.formation.mode = Some(m.into());
    }
    let seed = args.seed.unwrap_or(scn.file.seed);
    let started = Instant::now();
    if let Some(runs) = args.runs {
        if runs == 0 {
            return Err(crate::BadInput("--runs must be at least 1".into()).into());
        }
        let pb = bar(runs as u64, &format!("{} x{runs}", scn.name()));
        let mut mc = run_many(&scn, runs, seed, &|done| pb.set_position(done as u64));
        pb.finish_and_clear();
        mc.wall_time_s = started.elapsed().as_secs_f64();
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating {}", args.out.display()))?;
        write_json(&args.out.join("montecarlo.json"), &mc)?;
        println!(
            "{} ({}): {}/{} runs passed (success_rate {:.3}); worst pair {:.3} m, worst to UAV 1 {:.3} m, \
             worst obstacle clearance {:.3} m, worst building clearance {:.3} m, worst final RMS {:.3} m; {:.1} s",
            mc.scenario,
            mc.formation_mode,
            mc.results.iter().filter(|r| r.passed).count(),
            mc.runs,
            mc.success_rate,
            mc.worst_min_pair_distance_m,
            mc.worst_min_distance_to_uav1_m,
            mc.worst_min_obstacle_clearance_m,
            mc.worst_min_building_clearance_m,
            mc.worst_final_formation_rms_m,
            mc.wall_time_s
        );
        if mc.noise != NoiseSpec::default() {
            let n = &mc.noise;
            println!(
                "  flown with: position noise {} m, actuator lag {} s, autopilot link {} ms each way, \
                 neighbour states {} ms old, gusts {} m/s^2 (tau {} s), goals exchanged every {} s",
                n.position_sigma_m,
                n.actuator_tau_s,
                n.autopilot_latency_s * 1e3,
                n.swarm_latency_s * 1e3,
                n.gust_sigma_mps2,
                n.gust_tau_s,
                n.goal_swap_interval_s
            );
        }
        for r in mc.results.iter().filter(|r| !r.passed) {
            println!("  seed {}: {}", r.seed, r.failures.join("; "));
        }
        return Ok(if mc.success_rate == 1.0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    let steps = (scn.file.duration_s / scn.file.dt_s).round() as u64;
    let pb = bar(steps, &scn.name());
    let mut result = simulate(&scn, seed, &mut |f| {
        pb.set_position((f * steps as f64) as u64)
    });
    pb.finish_and_clear();
    result.summary.wall_time_s = started.elapsed().as_secs_f64();
    let files = write_flight(
        &args.out,
        &scn,
        &result.traj,
        &result.summary,
        !args.no_plots,
    )?;
    let label = format!("{} ({})", scn.name(), result.summary.formation_mode);
    Ok(report(&label, &result.summary, &files))
}

/// Prints a flight's verdict, its figures, its failures and the files written; the exit code.
pub fn report(label: &str, s: &aviary::sim::Summary, files: &[PathBuf]) -> ExitCode {
    println!(
        "{label}: {} ({} UAVs, {:.0} s): min pair {:.3} m, min to UAV 1 {:.3} m, obstacle clearance {:.3} m, \
         building clearance {:.3} m, final RMS {:.3} m; {:.1} s wall",
        if s.passed { "PASSED" } else { "FAILED" },
        s.n_uavs,
        s.duration_s,
        s.min_pair_distance_m,
        s.min_distance_to_uav1_m,
        s.min_obstacle_clearance_m,
        s.min_building_clearance_m,
        s.final_formation_rms_m,
        s.wall_time_s
    );
    for f in &s.failures {
        println!("  {f}");
    }
    if let Some(t) = &s.timing {
        if t.kept_real_time {
            println!(
                "  real time kept: no daemon overloaded (real-time factor {:.3}, the slowest daemon's loop; worst gap between steps {:.0} ms, late share {:.1} %)",
                t.real_time_factor,
                t.worst_gap_ms,
                t.worst_late_share * 100.0
            );
        } else {
            println!(
                "  REAL TIME NOT KEPT: {} overload(s) over the daemons, real-time factor {:.3} (the slowest daemon's loop), worst gap between steps {:.0} ms{}: \
                 the machine could not run the stack at this time scale, so the figures are the machine's as much as the controller's \
                 (a smaller --time-scale, or a slower daemon loop, --control-hz and --telemetry-hz, asks less of it)",
                t.overloads,
                t.real_time_factor,
                t.worst_gap_ms,
                if t.missing.is_empty() {
                    String::new()
                } else {
                    format!(", no timing from UAV(s) {:?}", t.missing)
                }
            );
        }
    }
    if let Some(b) = &s.barrier_stopped {
        println!("  barrier stopped at t = {:.1} s: {}", b.t_s, b.reason);
    }
    for f in files {
        println!("  wrote {}", f.display());
    }
    if s.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
