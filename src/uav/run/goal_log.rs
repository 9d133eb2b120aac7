//! The daemon's flown-goal record (`aviary uav --goals-csv`): the formation target of every
//! control step once the mission clock runs, before the goal ramp, in the coordinator's goals
//! CSV format (`t,id,x,y,z,vx,vy,vz`, `t` the daemon's mission time), so `aviary sitl` can
//! check a formation without a coordinator and measure the goals around a hand-over. Written
//! through a [`crate::spool`]: the control loop never waits on the disk.

use crate::control::Goal;
use crate::spool::{Spool, SpoolOptions};
use std::io::Write;
use std::path::PathBuf;

/// How long the writer gathers rows before it writes them (a killed daemon loses at most
/// this much of its record).
const GATHER: std::time::Duration = std::time::Duration::from_secs(1);

/// Rows waiting for the writer at most, bytes (some 90 s of rows at 50 Hz).
const QUEUE_BYTES: usize = 256 * 1024;

/// The open record; a write error is logged once and ends the record (never the flight).
pub(super) struct GoalLog {
    spool: Spool,
    id: u8,
}

impl GoalLog {
    /// Creates `path` with its header and starts its writer (on the runtime's blocking
    /// threads), which ends, the file whole, once the log is dropped: await the handle. An
    /// error creating it is the caller's to report.
    pub fn create(
        path: PathBuf,
        id: u8,
    ) -> std::io::Result<(GoalLog, tokio::task::JoinHandle<std::io::Result<u64>>)> {
        let mut file = std::fs::File::create(&path)?;
        writeln!(file, "t,id,x,y,z,vx,vy,vz")?;
        let (spool, writer) = Spool::new(
            SpoolOptions {
                what: "goals csv",
                cap_bytes: u64::MAX,
                queue_bytes: QUEUE_BYTES,
                gather: Some(GATHER),
            },
            path.display().to_string(),
        );
        Ok((GoalLog { spool, id }, writer.spawn(file)))
    }

    /// One row: the target at mission time `mission_s`.
    pub fn write(&mut self, mission_s: f64, g: &Goal) {
        let (p, v) = (g.pos_enu_m, g.vel_enu_mps);
        self.spool.append(|b| {
            let _ = writeln!(
                b,
                "{mission_s:.3},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
                self.id, p.x, p.y, p.z, v.x, v.y, v.z
            );
        });
    }
}
