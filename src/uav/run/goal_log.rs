//! The daemon's flown-goal record (`aviary uav --goals-csv`): the formation target of every
//! control step once the mission clock runs, before the goal ramp, in the coordinator's goals
//! CSV format (`t,id,x,y,z,vx,vy,vz`, `t` the daemon's mission time), so `aviary sitl` can
//! check a formation without a coordinator and measure the goals around a hand-over.

use crate::control::Goal;
use std::io::Write;
use std::path::PathBuf;
use tracing::error;

/// The open record; a write error is logged once and ends the record (never the flight).
pub(super) struct GoalLog {
    path: PathBuf,
    w: Option<std::io::BufWriter<std::fs::File>>,
    id: u8,
}

impl GoalLog {
    /// Creates `path` with its header; an error there is the caller's to report.
    pub fn create(path: PathBuf, id: u8) -> std::io::Result<GoalLog> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&path)?);
        writeln!(w, "t,id,x,y,z,vx,vy,vz")?;
        Ok(GoalLog {
            path,
            w: Some(w),
            id,
        })
    }

    /// One row: the target at mission time `mission_s`.
    pub fn write(&mut self, mission_s: f64, g: &Goal) {
        let (p, v) = (g.pos_enu_m, g.vel_enu_mps);
        let r = self.w.as_mut().map(|w| {
            writeln!(
                w,
                "{mission_s:.3},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
                self.id, p.x, p.y, p.z, v.x, v.y, v.z
            )
        });
        if let Some(Err(e)) = r {
            self.fail(e);
        }
    }

    pub fn flush(&mut self) {
        if let Some(Err(e)) = self.w.as_mut().map(|w| w.flush()) {
            self.fail(e);
        }
    }

    fn fail(&mut self, e: std::io::Error) {
        error!(path = %self.path.display(), error = %e, "goals csv: write failed; no more rows");
        self.w = None;
    }
}
