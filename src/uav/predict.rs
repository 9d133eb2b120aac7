//! Own-state prediction across the autopilot link's delay (a Smith predictor; pure, explicit
//! times).
//!
//! A fix measured at `t_m` is old by the downlink delay when it arrives, and a setpoint sent
//! now acts at the vehicle one uplink delay later. Acting on the fix as if it were current
//! closes the loop around the whole round trip: at 200 ms each way the formation law
//! oscillated by metres and two UAVs met at 0.41 m. So the daemon acts on the state predicted
//! for the time its setpoint will take effect: the fix carried on with its velocity, plus what
//! the accelerations already sent but not yet seen in the fix will do (each acts at the
//! vehicle `uplink_s` after it was sent). A zero-velocity hold's acceleration is unknown (the
//! autopilot brakes on its own): it counts as none.

use crate::control::UavState;
use crate::geom::Vec3;
use std::collections::VecDeque;

/// Seconds of sent commands kept (longer than any lead the daemon acts on).
pub const HISTORY_S: f64 = 3.0;

/// The commands sent, with their send times.
#[derive(Debug, Clone, Default)]
pub struct Predictor {
    /// (sent at, commanded acceleration; None for a zero-velocity hold).
    sent: VecDeque<(f64, Option<Vec3>)>,
}

impl Predictor {
    /// A setpoint went out at `t_s`.
    pub fn on_sent(&mut self, t_s: f64, accel_enu_mps2: Option<Vec3>) {
        while self.sent.front().is_some_and(|(t, _)| *t < t_s - HISTORY_S) {
            self.sent.pop_front();
        }
        let a = accel_enu_mps2.filter(|a| a.iter().all(|c| c.is_finite()));
        self.sent.push_back((t_s, a));
    }

    /// The acceleration acting at the vehicle at `tau` (the last command sent by
    /// `tau - uplink_s`).
    fn acting(&self, tau: f64, uplink_s: f64) -> Vec3 {
        self.sent
            .iter()
            .rev()
            .find(|(t, _)| *t + uplink_s <= tau)
            .and_then(|(_, a)| *a)
            .unwrap_or_else(Vec3::zeros)
    }

    /// The state at `t_s` of a vehicle measured as `state` at `meas_s`: carried on with its
    /// velocity and the commands acting at the vehicle in between. `t_s <= meas_s` returns the
    /// measurement.
    pub fn state_at(&self, meas_s: f64, state: UavState, t_s: f64, uplink_s: f64) -> UavState {
        let span = t_s - meas_s;
        if !(span > 0.0) || !span.is_finite() {
            return state;
        }
        // Piecewise-constant acceleration: breakpoints where a command starts acting.
        let mut cuts: Vec<f64> = self
            .sent
            .iter()
            .map(|(t, _)| t + uplink_s)
            .filter(|c| *c > meas_s && *c < t_s)
            .collect();
        cuts.push(t_s);
        let mut dv = Vec3::zeros();
        let mut dp = Vec3::zeros();
        let mut from = meas_s;
        for to in cuts {
            let a = self.acting(from, uplink_s);
            // Exact for constant a on [from, to], seen from t_s.
            dv += a * (to - from);
            dp += a * 0.5 * ((t_s - from).powi(2) - (t_s - to).powi(2));
            from = to;
        }
        UavState {
            pos_enu_m: state.pos_enu_m + state.vel_enu_mps * span + dp,
            vel_enu_mps: state.vel_enu_mps + dv,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(x: f64, vx: f64) -> UavState {
        UavState {
            pos_enu_m: Vec3::new(x, 0.0, 5.0),
            vel_enu_mps: Vec3::new(vx, 0.0, 0.0),
        }
    }

    #[test]
    fn without_commands_it_is_the_velocity_extrapolation() {
        let p = Predictor::default();
        let s = p.state_at(1.0, st(2.0, 1.5), 1.4, 0.2);
        assert!((s.pos_enu_m.x - 2.6).abs() < 1e-12);
        assert_eq!(s.vel_enu_mps, st(0.0, 1.5).vel_enu_mps);
        assert_eq!(p.state_at(1.0, st(2.0, 1.5), 0.9, 0.2), st(2.0, 1.5));
    }

    /// A double integrator driven by the commands with an uplink delay and measured with a
    /// downlink delay: the prediction matches the true state at the time the next command acts.
    #[test]
    fn it_recovers_the_state_a_delayed_double_integrator_will_have() {
        let (up, down, dt) = (0.2, 0.2, 0.02);
        let mut p = Predictor::default();
        // Truth history: (t, x, v), commands sent at each tick, a(t) = cmd(t - up).
        let mut hist: Vec<(f64, f64, f64)> = vec![(0.0, 0.0, 0.0)];
        let mut cmds: Vec<(f64, f64)> = Vec::new();
        let mut worst = 0.0f64;
        for k in 0..300 {
            let t = k as f64 * dt;
            // The fix that has arrived: measured at t - down.
            let meas_t = (t - down).max(0.0);
            let &(mt, mx, mv) = hist
                .iter()
                .rev()
                .find(|(ht, _, _)| *ht <= meas_t + 1e-9)
                .unwrap();
            let pred = p.state_at(mt, st(mx, mv), t + up, up);
            // A command schedule that changes often.
            let a = 3.0 * (t * 2.0).sin();
            p.on_sent(t, Some(Vec3::new(a, 0.0, 0.0)));
            cmds.push((t, a));
            // Advance the truth to t + dt (exact for piecewise-constant a).
            let (_, x, v) = *hist.last().unwrap();
            let acting = cmds
                .iter()
                .rev()
                .find(|(ct, _)| ct + up <= t + 1e-9)
                .map_or(0.0, |c| c.1);
            hist.push((t + dt, x + v * dt + 0.5 * acting * dt * dt, v + acting * dt));
            if t > 1.0 {
                // The true state at t + up, once the truth got there.
                let target = t + up;
                if let Some(&(_, tx, tv)) =
                    hist.iter().find(|(ht, _, _)| (*ht - target).abs() < 1e-9)
                {
                    worst =
                        worst.max((pred.pos_enu_m.x - tx).abs() + (pred.vel_enu_mps.x - tv).abs());
                }
            }
        }
        // The truth at t + up needs only commands sent by t, all known when predicting: the
        // prediction is exact up to rounding.
        assert!(worst < 1e-6, "worst {worst}");
    }

    #[test]
    fn holds_count_as_no_acceleration_and_old_commands_are_pruned() {
        let mut p = Predictor::default();
        p.on_sent(0.0, Some(Vec3::new(2.0, 0.0, 0.0)));
        p.on_sent(0.5, None);
        p.on_sent(0.6, Some(Vec3::new(f64::NAN, 0.0, 0.0)));
        // Measured at 0, predicted to 1 with no uplink delay: 2 m/s² for 0.5 s, then nothing.
        let s = p.state_at(0.0, st(0.0, 0.0), 1.0, 0.0);
        assert!((s.vel_enu_mps.x - 1.0).abs() < 1e-12);
        assert!(
            (s.pos_enu_m.x - (0.25 + 0.5)).abs() < 1e-12,
            "{}",
            s.pos_enu_m.x
        );
        p.on_sent(10.0, None);
        assert_eq!(p.sent.len(), 1);
    }
}
