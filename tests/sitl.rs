//! The whole stack through `aviary sitl`: sitl_mock, the coordinator and one `aviary uav` per UAV
//! as real processes over real UDP, checked on the mock's ground truth by the same checks as the
//! simulator. A time scale keeps them inside CI's budget.

mod common;

use aviary::sim::{Summary, Trajectory};
use common::{check_csv, load};
use std::process::Command;

/// Simulated time runs this many times faster than the wall clock.
const TIME_SCALE: &str = "5";

/// One stack at a time: each is a dozen real-time processes, and on a 2-core machine several at
/// once would measure the machine, not the controller.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Flies `case` through `aviary sitl` with `extra` options: the trajectory, the summary and the
/// fleet file the run wrote.
fn sitl_with(
    case: &str,
    autopilot: &str,
    extra: &[&str],
) -> (Trajectory, Summary, aviary::fleet::FleetConfig) {
    let dir = tempfile::tempdir().unwrap();
    sitl_in(dir.path(), case, autopilot, TIME_SCALE, extra)
}

/// [`sitl_with`] at `time_scale`, writing into `dir`, for a test that reads the logs too.
fn sitl_in(
    dir: &std::path::Path,
    case: &str,
    autopilot: &str,
    time_scale: &str,
    extra: &[&str],
) -> (Trajectory, Summary, aviary::fleet::FleetConfig) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args([
            "sitl",
            &format!("config/{case}"),
            "--out",
            dir.to_str().unwrap(),
        ])
        .args([
            "--time-scale",
            time_scale,
            "--autopilot",
            autopilot,
            "--no-plots",
        ])
        .args(extra)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("aviary runs");
    let logs =
        |name: &str| std::fs::read_to_string(dir.join("logs").join(name)).unwrap_or_default();
    assert!(
        out.status.success(),
        "aviary sitl {case} failed:\n{}\n{}\ncoordinator log tail:\n{}\nuav 1 log tail:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        tail(&logs("coordinator.log")),
        tail(&logs("uav-1.log")),
    );
    for f in [
        "trajectory.csv",
        "summary.json",
        "fleet.toml",
        "truth.csv",
        "goals.csv",
    ] {
        assert!(dir.join(f).is_file(), "{f} written");
    }
    // The fleet file kept for the user is a valid fleet file.
    let fleet =
        aviary::fleet::FleetConfig::load(&dir.join("fleet.toml")).expect("fleet.toml loads");
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let traj = Trajectory::read_csv(text.as_bytes()).unwrap();
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    (traj, summary, fleet)
}

fn tail(s: &str) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

fn check(case: &str, autopilot: &str) {
    check_with(case, autopilot, &[]);
}

/// The checks of a clean flight on a flight with `extra` options; returns its fleet file.
fn check_with(case: &str, autopilot: &str, extra: &[&str]) -> aviary::fleet::FleetConfig {
    let scn = load(case);
    let (traj, summary, fleet) = sitl_with(case, autopilot, extra);
    assert!(
        traj.samples.last().unwrap().t_s >= scn.file.duration_s,
        "flew the whole scenario"
    );
    check_csv_whole_flight(&scn, &traj, &summary);
    check_kinematics(&scn, &traj, case, autopilot);
    fleet
}

/// Largest speeds and accelerations of every UAV over a trajectory: horizontal, up, down.
#[derive(Debug, Default, Clone, Copy)]
struct Peaks {
    speed: [f64; 3],
    accel: [f64; 3],
}

fn peaks(traj: &Trajectory) -> Peaks {
    let mut p = Peaks::default();
    let hud = |v: &aviary::geom::Vec3| [v.x.hypot(v.y), v.z, -v.z];
    for i in 0..traj.n_uavs {
        // Accelerations: velocity differences over one sample period, smoothed over 3.
        let mut diffs = Vec::new();
        for w in traj.samples.windows(2) {
            let dt = w[1].t_s - w[0].t_s;
            if dt > 1e-9 {
                diffs.push((w[1].vel_enu_mps[i] - w[0].vel_enu_mps[i]) / dt);
            }
        }
        for s in &traj.samples {
            for (m, x) in p.speed.iter_mut().zip(hud(&s.vel_enu_mps[i])) {
                *m = m.max(x);
            }
        }
        for w in diffs.windows(3) {
            let a = (w[0] + w[1] + w[2]) / 3.0;
            for (m, x) in p.accel.iter_mut().zip(hud(&a)) {
                *m = m.max(x);
            }
        }
    }
    p
}

/// The speed limits hold at the vehicle (the mock's ground truth), within 1 %: the limiter brakes
/// for the autopilot's acceleration lag (`control/limits.rs::limit_speed`). The accelerations,
/// from the truth's velocities, within the limits + 5 % + 0.1 m/s^2: the mock achieves at most
/// its own limits (the same values), and finite differences of velocities sampled at `dt_s` and
/// resampled from the mock's own steps carry a little of the next step's change.
fn check_kinematics(
    scn: &aviary::world::scenario::Scenario,
    traj: &Trajectory,
    case: &str,
    autopilot: &str,
) {
    let l = &scn.file.limits;
    let p = peaks(traj);
    eprintln!(
        "{case} {autopilot}: largest speed hor/up/down {:.3}/{:.3}/{:.3} m/s, \
         acceleration {:.3}/{:.3}/{:.3} m/s^2",
        p.speed[0], p.speed[1], p.speed[2], p.accel[0], p.accel[1], p.accel[2]
    );
    let speed = [
        l.speed_hor_max_mps,
        l.speed_up_max_mps,
        l.speed_down_max_mps,
    ];
    let accel = [
        l.accel_hor_max_mps2,
        l.accel_up_max_mps2,
        l.accel_down_max_mps2,
    ];
    for (k, what) in ["horizontal", "up", "down"].iter().enumerate() {
        assert!(
            p.speed[k] <= speed[k] * 1.01,
            "{case} {autopilot}: {what} speed {:.3} m/s over {} m/s",
            p.speed[k],
            speed[k]
        );
        assert!(
            p.accel[k] <= accel[k] * 1.05 + 0.1,
            "{case} {autopilot}: {what} acceleration {:.3} m/s^2 over {} m/s^2",
            p.accel[k],
            accel[k]
        );
    }
}

/// Like the simulator's checks; the SITL flight lasts a little longer (take-off allowance).
fn check_csv_whole_flight(
    scn: &aviary::world::scenario::Scenario,
    traj: &Trajectory,
    summary: &Summary,
) {
    let mut scn = scn.clone();
    scn.file.duration_s = traj.samples.last().unwrap().t_s;
    check_csv(&scn, traj, summary);
}

#[test]
fn case1_px4() {
    check("case1.toml", "px4");
}

#[test]
fn case2_px4() {
    check("case2.toml", "px4");
}

/// Case 1 with the daemons' loop at 25 Hz (`--control-hz 25 --telemetry-hz 25`, what a large
/// fleet on a small machine flies at): the rates reach the fleet file, every daemon's loop ran
/// at 25 Hz of simulated time (125 Hz of wall time at x5; its steps come from the position
/// fixes the autopilot now sends at 25 Hz), and every check of the 50 Hz flight holds.
#[test]
fn case1_px4_loop_at_25_hz() {
    let scn = load("case1.toml");
    let (traj, summary, fleet) = sitl_with(
        "case1.toml",
        "px4",
        &["--control-hz", "25", "--telemetry-hz", "25"],
    );
    assert_eq!(
        (fleet.rates.control_hz, fleet.rates.telemetry_hz),
        (25.0, 25.0)
    );
    check_csv_whole_flight(&scn, &traj, &summary);
    check_kinematics(&scn, &traj, "case1.toml", "px4");
    let timing = summary.timing.expect("timing in summary.json");
    assert_eq!(timing.daemons.len(), scn.n_uavs(), "{timing:?}");
    let wall_hz = 25.0 * TIME_SCALE.parse::<f64>().unwrap();
    for d in &timing.daemons {
        // Not 50 Hz (the default) and not far below 25: the rate the fleet file asked for.
        assert!(
            d.rate_hz > 0.8 * wall_hz && d.rate_hz < 1.1 * wall_hz,
            "uav {}: {} Hz of wall time, {wall_hz} asked",
            d.id,
            d.rate_hz
        );
    }
}

/// Case 2 with the swarm on a loopback multicast group: every state, heartbeat and goal goes
/// out once to 239.255.77.1 (fleet.toml says so), and every check of the unicast flight holds.
#[test]
fn case2_px4_multicast() {
    let fleet = check_with("case2.toml", "px4", &["--swarm-transport", "multicast"]);
    assert_eq!(
        fleet.swarm.transport,
        aviary::fleet::TransportKind::Multicast
    );
    let group = fleet.swarm.group_addr.expect("a group in fleet.toml");
    assert_eq!(
        group.ip(),
        std::net::IpAddr::from(aviary::sitl::LOOPBACK_MULTICAST_GROUP)
    );
}

/// Case 2 without a coordinator: the daemons compute the formation themselves
/// (`formation.mode = "distributed"`), and every check of the coordinated flight holds.
#[test]
fn case2_px4_no_coordinator() {
    let scn = load("case2.toml");
    let (traj, summary, fleet) = sitl_with("case2.toml", "px4", &["--no-coordinator"]);
    assert_eq!(
        fleet.formation_mode(),
        aviary::cvt::distributed::FormationMode::Distributed
    );
    assert_eq!(summary.formation_mode, "distributed");
    let run = summary.coordinator.expect("recorded in summary.json");
    assert!(run.no_coordinator && run.killed_at_mission_s.is_none());
    eprintln!("case2 --no-coordinator: {run:?}");
    check_csv_whole_flight(&scn, &traj, &summary);
    check_kinematics(&scn, &traj, "case2.toml", "px4");
}

/// Case 2 with the coordinator SIGKILLed 30 s into the mission: under the fallback the
/// daemons carry the formation on with their own CVT (no hold: the barrier keeps its speed),
/// the flight passes, and no UAV's goal jumps by 0.5 m or more at the hand-over.
#[test]
fn case2_px4_coordinator_killed_at_30_s() {
    let scn = load("case2.toml");
    let (traj, summary, fleet) = sitl_with("case2.toml", "px4", &["--kill-coordinator-at", "30"]);
    assert_eq!(
        fleet.formation_mode(),
        aviary::cvt::distributed::FormationMode::Fallback
    );
    let run = summary.coordinator.expect("recorded in summary.json");
    eprintln!("case2 --kill-coordinator-at 30: {run:?}");
    let killed = run.killed_at_mission_s.expect("killed");
    assert!(
        (30.0..32.0).contains(&killed),
        "killed at mission {killed} s"
    );
    let jump = run.largest_goal_jump_m.expect("goals around the hand-over");
    assert!(jump < 0.5, "largest goal jump at the hand-over {jump:.3} m");
    check_csv_whole_flight(&scn, &traj, &summary);
    check_kinematics(&scn, &traj, "case2.toml", "px4");
}

/// Case 3 with its 12 daemons hosted in two `aviary uav --id A-B` processes (as `aviary sitl`
/// does past 16 UAVs), on multicast so that each host hears the group through its one tap:
/// every check of the flight holds, each daemon's lines are in its own
/// logs/uav-N.log (its start, its deadline summary, nobody else's), and summary.json's timing
/// has all twelve. At time scale 2: two single-threaded hosts of six daemons each at x5 ran
/// at real-time factors of 0.93-0.97 on the idle 2 cores (a process per daemon: 0.996), and
/// one overloaded run under the test suite's load failed its final RMS after its holds.
#[test]
fn case3_px4_daemons_hosted_in_two_processes() {
    let scn = load("case3.toml");
    let dir = tempfile::tempdir().unwrap();
    let (traj, summary, _) = sitl_in(
        dir.path(),
        "case3.toml",
        "px4",
        "2",
        &["--uav-processes", "2", "--swarm-transport", "multicast"],
    );
    check_csv_whole_flight(&scn, &traj, &summary);
    check_kinematics(&scn, &traj, "case3.toml", "px4");
    let logs = dir.path().join("logs");
    let mut hosted = std::collections::HashMap::<u8, usize>::new();
    for host in ["uavs-1-6.log", "uavs-7-12.log"] {
        let text = std::fs::read_to_string(logs.join(host)).expect(host);
        // On multicast each host hears the group once, through one tap.
        assert!(
            text.contains("hosting daemons in one process daemons=6 workers=1 group_taps=1"),
            "{host}"
        );
        for line in text.lines() {
            match aviary::sitl::hosts::line_uav(line) {
                Some(id) => *hosted.entry(id).or_default() += 1,
                // Only the host's own lines carry no daemon: every daemon's task, its link's
                // reader and its tlog writer log under its `uav=N`.
                None => assert!(
                    line.contains("hosting daemons in one process")
                        || line.contains("SIGTERM: shutting down"),
                    "{host}: a line of no daemon: {line}"
                ),
            }
        }
    }
    for id in 1..=12u8 {
        let text = std::fs::read_to_string(logs.join(format!("uav-{id}.log"))).unwrap();
        assert!(
            text.contains(&format!("uav daemon starting uav={id} ")),
            "uav {id}: its start in its log"
        );
        assert!(
            text.contains("control loop deadlines (scaled time)"),
            "uav {id}"
        );
        // Every line the host logged for it, and no other.
        assert_eq!(
            text.lines().count(),
            hosted[&id],
            "uav {id}: lines in uav-{id}.log"
        );
        assert!(dir.path().join(format!("tlogs/uav-{id}.tlog")).is_file());
        assert!(dir
            .path()
            .join(format!("daemon_goals/uav-{id}.csv"))
            .is_file());
    }
    let timing = summary.timing.expect("timing in summary.json");
    assert_eq!(timing.daemons.len(), 12, "{timing:?}");
    assert!(timing.missing.is_empty(), "{timing:?}");
}

/// The fault matrix's combined row (the whole matrix is `scripts/fault_matrix.py`): 200 ms of
/// latency each way and 30 % loss on every autopilot link. Every check of a clean flight holds:
/// every pair at r_s or more, no contact, the formation through the street (final RMS).
#[test]
fn case2_px4_autopilot_links_200ms_and_30_percent_loss() {
    let scn = load("case2.toml");
    let (traj, summary, _) = sitl_with(
        "case2.toml",
        "px4",
        &["--autopilot-latency-ms", "200", "--autopilot-drop", "0.3"],
    );
    let faults = summary.faults.expect("faults recorded in summary.json");
    assert_eq!(
        (faults.autopilot_latency_ms, faults.autopilot_drop),
        (200.0, 0.3)
    );
    eprintln!(
        "case 2, 200 ms + 30 %: min pair {:.3} m, obstacle {:.3} m, building {:.3} m, RMS {:.3} m",
        summary.min_pair_distance_m,
        summary.min_obstacle_clearance_m,
        summary.min_building_clearance_m,
        summary.final_formation_rms_m
    );
    check_csv_whole_flight(&scn, &traj, &summary);
}

#[test]
fn case1_ardupilot() {
    check("case1.toml", "ardupilot");
}

/// Processes whose command line mentions `needle` (the run's output folder).
fn processes_mentioning(needle: &str) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                out.push(cmd);
            }
        }
    }
    out
}

/// SIGINT to `aviary sitl` once its stack is up: the run stops there, fails (exit 1, saying it
/// was interrupted) and leaves no process behind. The signal lands wherever the run is, also
/// between two polls of its loop: a run that lost it flew on to a pass (seen once in CI).
#[test]
fn ctrl_c_stops_every_process() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let stderr_path = dir.path().join("aviary.stderr");
    let mut child = Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args([
            "sitl",
            "config/case1.toml",
            "--out",
            out.to_str().unwrap(),
            "--time-scale",
            TIME_SCALE,
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .unwrap();
    // Wait (bounded) until the whole stack is up: the last daemon has written to its log.
    let needle = out.to_str().unwrap().to_string();
    let up = (0..600).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        processes_mentioning(&needle).len() >= 10 // sitl_mock, coordinator, 8 daemons (+ aviary)
    });
    assert!(up, "stack came up: {:?}", processes_mentioning(&needle));
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let status = child.wait().unwrap();
    let stderr = std::fs::read_to_string(&stderr_path).unwrap();
    assert_eq!(
        status.code(),
        Some(1),
        "an interrupted run is a failed run: {stderr}"
    );
    assert!(stderr.contains("interrupted"), "it says why: {stderr}");
    // Everything it started is gone (give the kernel a moment to reap, bounded).
    let gone = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        processes_mentioning(&needle).is_empty()
    });
    assert!(gone, "left behind: {:?}", processes_mentioning(&needle));
}

/// `aviary preflight --all` from the "ground station" against a running `aviary sitl` of case
/// 2: once every daemon has its vehicle in OFFBOARD (so preflight leaves the modes alone), all
/// eight UAVs are OK: links, firmware, signing, delay, the failsafe parameters `aviary sitl`
/// sets as the README says, GPS, origin, home, buildings and unique system ids.
#[test]
fn preflight_all_against_a_running_case2_reports_eight_ok() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut child = Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args(["sitl", "config/case2.toml", "--out", out.to_str().unwrap()])
        .args(["--time-scale", TIME_SCALE, "--no-plots"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let log = |id: u8| std::fs::read_to_string(out.join(format!("logs/uav-{id}.log")));
    let engaged = |id| log(id).is_ok_and(|l| l.contains("vehicle engaged"));
    // Bounded wait on the daemons' own log lines (the flight lasts ~35 s at x5).
    let up = (0..600).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        (1..=8).all(engaged)
    });
    let pre = up.then(|| {
        Command::new(env!("CARGO_BIN_EXE_aviary"))
            .args([
                "preflight",
                "--config",
                out.join("fleet.toml").to_str().unwrap(),
            ])
            .args(["--all", "--json"])
            .output()
            .unwrap()
    });
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let _ = child.wait();
    assert!(
        up,
        "every daemon engaged: {:?}",
        (1..=8).map(log).collect::<Vec<_>>()
    );
    let pre = pre.unwrap();
    let doc: serde_json::Value = serde_json::from_slice(&pre.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&pre.stderr)));
    let pretty = serde_json::to_string_pretty(&doc).unwrap();
    assert!(pre.status.success(), "{pretty}");
    assert_eq!(doc["status"], "OK", "{pretty}");
    let uavs = doc["uavs"].as_array().unwrap();
    assert_eq!(uavs.len(), 8);
    for u in uavs {
        assert_eq!(u["status"], "OK", "{pretty}");
        let mode = u["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == "mode.control")
            .unwrap();
        assert_eq!(mode["detail"], "in OFFBOARD now", "{pretty}");
    }
}
