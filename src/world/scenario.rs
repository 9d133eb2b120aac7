//! Scenario files: the TOML a user writes (DESIGN.md's keys plus the swarm, barrier and gains),
//! parsed strictly and validated once into typed values. Every error names the file and the key.

use crate::control::{ControlParams, Limits};
use crate::cvt::barrier::BarrierSpec;
use crate::cvt::{Density, LloydParams};
use crate::geom::Vec3;
use crate::world::{Obstacle, Shape};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A scenario file as written. Unknown keys anywhere are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Flight duration, s. Required.
    pub duration_s: f64,
    /// Sample period of the trajectory and of the coordinator, s. Required.
    pub dt_s: f64,
    /// Seed of the random start positions, the Lloyd sampling and the noise. Default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The swarm and its launch pad. Required.
    pub swarm: SwarmSpec,
    /// The barrier region the formation is deployed in. Required.
    pub barrier: BarrierSpec,
    /// Control gains; defaults from Table 2.
    #[serde(default)]
    pub control: ControlParams,
    /// Vehicle limits; defaults from PX4.
    #[serde(default)]
    pub limits: Limits,
    /// Probabilistic Lloyd constants (Table 1).
    #[serde(default)]
    pub lloyd: LloydParams,
    /// How the coordinator runs Lloyd.
    #[serde(default)]
    pub formation: FormationSpec,
    /// Simulated imperfections (Monte-Carlo runs).
    #[serde(default)]
    pub noise: NoiseSpec,
    /// Pass/fail thresholds.
    #[serde(default)]
    pub checks: ChecksSpec,
    /// Axis-aligned buildings.
    #[serde(default)]
    pub buildings: Vec<BuildingSpec>,
    /// Spheres and cylinders, static or moving.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

fn default_seed() -> u64 {
    1
}

/// `[swarm]`: how many UAVs and where they start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmSpec {
    /// Number of UAVs (ids 1..=N). Required.
    pub n_uavs: usize,
    /// Centre of the launch pad, fleet ENU metres. Default [0, 0, 0].
    #[serde(default)]
    pub launch_center: [f64; 3],
    /// Side of the square launch pad the start positions are drawn in, m. Default: large enough
    /// for N vehicles at the spacing.
    #[serde(default)]
    pub launch_side_m: Option<f64>,
    /// Smallest distance between two start positions, m. Default 1.5 (above r_s = 1, gap 10).
    #[serde(default = "default_spacing")]
    pub launch_spacing_m: f64,
    /// Control steps per sample (`dt_s / substeps` is the control period). Default 5 (50 Hz at
    /// dt = 0.1 s, the daemon's rate).
    #[serde(default = "default_substeps")]
    pub substeps: usize,
}

fn default_spacing() -> f64 {
    1.5
}
fn default_substeps() -> usize {
    5
}

/// `[formation]`: how the coordinator runs Lloyd on the barrier.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormationSpec {
    /// Lloyd iterations before the flight starts (initial deployment). Default 200.
    pub initial_iters: usize,
    /// Lloyd iterations per coordinator step (every `dt_s`). Default 1.
    pub iters_per_step: usize,
    /// Density rho over the barrier. Default uniform.
    pub density: Density,
}

impl Default for FormationSpec {
    fn default() -> Self {
        FormationSpec {
            initial_iters: 200,
            iters_per_step: 1,
            density: Density::Uniform,
        }
    }
}

/// `[noise]`: imperfections for Monte-Carlo runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSpec {
    /// Standard deviation of the position each UAV measures (its own and its neighbours'), m.
    /// Default 0.
    pub position_sigma_m: f64,
    /// Time constant of a first-order lag between the commanded and the actual acceleration, s.
    /// Default 0 (none).
    pub actuator_tau_s: f64,
}

/// `[checks]`: what a passing flight must show.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChecksSpec {
    /// Largest RMS distance of the UAVs to their CVT goals at the end, m. Default 0.25.
    pub formation_rms_max_m: f64,
    /// The swarm must end past every building (through the gap). Default true.
    pub require_past_buildings: bool,
}

impl Default for ChecksSpec {
    fn default() -> Self {
        ChecksSpec {
            formation_rms_max_m: 0.25,
            require_past_buildings: true,
        }
    }
}

/// `[[buildings]]`: an axis-aligned box, fleet ENU metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildingSpec {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// Obstacle shapes of `[[obstacles]]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    Sphere,
    Cylinder,
}

/// `[[obstacles]]`: a sphere or vertical cylinder, static or moving.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub shape: ShapeKind,
    /// Centre at t = 0 (cylinders: the middle of the axis), fleet ENU metres.
    pub center: [f64; 3],
    /// Radius, m (> 0).
    pub radius: f64,
    /// Cylinders only: height, m (> 0), spanning center.z +- height/2.
    #[serde(default)]
    pub height: Option<f64>,
    /// Velocity once moving, m/s. Default static.
    #[serde(default)]
    pub velocity: Option<[f64; 3]>,
    /// Start of the motion, s: center(t) = center + velocity * max(0, t - start_s). Default 0.
    #[serde(default)]
    pub start_s: Option<f64>,
}

/// A validated scenario, ready to fly.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Where it was read from (for messages and plots).
    pub source: PathBuf,
    pub file: ScenarioFile,
    pub buildings: Vec<Obstacle>,
    pub obstacles: Vec<Obstacle>,
}

/// Why a scenario could not be loaded. Displays as `FILE: KEY: what is wrong`.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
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
}

impl ScenarioError {
    /// The key the error is about (`<file>` for syntax and read errors).
    pub fn key(&self) -> &str {
        match self {
            ScenarioError::Io { .. } => "<file>",
            ScenarioError::Invalid { key, .. } => key,
        }
    }
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Scenario::parse(&text, path)
    }

    /// Parses and validates scenario text; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let invalid = |key: String, msg: String| ScenarioError::Invalid {
            path: path.to_path_buf(),
            key,
            msg,
        };
        let file: ScenarioFile = deserialize_toml(text).map_err(|(k, m)| invalid(k, m))?;
        validate(&file).map_err(|(k, m)| invalid(k, m))?;
        let buildings = buildings_from_specs(&file.buildings);
        let obstacles = obstacles_from_specs(&file.obstacles);
        Ok(Scenario {
            source: path.to_path_buf(),
            file,
            buildings,
            obstacles,
        })
    }

    /// The scenario's name: its file stem.
    pub fn name(&self) -> String {
        self.source
            .file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned())
    }

    /// True when the formation and avoidance are three-dimensional.
    pub fn is_3d(&self) -> bool {
        self.file.barrier.size[2] > 0.0
    }

    /// Number of UAVs.
    pub fn n_uavs(&self) -> usize {
        self.file.swarm.n_uavs
    }
}

/// `[[buildings]]` as obstacles: boxes with ids 1.. in file order (scenario and fleet files).
pub fn buildings_from_specs(specs: &[BuildingSpec]) -> Vec<Obstacle> {
    specs
        .iter()
        .enumerate()
        .map(|(i, b)| Obstacle::building(i as u32 + 1, Vec3::from(b.min), Vec3::from(b.max)))
        .collect()
}

/// `[[obstacles]]` as obstacles: ids 1.. in file order (scenario and fleet files).
pub fn obstacles_from_specs(specs: &[ObstacleSpec]) -> Vec<Obstacle> {
    specs
        .iter()
        .enumerate()
        .map(|(i, o)| Obstacle {
            id: i as u32 + 1,
            shape: match o.shape {
                ShapeKind::Sphere => Shape::Sphere { radius_m: o.radius },
                ShapeKind::Cylinder => Shape::Cylinder {
                    radius_m: o.radius,
                    height_m: o.height.unwrap_or(0.0),
                },
            },
            center0_enu_m: Vec3::from(o.center),
            vel_enu_mps: Vec3::from(o.velocity.unwrap_or([0.0; 3])),
            start_s: o.start_s.unwrap_or(0.0),
        })
        .collect()
}

/// Strict TOML deserialisation that reports the failing key path (`buildings[0].min`) and the line.
pub(crate) fn deserialize_toml<T: serde::de::DeserializeOwned>(
    text: &str,
) -> Result<T, (String, String)> {
    let de = toml::Deserializer::new(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        let inner = e.into_inner();
        let msg = inner.message().trim().to_string();
        let key = match (key.as_str(), missing_or_unknown(&msg)) {
            (".", Some(k)) => k,
            (_, Some(k)) => format!("{key}.{k}"),
            (".", None) => "<file>".to_string(),
            _ => key,
        };
        let at = inner
            .span()
            .map(|s| line_of(text, s.start))
            .map_or(String::new(), |l| format!(" (line {l})"));
        (key, format!("{msg}{at}"))
    })
}

/// Extracts the field named in serde's "missing field `x`" message (serde_path_to_error's path
/// stops at the parent table then; for unknown fields it already ends with the key).
fn missing_or_unknown(msg: &str) -> Option<String> {
    msg.strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next())
        .map(str::to_string)
}

fn line_of(text: &str, byte: usize) -> usize {
    text[..byte.min(text.len())].matches('\n').count() + 1
}

type Check = Result<(), (String, String)>;

fn need(ok: bool, key: impl Into<String>, msg: &str) -> Check {
    if ok {
        Ok(())
    } else {
        Err((key.into(), msg.to_string()))
    }
}

fn finite3(v: &[f64; 3], key: &str) -> Check {
    need(
        v.iter().all(|c| c.is_finite()),
        key,
        "must be three finite numbers",
    )
}

/// Checks every value once; the error is (key, reason).
pub(crate) fn validate(f: &ScenarioFile) -> Check {
    need(f.dt_s.is_finite() && f.dt_s > 0.0, "dt_s", "must be > 0")?;
    need(
        f.duration_s.is_finite() && f.duration_s > 0.0,
        "duration_s",
        "must be > 0",
    )?;
    need(
        f.duration_s / f.dt_s <= 1e7,
        "dt_s",
        "too many steps (duration_s / dt_s > 1e7)",
    )?;
    let s = &f.swarm;
    need(
        s.n_uavs >= 1 && s.n_uavs <= 10_000,
        "swarm.n_uavs",
        "must be in 1..=10000",
    )?;
    finite3(&s.launch_center, "swarm.launch_center")?;
    need(
        s.launch_spacing_m.is_finite() && s.launch_spacing_m > 0.0,
        "swarm.launch_spacing_m",
        "must be > 0",
    )?;
    if let Some(side) = s.launch_side_m {
        need(
            side.is_finite() && side > 0.0,
            "swarm.launch_side_m",
            "must be > 0",
        )?;
    }
    need(
        s.substeps >= 1 && s.substeps <= 1000,
        "swarm.substeps",
        "must be in 1..=1000",
    )?;
    let b = &f.barrier;
    finite3(&b.center, "barrier.center")?;
    finite3(&b.velocity, "barrier.velocity")?;
    need(
        b.size[0] > 0.0
            && b.size[1] > 0.0
            && b.size[2] >= 0.0
            && b.size.iter().all(|c| c.is_finite()),
        "barrier.size",
        "length and width must be > 0, height >= 0",
    )?;
    need(
        b.velocity[1] == 0.0 && b.velocity[2] == 0.0,
        "barrier.velocity",
        "the barrier travels along x: y and z must be 0",
    )?;
    need(
        b.start_s.is_finite() && b.start_s >= 0.0,
        "barrier.start_s",
        "must be >= 0",
    )?;
    need(
        b.margin_m.is_finite() && b.margin_m >= 0.0,
        "barrier.margin_m",
        "must be >= 0",
    )?;
    need(
        b.lookahead_m.is_finite() && b.lookahead_m >= 0.0,
        "barrier.lookahead_m",
        "must be >= 0",
    )?;
    need(
        b.resize_rate_mps.is_finite() && b.resize_rate_mps > 0.0,
        "barrier.resize_rate_mps",
        "must be > 0",
    )?;
    need(
        b.max_stretch.is_finite() && b.max_stretch >= 1.0,
        "barrier.max_stretch",
        "must be >= 1",
    )?;
    f.control
        .validate()
        .map_err(|e| (format!("control.{}", e.key), e.reason))?;
    f.limits
        .validate()
        .map_err(|e| (format!("limits.{}", e.key), e.reason))?;
    f.lloyd
        .validate()
        .map_err(|e| ("lloyd".to_string(), e.to_string()))?;
    f.formation
        .density
        .validate()
        .map_err(|e| ("formation.density".to_string(), e.to_string()))?;
    need(
        f.formation.iters_per_step <= 100,
        "formation.iters_per_step",
        "must be <= 100",
    )?;
    need(
        f.formation.initial_iters <= 100_000,
        "formation.initial_iters",
        "must be <= 100000",
    )?;
    let n = &f.noise;
    need(
        n.position_sigma_m.is_finite() && n.position_sigma_m >= 0.0,
        "noise.position_sigma_m",
        "must be >= 0",
    )?;
    need(
        n.actuator_tau_s.is_finite() && n.actuator_tau_s >= 0.0,
        "noise.actuator_tau_s",
        "must be >= 0",
    )?;
    need(
        f.checks.formation_rms_max_m.is_finite() && f.checks.formation_rms_max_m > 0.0,
        "checks.formation_rms_max_m",
        "must be > 0",
    )?;
    for (i, bd) in f.buildings.iter().enumerate() {
        finite3(&bd.min, &format!("buildings[{i}].min"))?;
        finite3(&bd.max, &format!("buildings[{i}].max"))?;
        need(
            (0..3).all(|k| bd.max[k] > bd.min[k]),
            format!("buildings[{i}].max"),
            "must exceed min on every axis",
        )?;
    }
    for (i, o) in f.obstacles.iter().enumerate() {
        let k = |name: &str| format!("obstacles[{i}].{name}");
        finite3(&o.center, &k("center"))?;
        need(
            o.radius.is_finite() && o.radius > 0.0,
            k("radius"),
            "must be > 0",
        )?;
        match (o.shape, o.height) {
            (ShapeKind::Cylinder, None) => {
                return Err((k("height"), "cylinders need a height".into()))
            }
            (ShapeKind::Cylinder, Some(h)) => {
                need(h.is_finite() && h > 0.0, k("height"), "must be > 0")?
            }
            (ShapeKind::Sphere, Some(_)) => {
                return Err((k("height"), "only cylinders have a height".into()))
            }
            (ShapeKind::Sphere, None) => {}
        }
        if let Some(v) = &o.velocity {
            finite3(v, &k("velocity"))?;
        }
        if let Some(t) = o.start_s {
            need(t.is_finite() && t >= 0.0, k("start_s"), "must be >= 0")?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
