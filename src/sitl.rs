//! Planning an `aviary sitl` run: the fleet file and spawn points derived from a scenario, and the
//! final summary from the mock's ground truth and the coordinator's goals. The processes
//! themselves are started by the binary; this part is pure and tested.

use crate::fleet::config::{FleetSection, Rates, SwarmSection, Timeouts};
use crate::fleet::{FleetConfig, PositionSource, ShutdownAction, StartupMode, UavConfig};
use crate::geom::Vec3;
use crate::sim::{summarize, Summary, Trajectory};
use crate::world::scenario::Scenario;
use std::net::SocketAddr;

/// Home of the fleet (sitl_mock's default, PX4 SITL's Zurich home): lat, lon (deg), alt (m AMSL).
pub const DEFAULT_HOME: (f64, f64, f64) = (47.397742, 8.545594, 488.0);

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
            signing_key_hex,
            sign_autopilot_links: false,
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
        lloyd: f.lloyd,
        formation: f.formation,
        buildings: f.buildings.clone(),
        obstacles: f.obstacles.clone(),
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
            let v2: f64 = gvel.iter().map(|v| v.norm_squared()).sum();
            let dt = if v2 > 1e-9 {
                last.pos_enu_m
                    .iter()
                    .zip(&gpos)
                    .zip(&gvel)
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
