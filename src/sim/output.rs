//! Writing a flight's outputs into `--out DIR`: trajectory.csv, summary.json and the plots.

use super::metrics::Summary;
use super::trajectory::Trajectory;
use crate::plot::{self, PlotInput};
use crate::world::scenario::Scenario;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Errors writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("plots: {0}")]
    Plot(#[from] plot::PlotError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes any serialisable value as pretty JSON.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| OutputError::Io {
        path: path.to_path_buf(),
        source: e.into(),
    })?;
    std::fs::write(path, text + "\n").map_err(io_err(path))
}

/// Times at which the plan view shows the formation: deployed, before and inside each gap, past
/// the obstacles, at the end. Chosen from where the swarm's centroid is.
pub fn snapshot_times(scn: &Scenario, traj: &Trajectory) -> Vec<f64> {
    let mut marks: Vec<f64> = Vec::new();
    if let Some((lo, hi)) = scn
        .buildings
        .iter()
        .map(|b| b.aabb_at(0.0))
        .map(|(mn, mx)| (mn.x, mx.x))
        .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    {
        marks.extend([lo - 8.0, (lo + hi) / 2.0, hi + 12.0]);
    }
    marks.extend(scn.obstacles.iter().map(|o| o.center0_enu_m.x));
    marks.sort_by(f64::total_cmp);
    let centroid_x = |s: &super::Sample| {
        s.pos_enu_m.iter().map(|p| p.x).sum::<f64>() / s.pos_enu_m.len().max(1) as f64
    };
    let mut times = vec![traj
        .samples
        .get(traj.samples.len() / 10)
        .map_or(0.0, |s| s.t_s)];
    for m in marks {
        if let Some(s) = traj.samples.iter().find(|s| centroid_x(s) >= m) {
            if times.iter().all(|t| (t - s.t_s).abs() > 5.0) {
                times.push(s.t_s);
            }
        }
    }
    if let Some(last) = traj.samples.last() {
        if times.iter().all(|t| (t - last.t_s).abs() > 5.0) {
            times.push(last.t_s);
        }
    }
    times.sort_by(f64::total_cmp);
    times.truncate(6);
    times
}

/// Writes trajectory.csv, summary.json and, unless `plots` is false, the plots. Returns the files.
pub fn write_flight(
    out: &Path,
    scn: &Scenario,
    traj: &Trajectory,
    summary: &Summary,
    plots: bool,
) -> Result<Vec<PathBuf>, OutputError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let csv = out.join("trajectory.csv");
    let file = std::fs::File::create(&csv).map_err(io_err(&csv))?;
    let mut w = BufWriter::new(file);
    traj.write_csv(&mut w).map_err(io_err(&csv))?;
    w.flush().map_err(io_err(&csv))?;
    let json = out.join("summary.json");
    write_json(&json, summary)?;
    let mut files = vec![csv, json];
    if plots {
        let times = snapshot_times(scn, traj);
        let title = scn.name();
        let input = PlotInput {
            traj,
            buildings: &scn.buildings,
            route: scn.route.waypoints(),
            obstacles: &scn.obstacles,
            snapshot_times_s: &times,
            three_d: scn.is_3d(),
            safety_radius_m: scn.file.control.safety_range_m,
            title: &title,
        };
        files.extend(plot::write_all(out, &input)?);
    }
    Ok(files)
}
