//! How well each daemon of an `aviary sitl` run kept its deadlines, read from the summary lines
//! every daemon logs at shutdown (`control loop timing`, `control loop deadlines (scaled time)`,
//! see `uav::run::control_task`), for summary.json's `timing`. Pure: text in, figures out.
//!
//! The processes of a run share one machine; when it cannot run them all in (scaled) real time
//! the daemons' steps come late and their inputs wait, and the flight's figures say more about
//! the machine than the controller. Each daemon judges its own loop ([`crate::uav::deadline`]);
//! the run did not keep real time when any daemon judged itself overloaded.

use serde::{Deserialize, Serialize};

/// One daemon's timing over its run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DaemonTiming {
    pub id: u8,
    /// Control steps taken.
    pub steps: u64,
    /// Steps more than 2 control periods after the previous one.
    pub late_steps: u64,
    /// `late_steps / steps`.
    pub late_share: f64,
    /// The largest gap between two steps, ms of scaled time.
    pub worst_gap_ms: f64,
    /// The longest an input waited in the daemon's queues, ms of scaled time.
    pub worst_input_wait_ms: f64,
    /// Times the daemon judged its loop overloaded (and held).
    pub overloads: u64,
    /// The share of its period the loop spent computing, per mille, at the end.
    pub load_permille: u64,
}

/// Every daemon's timing and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StackTiming {
    pub daemons: Vec<DaemonTiming>,
    /// Daemons whose log has no timing summary (they did not shut down cleanly), ids.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<u8>,
    /// The largest late share of any daemon.
    pub worst_late_share: f64,
    /// The largest gap between two steps of any daemon, ms of scaled time.
    pub worst_gap_ms: f64,
    /// Overloads over all daemons.
    pub overloads: u64,
    /// No daemon judged itself overloaded, and every one reported.
    pub kept_real_time: bool,
}

/// The value of `key=` in a log line (up to the next space).
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let pat = format!(" {key}=");
    let at = line.find(&pat)? + pat.len();
    line[at..].split_whitespace().next()
}

/// The timing one daemon's log reports, if it logged its shutdown summary.
pub fn daemon_timing(id: u8, log: &str) -> Option<DaemonTiming> {
    let deadlines = log
        .lines()
        .rev()
        .find(|l| l.contains("control loop deadlines (scaled time)"))?;
    let steps: u64 = log
        .lines()
        .rev()
        .find(|l| l.contains("control loop timing"))
        .and_then(|l| field(l, "ticks")?.parse().ok())
        .unwrap_or(0);
    let num = |k: &str| field(deadlines, k).and_then(|v| v.parse::<f64>().ok());
    let late_steps = num("late_steps")? as u64;
    Some(DaemonTiming {
        id,
        steps,
        late_steps,
        late_share: if steps > 0 {
            late_steps as f64 / steps as f64
        } else {
            0.0
        },
        worst_gap_ms: num("worst_gap_ms")?,
        worst_input_wait_ms: num("worst_input_wait_ms")?,
        overloads: num("overloads")? as u64,
        load_permille: num("load_permille").unwrap_or(0.0) as u64,
    })
}

/// The run's timing from every daemon's log (`(id, text)`).
pub fn stack_timing<'a>(logs: impl IntoIterator<Item = (u8, &'a str)>) -> StackTiming {
    let mut daemons = Vec::new();
    let mut missing = Vec::new();
    for (id, text) in logs {
        match daemon_timing(id, text) {
            Some(t) => daemons.push(t),
            None => missing.push(id),
        }
    }
    let worst = |f: fn(&DaemonTiming) -> f64| daemons.iter().map(f).fold(0.0, f64::max);
    let overloads = daemons.iter().map(|d| d.overloads).sum();
    StackTiming {
        worst_late_share: worst(|d| d.late_share),
        worst_gap_ms: worst(|d| d.worst_gap_ms),
        overloads,
        kept_real_time: overloads == 0 && missing.is_empty(),
        daemons,
        missing,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "\
2026-12-20T21:30:36.672675Z  INFO control{uav=1}: aviary::uav::run::loop_stats: control loop timing ticks=6935 late=1307 max_gap_ms=19.7 rate_hz=223.50 wall_s=31.0
2026-12-20T21:30:36.672700Z  INFO control{uav=1}: aviary::uav::run::control_task: control loop deadlines (scaled time) late_steps=12 overloads=1 worst_gap_ms=310.5 worst_input_wait_ms=42.0 load_permille=37
2026-12-20T21:30:36.925753Z  INFO aviary::uav::run: uav daemon stopped uav=1
";

    #[test]
    fn the_shutdown_lines_give_the_figures_and_an_overload_fails_real_time() {
        let t = daemon_timing(1, LOG).unwrap();
        assert_eq!(
            (t.steps, t.late_steps, t.overloads, t.load_permille),
            (6935, 12, 1, 37)
        );
        assert!(
            (t.worst_gap_ms - 310.5).abs() < 1e-9 && (t.worst_input_wait_ms - 42.0).abs() < 1e-9
        );
        assert!((t.late_share - 12.0 / 6935.0).abs() < 1e-12);
        let clean = LOG.replace("overloads=1", "overloads=0");
        let s = stack_timing([(1, clean.as_str()), (2, clean.as_str())]);
        assert!(s.kept_real_time && s.missing.is_empty() && s.daemons.len() == 2);
        let s = stack_timing([(1, clean.as_str()), (2, LOG)]);
        assert!(!s.kept_real_time);
        assert_eq!(s.overloads, 1);
        assert!((s.worst_gap_ms - 310.5).abs() < 1e-9);
        // A daemon that never logged its summary (killed, crashed) is missing: not kept.
        let s = stack_timing([(1, clean.as_str()), (2, "starting\n")]);
        assert_eq!(s.missing, vec![2]);
        assert!(!s.kept_real_time);
    }
}
