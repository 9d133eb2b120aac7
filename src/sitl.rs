//! Planning an `aviary sitl` run: the fleet file and spawn points derived from a scenario, and the
//! final summary from the mock's ground truth and the coordinator's goals. The processes
//! themselves are started by the binary; this part is pure and tested.

use crate::fleet::config::{FleetSection, Rates, SwarmSection, Timeouts, TransportKind};
use crate::fleet::{FleetConfig, PositionSource, ShutdownAction, StartupMode, UavConfig};
use crate::geom::Vec3;
use crate::sim::{summarize, Summary, Trajectory};
use crate::world::scenario::Scenario;
use std::net::SocketAddr;

pub mod hosts;
pub mod ports;
pub mod timing;

/// Home of the fleet (sitl_mock's default, PX4 SITL's Zurich home): lat, lon (deg), alt (m AMSL).
pub const DEFAULT_HOME: (f64, f64, f64) = (47.397742, 8.545594, 488.0);

/// Link faults injected through the whole stack, as recorded in summary.json.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Faults {
    /// Added one-way latency on every autopilot link, each direction, ms of simulated time.
    pub autopilot_latency_ms: f64,
    /// Probability of losing each autopilot-link datagram, each direction (0..1).
    pub autopilot_drop: f64,
    /// Added latency on every swarm datagram, at its receiver, ms of simulated time.
    #[serde(default)]
    pub swarm_latency_ms: f64,
    /// Extra swarm latency drawn in [0, this] per datagram, ms.
    #[serde(default)]
    pub swarm_jitter_ms: f64,
    /// Probability of losing each swarm datagram (0..1).
    #[serde(default)]
    pub swarm_drop: f64,
    /// Each daemon's clock offset is drawn in [-this, this], s.
    #[serde(default)]
    pub clock_skew_s: f64,
}

impl Faults {
    /// True when nothing is injected.
    pub fn is_none(&self) -> bool {
        [
            self.autopilot_latency_ms,
            self.autopilot_drop,
            self.swarm_latency_ms,
            self.swarm_jitter_ms,
            self.swarm_drop,
            self.clock_skew_s,
        ]
        .iter()
        .all(|v| *v == 0.0)
    }
}

/// How the coordinator took part in an `aviary sitl` run (`--no-coordinator`,
/// `--kill-coordinator-at`), as recorded in summary.json.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoordinatorRun {
    /// No coordinator process: the daemons flew `distributed`.
    pub no_coordinator: bool,
    /// `--kill-coordinator-at`: the mission time (s) asked for the SIGKILL.
    pub kill_at_mission_s: Option<f64>,
    /// The mission time the coordinator's goals had reached when it was killed, s.
    pub killed_at_mission_s: Option<f64>,
    /// `--restart-coordinator-after`: started again this many simulated s after the kill.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restarted_after_s: Option<f64>,
    /// The largest jump of any UAV's flown goal (the daemons' records) around the hand-over
    /// ([`HANDOVER_WINDOW_S`] about the kill), or over the whole mission without a
    /// coordinator, m: the step beyond the goal's own velocity between two control steps.
    pub largest_goal_jump_m: Option<f64>,
    /// Which UAV, and when (mission s).
    pub largest_goal_jump_uav: Option<usize>,
    pub largest_goal_jump_t_s: Option<f64>,
}

/// The window about the kill the hand-over's goal jump is measured in, mission s: from 1 s
/// before (the last fresh goals) to 10 s after (the switch comes `goal_stale_s` after the
/// last goal).
pub const HANDOVER_WINDOW_S: (f64, f64) = (-1.0, 10.0);

/// The largest jump of any UAV's goal in a goals CSV (`t,id,x,y,z,vx,vy,vz`; rows of each UAV
/// in time order) between mission times `from_s` and `to_s`: each row against the previous one
/// of the same UAV carried on with its velocity. `(jump m, uav id, t)`; None without two rows
/// of one UAV in the window. Rows that do not parse are skipped.
pub fn largest_goal_jump(csv: &str, from_s: f64, to_s: f64) -> Option<(f64, usize, f64)> {
    let mut last: std::collections::BTreeMap<usize, (f64, Vec3, Vec3)> = Default::default();
    let mut best: Option<(f64, usize, f64)> = None;
    for f in goal_rows(csv) {
        let (t, id) = (f[0], f[1] as usize);
        if t < from_s || t > to_s || f[1].fract() != 0.0 {
            continue;
        }
        let (p, v) = (Vec3::new(f[2], f[3], f[4]), Vec3::new(f[5], f[6], f[7]));
        if let Some((t0, p0, v0)) = last.get(&id) {
            if t >= *t0 {
                let jump = (p - (p0 + v0 * (t - t0))).norm();
                if best.is_none_or(|b| jump > b.0) {
                    best = Some((jump, id, t));
                }
            }
        }
        last.insert(id, (t, p, v));
    }
    best
}

/// The rows of a goals CSV (`t,id,x,y,z,vx,vy,vz`, header skipped) that parse: eight finite
/// numbers with an id of 1 or more.
fn goal_rows(csv: &str) -> impl Iterator<Item = Vec<f64>> + '_ {
    csv.lines().skip(1).filter_map(|line| {
        let f: Vec<f64> = line
            .split(',')
            .filter_map(|x| x.trim().parse().ok())
            .collect();
        (f.len() == 8 && f.iter().all(|x| x.is_finite()) && f[1] >= 1.0).then_some(f)
    })
}

/// The last mission time in a goals CSV (its `t` column), if any row parses.
pub fn last_goal_time_s(csv: &str) -> Option<f64> {
    csv.lines()
        .skip(1)
        .filter_map(|l| l.split(',').next()?.trim().parse::<f64>().ok())
        .filter(|t| t.is_finite())
        .reduce(f64::max)
}

/// The addresses one run uses.
#[derive(Debug, Clone, PartialEq)]
pub struct SitlAddrs {
    /// Each vehicle's sitl_mock UDP address (index i = UAV i+1).
    pub autopilots: Vec<SocketAddr>,
    /// The coordinator's swarm address.
    pub coordinator: SocketAddr,
    /// Each daemon's swarm address (index i = UAV i+1).
    pub daemons: Vec<SocketAddr>,
}

/// The fleet file for a scenario flown on these addresses.
pub fn derive_fleet(
    scn: &Scenario,
    addrs: &SitlAddrs,
    signing_key_hex: Option<String>,
) -> FleetConfig {
    let f = &scn.file;
    FleetConfig {
        fleet: FleetSection {
            origin_lat_deg: DEFAULT_HOME.0,
            origin_lon_deg: DEFAULT_HOME.1,
            origin_alt_m: DEFAULT_HOME.2,
            // sitl_mock signs with the same key: both links signed.
            sign_autopilot_links: signing_key_hex.is_some(),
            signing_key_hex,
        },
        swarm: SwarmSection {
            coordinator_system_id: 250,
            operator_system_id: 255,
            ..SwarmSection::new(addrs.coordinator)
        },
        rates: Rates::default(),
        timeouts: Timeouts::default(),
        control: f.control,
        limits: f.limits,
        barrier: f.barrier,
        route: f
            .route
            .as_ref()
            .map(crate::fleet::config::FleetRouteSpec::from),
        lloyd: f.lloyd,
        formation: f.formation,
        buildings: f.buildings.clone(),
        obstacles: f.obstacles.clone(),
        gcs: None,
        uav: (0..f.swarm.n_uavs)
            .map(|i| UavConfig {
                id: (i + 1) as u8,
                link: format!("udpout:{}", addrs.autopilots[i]),
                swarm_addr: addrs.daemons[i],
                position_source: PositionSource::Global,
                local_origin_enu_m: [0.0; 3],
                startup: StartupMode::Auto,
                shutdown: ShutdownAction::Hold,
                takeoff_alt_m: None,
            })
            .collect(),
    }
}

/// The group `aviary sitl --swarm-transport multicast` flies on (with a free port).
pub const LOOPBACK_MULTICAST_GROUP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(239, 255, 77, 1);
/// The broadcast address of loopback, for `--swarm-transport broadcast`.
pub const LOOPBACK_BROADCAST: std::net::Ipv4Addr = std::net::Ipv4Addr::new(127, 255, 255, 255);

/// Sets a fleet on loopback to `kind`: multicast on [`LOOPBACK_MULTICAST_GROUP`] or broadcast on
/// [`LOOPBACK_BROADCAST`], at `port`; unicast leaves it as derived.
pub fn set_loopback_transport(fleet: &mut FleetConfig, kind: TransportKind, port: u16) {
    fleet.swarm.transport = kind;
    fleet.swarm.group_addr = match kind {
        TransportKind::Unicast => None,
        TransportKind::Multicast => Some((LOOPBACK_MULTICAST_GROUP, port).into()),
        TransportKind::Broadcast => Some((LOOPBACK_BROADCAST, port).into()),
    };
}

/// sitl_mock's spawn file (`id,x,y,z`, fleet ENU) for these start positions.
pub fn spawn_file(start_enu_m: &[Vec3]) -> String {
    let mut s = String::from("id,x,y,z\n");
    for (i, p) in start_enu_m.iter().enumerate() {
        s.push_str(&format!("{},{:.3},{:.3},{:.3}\n", i + 1, p.x, p.y, p.z));
    }
    s
}

/// The last goal of every UAV from the coordinator's goals CSV (`t,id,x,y,z,vx,vy,vz`).
pub fn last_goals(goals: &Trajectory) -> Option<(f64, Vec<Vec3>, Vec<Vec3>)> {
    goals
        .samples
        .last()
        .map(|s| (s.t_s, s.pos_enu_m.clone(), s.vel_enu_mps.clone()))
}

/// The coordinator's final goals from its goals CSV (`t,id,x,y,z,vx,vy,vz`), as one sample:
/// each UAV's latest goal, carried along its velocity to the last time in the file; a UAV with
/// no goal within [`FINAL_GOAL_MAX_AGE_S`] of it (it left the formation) or none at all (it
/// never joined) gets NaN. Rows that do not parse are skipped. None for a file without goals.
pub fn final_goals(csv: &str, n_uavs: usize) -> Option<Trajectory> {
    let mut last: Vec<Option<(f64, Vec3, Vec3)>> = vec![None; n_uavs];
    let mut t_end = f64::NEG_INFINITY;
    for f in goal_rows(csv) {
        let id = f[1] as usize;
        if id > n_uavs || f[1].fract() != 0.0 {
            continue;
        }
        let row = (
            f[0],
            Vec3::new(f[2], f[3], f[4]),
            Vec3::new(f[5], f[6], f[7]),
        );
        if last[id - 1].is_none_or(|(t, _, _)| row.0 >= t) {
            last[id - 1] = Some(row);
        }
        t_end = t_end.max(f[0]);
    }
    if !t_end.is_finite() {
        return None;
    }
    let nan = Vec3::repeat(f64::NAN);
    let (pos, vel) = last
        .iter()
        .map(|g| match g {
            Some((t, p, v)) if t_end - t <= FINAL_GOAL_MAX_AGE_S => (p + v * (t_end - t), *v),
            _ => (nan, nan),
        })
        .unzip();
    Some(Trajectory {
        n_uavs,
        samples: vec![crate::sim::Sample {
            t_s: t_end,
            pos_enu_m: pos,
            vel_enu_mps: vel,
            goal_enu_m: None,
        }],
    })
}

/// The truth CSV without a last sample that lacks some of the `n_uavs` vehicles: the mock is
/// stopped by a signal and flushes what it holds, which can end mid-sample. Only the tail is
/// trimmed; a gap anywhere else is still an error of the reader.
pub fn trim_incomplete_tail(csv: &str, n_uavs: usize) -> &str {
    let mut end = csv.trim_end_matches('\n').len();
    let body = &csv[..end];
    let Some(last_t) = body.rsplit('\n').next().and_then(|l| l.split(',').next()) else {
        return csv;
    };
    let mut rows = 0;
    for line in body.rsplit('\n') {
        if line.split(',').next() != Some(last_t) || line.starts_with("t,") {
            break;
        }
        rows += 1;
        end -= line.len() + 1;
    }
    if rows >= n_uavs || rows == 0 {
        return csv;
    }
    &csv[..end.max(0) + 1]
}

/// A UAV whose last goal is older than this at the end of the goals file is out of the final
/// formation, s.
pub const FINAL_GOAL_MAX_AGE_S: f64 = 1.0;

/// Summary of a SITL flight: the simulator's checks on the mock's ground truth, with the final
/// formation error measured against the coordinator's last goals; and the scenario on the mock's
/// clock (for the plots).
///
/// The coordinator and the mock keep separate clocks, so the goals are first moved along their
/// velocity by the one common time offset that best explains the final positions (least squares
/// along the barrier's motion); what remains — each UAV's own error across and along the track —
/// is the formation RMS. The same offset tells when, on the mock's clock, the mission clock (the
/// barrier time the daemons move the scenario's obstacles on) read 0; the obstacles are checked
/// where the daemons saw them, i.e. with their motion shifted by that time.
pub fn summarize_sitl(
    scn: &Scenario,
    truth: &mut Trajectory,
    goals: Option<&Trajectory>,
) -> (Summary, Scenario) {
    let mut on_mock_clock = scn.clone();
    let mut mission_start = 0.0;
    if let (Some((t_goal, gpos, gvel)), Some(last)) =
        (goals.and_then(last_goals), truth.samples.last_mut())
    {
        if gpos.len() == last.pos_enu_m.len() {
            // UAVs without a final goal (NaN) do not enter the clock offset.
            let has = |g: &Vec3| g.iter().all(|x| x.is_finite());
            let v2: f64 = gvel
                .iter()
                .filter(|v| has(v))
                .map(|v| v.norm_squared())
                .sum();
            let dt = if v2 > 1e-9 {
                last.pos_enu_m
                    .iter()
                    .zip(&gpos)
                    .zip(&gvel)
                    .filter(|((_, g), v)| has(g) && has(v))
                    .map(|((p, g), v)| (p - g).dot(v))
                    .sum::<f64>()
                    / v2
            } else {
                0.0
            };
            last.goal_enu_m = Some(gpos.iter().zip(&gvel).map(|(g, v)| g + v * dt).collect());
            let mission_start_s = last.t_s - (t_goal + dt);
            if mission_start_s.is_finite() {
                mission_start = mission_start_s;
                for o in &mut on_mock_clock.obstacles {
                    o.start_s += mission_start_s;
                }
            }
        }
    }
    let mut summary = summarize(&on_mock_clock, truth);
    summary.mission_start_s = mission_start;
    (summary, on_mock_clock)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Sample;
    use std::path::Path;

    fn scenario() -> Scenario {
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/case1.toml")).unwrap()
    }

    fn addrs(n: usize) -> SitlAddrs {
        SitlAddrs {
            autopilots: (0..n)
                .map(|i| format!("127.0.0.1:{}", 14580 + i).parse().unwrap())
                .collect(),
            coordinator: "127.0.0.1:15000".parse().unwrap(),
            daemons: (0..n)
                .map(|i| format!("127.0.0.1:{}", 15101 + i).parse().unwrap())
                .collect(),
        }
    }

    #[test]
    fn derived_fleet_file_is_valid_and_round_trips() {
        let scn = scenario();
        let fleet = derive_fleet(&scn, &addrs(8), None);
        let text = fleet.to_toml();
        let back = FleetConfig::parse(&text, Path::new("fleet.toml")).unwrap();
        assert_eq!(back, fleet);
        assert_eq!(back.uav.len(), 8);
        assert_eq!(back.uav(3).unwrap().link, "udpout:127.0.0.1:14582");
        assert_eq!(back.barrier, scn.file.barrier);
        assert_eq!(back.buildings, scn.file.buildings);
    }

    #[test]
    fn final_goals_take_each_uavs_latest_and_leave_out_who_has_none() {
        // UAV 2 joined after the first row; UAV 3 was lost early; UAV 4 never had a goal.
        let csv = "t,id,x,y,z,vx,vy,vz\n\
                   0.0,1,0,0,5,1,0,0\n0.0,3,0,2,5,1,0,0\n\
                   1.0,1,1,0,5,1,0,0\n1.0,2,1,-2,5,1,0,0\n\
                   9.0,1,9,0,5,1,0,0\n9.9,2,9.9,-2,5,1,0,0\nbad,row\n10.0,1,10,0,5,1,0,0\n";
        let g = final_goals(csv, 4).unwrap();
        let s = &g.samples[0];
        assert_eq!(s.t_s, 10.0);
        assert_eq!(s.pos_enu_m[0], Vec3::new(10.0, 0.0, 5.0));
        // Carried on along its velocity from 9.9 s to 10 s.
        assert!((s.pos_enu_m[1] - Vec3::new(10.0, -2.0, 5.0)).norm() < 1e-9);
        assert!(s.pos_enu_m[2].x.is_nan());
        assert!(s.pos_enu_m[3].x.is_nan());
        assert!(final_goals("t,id,x,y,z,vx,vy,vz\n", 4).is_none());
    }

    #[test]
    fn the_largest_goal_jump_is_beyond_each_goals_own_motion() {
        // UAV 1 rides on at 1 m/s (no jump); UAV 2 jumps 0.3 m at t 2.0, and 2 m at 9 (outside
        // the window).
        let csv = "t,id,x,y,z,vx,vy,vz\n\
                   1.0,1,1,0,5,1,0,0\n1.0,2,1,3,5,1,0,0\n\
                   1.5,1,1.5,0,5,1,0,0\n1.5,2,1.5,3,5,1,0,0\n\
                   2.0,1,2,0,5,1,0,0\n2.0,2,2,3.3,5,1,0,0\nbad\n\
                   9.0,2,11,3.3,5,1,0,0\n";
        let (j, id, t) = largest_goal_jump(csv, 0.0, 5.0).unwrap();
        assert!(
            (j - 0.3).abs() < 1e-9 && id == 2 && t == 2.0,
            "{j} {id} {t}"
        );
        let (j, _, t) = largest_goal_jump(csv, 0.0, 10.0).unwrap();
        assert!((j - 2.0).abs() < 1e-9 && t == 9.0);
        assert!(largest_goal_jump(csv, 3.0, 5.0).is_none());
        assert_eq!(last_goal_time_s(csv), Some(9.0));
        assert_eq!(last_goal_time_s("t,id\n"), None);
    }

    #[test]
    fn an_incomplete_last_truth_sample_is_trimmed() {
        let full = "t,id,x,y,z,vx,vy,vz\n0.0,1,0,0,0,0,0,0\n0.0,2,0,0,0,0,0,0\n";
        assert_eq!(trim_incomplete_tail(full, 2), full);
        let cut = format!("{full}0.1,1,0,0,0,0,0,0\n");
        assert_eq!(trim_incomplete_tail(&cut, 2), full);
        let no_newline = format!("{full}0.1,2,0,0,0,0,0,0");
        assert_eq!(trim_incomplete_tail(&no_newline, 2), full);
        assert!(Trajectory::read_csv(trim_incomplete_tail(&cut, 2).as_bytes()).is_ok());
    }

    #[test]
    fn spawn_file_lists_every_uav() {
        let s = spawn_file(&[Vec3::new(1.0, 2.0, 0.0), Vec3::new(-1.5, 0.25, 0.0)]);
        assert_eq!(s, "id,x,y,z\n1,1.000,2.000,0.000\n2,-1.500,0.250,0.000\n");
    }

    #[test]
    fn goal_clock_offset_is_removed_but_own_errors_stay() {
        let scn = scenario();
        let v = Vec3::new(1.0, 0.0, 0.0);
        let goals = Trajectory {
            n_uavs: 2,
            samples: vec![Sample {
                t_s: 100.0,
                pos_enu_m: vec![Vec3::new(100.0, 3.0, 5.0), Vec3::new(100.0, -3.0, 5.0)],
                vel_enu_mps: vec![v, v],
                goal_enu_m: None,
            }],
        };
        // The truth is 0.4 s "later" (0.4 m along x) and UAV 2 is 0.2 m off across the track.
        let mut truth = Trajectory {
            n_uavs: 2,
            samples: vec![Sample {
                t_s: 140.0,
                pos_enu_m: vec![Vec3::new(100.4, 3.0, 5.0), Vec3::new(100.4, -3.2, 5.0)],
                vel_enu_mps: vec![v, v],
                goal_enu_m: None,
            }],
        };
        let (s, _) = summarize_sitl(&scn, &mut truth, Some(&goals));
        let expected = (0.2f64 * 0.2 / 2.0).sqrt();
        assert!(
            (s.final_formation_rms_m - expected).abs() < 1e-9,
            "{}",
            s.final_formation_rms_m
        );
    }

    #[test]
    fn scripted_obstacles_are_checked_on_the_mission_clock() {
        // An obstacle that moves 1 m/s in +y from mission time 10 s. The mission clock started
        // 39.6 s into the mock's clock (truth t 140 = goal time 100 + 0.4 s of offset + 39.6).
        let mut scn = scenario();
        scn.obstacles = vec![crate::world::Obstacle {
            id: 1,
            shape: crate::world::Shape::Sphere { radius_m: 0.5 },
            center0_enu_m: Vec3::new(200.0, 0.0, 5.0),
            vel_enu_mps: Vec3::new(0.0, 1.0, 0.0),
            start_s: 10.0,
        }];
        let v = Vec3::new(1.0, 0.0, 0.0);
        let goals = Trajectory {
            n_uavs: 1,
            samples: vec![Sample {
                t_s: 100.0,
                pos_enu_m: vec![Vec3::new(100.0, 0.0, 5.0)],
                vel_enu_mps: vec![v],
                goal_enu_m: None,
            }],
        };
        let mut truth = Trajectory {
            n_uavs: 1,
            samples: vec![Sample {
                t_s: 140.0,
                pos_enu_m: vec![Vec3::new(100.4, 0.0, 5.0)],
                vel_enu_mps: vec![v],
                goal_enu_m: None,
            }],
        };
        let (summary, mock) = summarize_sitl(&scn, &mut truth, Some(&goals));
        assert!((summary.mission_start_s - 39.6).abs() < 1e-9);
        let o = &mock.obstacles[0];
        assert!((o.start_s - 49.6).abs() < 1e-9, "{}", o.start_s);
        // At mock time 59.6 (mission 20) it has moved 10 m.
        assert!((o.center_at(59.6).y - 10.0).abs() < 1e-9);
    }
}
