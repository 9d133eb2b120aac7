//! Fleet configuration: origin, UAVs and their autopilot links, swarm addresses, rates, gains
//! (Table 2 defaults), limits, timeouts, signing, and the world the formation flies through.
//! Strict serde (`deny_unknown_fields`), validated once into typed values; errors name the file
//! and the key.

use crate::control::{ControlParams, Limits};
use crate::cvt::barrier::BarrierSpec;
use crate::cvt::LloydParams;
use crate::world::scenario::{BuildingSpec, FormationSpec, ObstacleSpec};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

/// A fleet file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetConfig {
    /// Fleet-wide settings. Required.
    pub fleet: FleetSection,
    /// Swarm traffic addresses. Required.
    pub swarm: SwarmSection,
    /// Loop and message rates.
    #[serde(default)]
    pub rates: Rates,
    /// Failsafe timeouts.
    #[serde(default)]
    pub timeouts: Timeouts,
    /// Control gains (Table 2 defaults), as in scenario files.
    #[serde(default)]
    pub control: ControlParams,
    /// Vehicle limits (PX4 defaults), as in scenario files.
    #[serde(default)]
    pub limits: Limits,
    /// The barrier the coordinator deploys the formation in, as in scenario files. Required.
    pub barrier: BarrierSpec,
    /// Lloyd constants, as in scenario files.
    #[serde(default)]
    pub lloyd: LloydParams,
    /// How the coordinator runs Lloyd, as in scenario files.
    #[serde(default)]
    pub formation: FormationSpec,
    /// Buildings (fleet ENU), known to every daemon and the coordinator.
    #[serde(default)]
    pub buildings: Vec<BuildingSpec>,
    /// Known obstacles (static or scripted motion); live ones arrive as swarm traffic.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
    /// The UAVs, ids 1..=254, unique. Required (at least one).
    pub uav: Vec<UavConfig>,
}

/// `[fleet]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetSection {
    /// Geodetic origin of the fleet ENU frame: latitude, degrees. Required.
    pub origin_lat_deg: f64,
    /// Longitude, degrees. Required.
    pub origin_lon_deg: f64,
    /// Altitude (AMSL), metres. Required.
    pub origin_alt_m: f64,
    /// MAVLink 2 signing key for every link, 64 hex digits (32 bytes). Default: no signing.
    #[serde(default)]
    pub signing_key_hex: Option<String>,
    /// Sign and require signatures on the autopilot links too. Default false (swarm links only).
    #[serde(default)]
    pub sign_autopilot_links: bool,
}

/// `[swarm]`: where swarm traffic goes. Every daemon sends its state to every other daemon and to
/// the coordinator; the coordinator sends goals to each daemon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmSection {
    /// The coordinator's UDP listen address, e.g. "127.0.0.1:15000". Required.
    pub coordinator_addr: SocketAddr,
    /// The coordinator's MAVLink system id. Default 250.
    #[serde(default = "default_coord_sysid")]
    pub coordinator_system_id: u8,
    /// The system id of an operator (ground station, pymavlink script) whose goals override the
    /// coordinator's for a UAV while they keep coming (fresher than `timeouts.goal_stale_s`).
    /// Goals from any other system are dropped. Default 255 (the usual GCS id).
    #[serde(default = "default_operator_sysid")]
    pub operator_system_id: u8,
    /// The mission volume: swarm data placing anything (a neighbour, a goal, an obstacle)
    /// farther than this from the fleet origin is dropped, m. Default 10000 (the wire's f32
    /// keeps under 1 mm there).
    #[serde(default = "default_mission_radius")]
    pub mission_radius_m: f64,
    /// Largest radius of a live obstacle (OBSTACLE_DISTANCE_3D) a daemon takes; larger reports
    /// are dropped, m. Default 10.
    #[serde(default = "default_obstacle_radius_max")]
    pub obstacle_radius_max_m: f64,
    /// A coordinator goal is taken only inside the barrier's largest box at the goal's mission
    /// time (its length stretched by `barrier.max_stretch`) grown by this on every side, m.
    /// Default 2.
    #[serde(default = "default_goal_margin")]
    pub goal_margin_m: f64,
    /// An operator goal is taken only within this of that box at the daemon's mission clock, m.
    /// Default 15 (an operator lifts a UAV out of the formation by 5-10 m).
    #[serde(default = "default_operator_goal_margin")]
    pub operator_goal_margin_m: f64,
}

impl SwarmSection {
    /// The section with every default and this coordinator address.
    pub fn new(coordinator_addr: SocketAddr) -> Self {
        SwarmSection {
            coordinator_addr,
            coordinator_system_id: default_coord_sysid(),
            operator_system_id: default_operator_sysid(),
            mission_radius_m: default_mission_radius(),
            obstacle_radius_max_m: default_obstacle_radius_max(),
            goal_margin_m: default_goal_margin(),
            operator_goal_margin_m: default_operator_goal_margin(),
        }
    }
}

fn default_coord_sysid() -> u8 {
    250
}

fn default_operator_sysid() -> u8 {
    255
}

fn default_mission_radius() -> f64 {
    10_000.0
}

fn default_obstacle_radius_max() -> f64 {
    10.0
}

fn default_goal_margin() -> f64 {
    2.0
}

fn default_operator_goal_margin() -> f64 {
    15.0
}

/// `[rates]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rates {
    /// The daemon's control loop, Hz. Default 50.
    pub control_hz: f64,
    /// State messages each daemon sends to the swarm, Hz. Default 10.
    pub state_hz: f64,
    /// Goal messages the coordinator sends each UAV, Hz. Default 10.
    pub goal_hz: f64,
    /// Position telemetry the daemon asks of its autopilot, Hz. Default 50.
    pub telemetry_hz: f64,
    /// Heartbeats, Hz. Default 1.
    pub heartbeat_hz: f64,
}

impl Default for Rates {
    fn default() -> Self {
        Rates {
            control_hz: 50.0,
            state_hz: 10.0,
            goal_hz: 10.0,
            telemetry_hz: 50.0,
            heartbeat_hz: 1.0,
        }
    }
}

/// `[timeouts]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timeouts {
    /// Own position older than this: stop commanding and hold, s. Default 0.5.
    pub position_stale_s: f64,
    /// No goal for this long: keep the last goal moving with the barrier until
    /// `goal_hold_after_s`, s. Default 1.
    pub goal_stale_s: f64,
    /// No goal for this long: hold in place (avoidance still on), s. Default 5.
    pub goal_hold_after_s: f64,
    /// A neighbour not heard for this long is no longer extrapolated: it becomes a *lost*
    /// neighbour, kept as a static one (where its last state puts it within this time), s.
    /// Default 1.
    pub neighbour_stale_s: f64,
    /// A lost neighbour is avoided for this long after it went silent (its vehicle is assumed
    /// holding, as PX4's and ArduPilot's offboard-loss failsafes leave it), then forgotten; heard
    /// again, it is a live neighbour at once, s. Default 120.
    pub lost_neighbour_keep_s: f64,
    /// No message from the autopilot for this long: the link is lost, reconnect, s. Default 2.
    pub link_lost_s: f64,
    /// A UAV not heard for this long leaves the coordinator's formation, s. Default 3.
    pub uav_lost_s: f64,
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts {
            position_stale_s: 0.5,
            goal_stale_s: 1.0,
            goal_hold_after_s: 5.0,
            neighbour_stale_s: 1.0,
            lost_neighbour_keep_s: 120.0,
            link_lost_s: 2.0,
            uav_lost_s: 3.0,
        }
    }
}

/// Where a daemon takes its fleet-frame position from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PositionSource {
    /// GLOBAL_POSITION_INT mapped to the fleet ENU frame through the fleet origin (WGS-84).
    Global,
    /// LOCAL_POSITION_NED plus this UAV's `local_origin_enu_m`.
    Local,
}

/// How a daemon takes control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartupMode {
    /// Stream setpoints, switch to OFFBOARD (PX4) or GUIDED (ArduPilot), arm, take off.
    Auto,
    /// Stream setpoints and wait for the pilot to arm and switch mode.
    WaitForPilot,
}

/// What a daemon leaves the vehicle doing on SIGINT/SIGTERM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShutdownAction {
    /// Position hold (PX4 LOITER / ArduPilot LOITER-like hold via GUIDED stop).
    Hold,
    /// Land.
    Land,
}

/// `[[uav]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UavConfig {
    /// Fleet id = MAVLink system id of the vehicle and of its companion, 1..=254. Required.
    pub id: u8,
    /// Autopilot connection string: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`,
    /// `serial:/dev/ttyACM0:921600`. Required.
    pub link: String,
    /// This daemon's UDP listen address for swarm traffic. Required.
    pub swarm_addr: SocketAddr,
    /// Position source. Default `global`.
    #[serde(default = "default_source")]
    pub position_source: PositionSource,
    /// Fleet-ENU position of this vehicle's EKF origin (for `local`), m. Default [0, 0, 0].
    #[serde(default)]
    pub local_origin_enu_m: [f64; 3],
    /// Startup. Default `auto`.
    #[serde(default = "default_startup")]
    pub startup: StartupMode,
    /// On shutdown. Default `hold`.
    #[serde(default = "default_shutdown")]
    pub shutdown: ShutdownAction,
    /// Take-off altitude above the vehicle's home, m. Default: the barrier's centre height.
    #[serde(default)]
    pub takeoff_alt_m: Option<f64>,
}

fn default_source() -> PositionSource {
    PositionSource::Global
}
fn default_startup() -> StartupMode {
    StartupMode::Auto
}
fn default_shutdown() -> ShutdownAction {
    ShutdownAction::Hold
}

/// Why a fleet file could not be loaded. Displays as `FILE: KEY: what is wrong`.
#[derive(Debug, thiserror::Error)]
pub enum FleetError {
    #[error("{path}: cannot read")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {key}: {msg}")]
    Invalid {
        path: PathBuf,
        key: String,
        msg: String,
    },
    #[error("{path}: uav: no UAV with id {id}")]
    NoSuchUav { path: PathBuf, id: u8 },
}

impl FleetConfig {
    /// Reads and validates a fleet file.
    pub fn load(path: &Path) -> Result<FleetConfig, FleetError> {
        let text = std::fs::read_to_string(path).map_err(|source| FleetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        FleetConfig::parse(&text, path)
    }

    /// Parses and validates fleet text; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<FleetConfig, FleetError> {
        let invalid = |key: String, msg: String| FleetError::Invalid {
            path: path.to_path_buf(),
            key,
            msg,
        };
        let cfg: FleetConfig = crate::world::scenario::deserialize_toml(text)
            .map_err(|(key, msg)| invalid(key, msg))?;
        cfg.validate().map_err(|(k, m)| invalid(k, m))?;
        Ok(cfg)
    }

    /// Writes the file as TOML (what `aviary sitl` keeps in its output folder).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("fleet config serialises")
    }

    /// The UAV with this id.
    pub fn uav(&self, id: u8) -> Option<&UavConfig> {
        self.uav.iter().find(|u| u.id == id)
    }

    /// The signing key, when configured.
    pub fn signing_key(&self) -> Option<[u8; 32]> {
        self.fleet.signing_key_hex.as_deref().and_then(parse_key)
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let need = |ok: bool, key: &str, msg: &str| {
            if ok {
                Ok(())
            } else {
                Err((key.to_string(), msg.to_string()))
            }
        };
        let f = &self.fleet;
        need(
            f.origin_lat_deg.is_finite() && f.origin_lat_deg.abs() <= 90.0,
            "fleet.origin_lat_deg",
            "must be in [-90, 90]",
        )?;
        need(
            f.origin_lon_deg.is_finite() && f.origin_lon_deg.abs() <= 180.0,
            "fleet.origin_lon_deg",
            "must be in [-180, 180]",
        )?;
        need(
            f.origin_alt_m.is_finite(),
            "fleet.origin_alt_m",
            "must be finite",
        )?;
        if let Some(k) = &f.signing_key_hex {
            need(
                parse_key(k).is_some(),
                "fleet.signing_key_hex",
                "must be 64 hex digits",
            )?;
        }
        let r = &self.rates;
        for (v, k) in [
            (r.control_hz, "rates.control_hz"),
            (r.state_hz, "rates.state_hz"),
            (r.goal_hz, "rates.goal_hz"),
            (r.telemetry_hz, "rates.telemetry_hz"),
            (r.heartbeat_hz, "rates.heartbeat_hz"),
        ] {
            need(
                v.is_finite() && v > 0.0 && v <= 1000.0,
                k,
                "must be in (0, 1000]",
            )?;
        }
        need(
            self.swarm.operator_system_id != self.swarm.coordinator_system_id,
            "swarm.operator_system_id",
            "must differ from swarm.coordinator_system_id",
        )?;
        let sw = &self.swarm;
        for (v, k) in [
            (sw.mission_radius_m, "swarm.mission_radius_m"),
            (sw.obstacle_radius_max_m, "swarm.obstacle_radius_max_m"),
        ] {
            need(v.is_finite() && v > 0.0, k, "must be > 0")?;
        }
        for (v, k) in [
            (sw.goal_margin_m, "swarm.goal_margin_m"),
            (sw.operator_goal_margin_m, "swarm.operator_goal_margin_m"),
        ] {
            need(v.is_finite() && v >= 0.0, k, "must be >= 0")?;
        }
        let t = &self.timeouts;
        for (v, k) in [
            (t.position_stale_s, "timeouts.position_stale_s"),
            (t.goal_stale_s, "timeouts.goal_stale_s"),
            (t.goal_hold_after_s, "timeouts.goal_hold_after_s"),
            (t.neighbour_stale_s, "timeouts.neighbour_stale_s"),
            (t.lost_neighbour_keep_s, "timeouts.lost_neighbour_keep_s"),
            (t.link_lost_s, "timeouts.link_lost_s"),
            (t.uav_lost_s, "timeouts.uav_lost_s"),
        ] {
            need(v.is_finite() && v > 0.0, k, "must be > 0")?;
        }
        need(
            t.goal_hold_after_s >= t.goal_stale_s,
            "timeouts.goal_hold_after_s",
            "must be >= goal_stale_s",
        )?;
        self.control
            .validate()
            .map_err(|e| (format!("control.{}", e.key), e.reason))?;
        self.limits
            .validate()
            .map_err(|e| (format!("limits.{}", e.key), e.reason))?;
        need(
            !self.uav.is_empty(),
            "uav",
            "at least one [[uav]] is required",
        )?;
        for (i, u) in self.uav.iter().enumerate() {
            need(
                u.id >= 1 && u.id <= 254,
                &format!("uav[{i}].id"),
                "must be in 1..=254 (MAVLink system ids)",
            )?;
            need(
                u.id != self.swarm.coordinator_system_id,
                &format!("uav[{i}].id"),
                "clashes with swarm.coordinator_system_id",
            )?;
            need(
                u.id != self.swarm.operator_system_id,
                &format!("uav[{i}].id"),
                "clashes with swarm.operator_system_id",
            )?;
            need(
                self.uav[..i].iter().all(|o| o.id != u.id),
                &format!("uav[{i}].id"),
                "duplicate id",
            )?;
            need(
                crate::fleet::config::link_ok(&u.link),
                &format!("uav[{i}].link"),
                "must be udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD",
            )?;
            need(
                u.local_origin_enu_m.iter().all(|c| c.is_finite()),
                &format!("uav[{i}].local_origin_enu_m"),
                "must be finite",
            )?;
            if let Some(a) = u.takeoff_alt_m {
                need(
                    a.is_finite() && a > 0.0,
                    &format!("uav[{i}].takeoff_alt_m"),
                    "must be > 0",
                )?;
            }
        }
        // The world and barrier follow the scenario rules.
        let scenario = crate::world::scenario::ScenarioFile {
            duration_s: 1.0,
            dt_s: 0.1,
            seed: 1,
            swarm: crate::world::scenario::SwarmSpec {
                n_uavs: self.uav.len(),
                launch_center: [0.0; 3],
                launch_side_m: None,
                launch_spacing_m: 1.5,
                substeps: 1,
            },
            barrier: self.barrier,
            control: self.control,
            limits: self.limits,
            lloyd: self.lloyd,
            formation: self.formation,
            noise: Default::default(),
            checks: Default::default(),
            buildings: self.buildings.clone(),
            obstacles: self.obstacles.clone(),
        };
        crate::world::scenario::validate(&scenario)
    }
}

/// True for connection strings of the forms the daemon accepts.
pub fn link_ok(s: &str) -> bool {
    let mut it = s.splitn(2, ':');
    let (Some(kind), Some(rest)) = (it.next(), it.next()) else {
        return false;
    };
    match kind {
        "udpin" | "udpout" | "tcpout" | "tcpin" => rest
            .rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok()),
        "serial" => rest
            .rsplit_once(':')
            .is_some_and(|(dev, baud)| !dev.is_empty() && baud.parse::<u32>().is_ok()),
        _ => false,
    }
}

fn parse_key(hex: &str) -> Option<[u8; 32]> {
    let hex = hex.trim();
    if hex.len() != 64 {
        return None;
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(key)
}

#[cfg(test)]
mod tests;
