//! The fault-injection flags `aviary sitl` passes to its daemons and coordinator (hidden: for
//! test runs through the whole stack, not for flight).

use aviary::swarm::faults::NetFaults;
use std::time::Duration;

#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub struct SwarmFaultArgs {
    /// Test only: added latency on every swarm datagram received, ms of simulated time.
    #[arg(long, hide = true, default_value_t = 0.0, value_parser = non_negative_ms)]
    pub swarm_latency_ms: f64,
    /// Test only: extra latency drawn in [0, this], ms of simulated time.
    #[arg(long, hide = true, default_value_t = 0.0, value_parser = non_negative_ms)]
    pub swarm_jitter_ms: f64,
    /// Test only: probability of losing each swarm datagram received, 0..1.
    #[arg(long, hide = true, default_value_t = 0.0, value_parser = probability)]
    pub swarm_drop: f64,
}

impl SwarmFaultArgs {
    /// The faults in wall time at time scale `k`; None when nothing is injected.
    pub fn to_faults(self, k: f64) -> Option<NetFaults> {
        let wall = |ms: f64| Duration::from_secs_f64(ms / 1000.0 / k);
        let f = NetFaults {
            latency: wall(self.swarm_latency_ms),
            jitter: wall(self.swarm_jitter_ms),
            drop: self.swarm_drop,
        };
        (!f.is_none()).then_some(f)
    }
}

pub fn non_negative_ms(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=10_000.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?}: expected milliseconds in 0..=10000")),
    }
}

pub fn probability(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err(format!("{s:?}: expected a probability in 0..=1")),
    }
}

pub fn clock_offset_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.abs() <= 3600.0 => Ok(v),
        _ => Err(format!("{s:?}: expected seconds in -3600..=3600")),
    }
}
