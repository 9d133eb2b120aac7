//! Scaled time for the daemons: with `--time-scale K` the autopilot (sitl_mock, PX4 lockstep)
//! runs K times faster than the wall clock, so every period is divided by K in wall time and
//! `now_s` is K times the wall time elapsed.

use std::time::{Duration, Instant};

/// A monotonic clock that runs `scale` times faster than the wall clock.
#[derive(Debug, Clone, Copy)]
pub struct ScaledClock {
    start: Instant,
    scale: f64,
}

impl ScaledClock {
    /// A clock starting at 0 now. `scale` must be finite and > 0 (1 = real time).
    pub fn new(scale: f64) -> Self {
        assert!(scale.is_finite() && scale > 0.0, "time scale must be > 0");
        ScaledClock {
            start: Instant::now(),
            scale,
        }
    }

    /// The scale factor.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Scaled seconds since the clock started.
    pub fn now_s(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * self.scale
    }

    /// The wall-clock duration of `sim_s` scaled seconds (at least 1 ms, so timers stay sane).
    pub fn wall(&self, sim_s: f64) -> Duration {
        Duration::from_secs_f64((sim_s / self.scale).max(0.001))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_are_divided_by_the_scale() {
        let c = ScaledClock::new(5.0);
        assert_eq!(c.wall(1.0), Duration::from_millis(200));
        assert_eq!(c.wall(0.0), Duration::from_millis(1));
        assert!(c.now_s() >= 0.0);
    }
}
