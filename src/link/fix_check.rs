//! Plausibility of the vehicle's own telemetry (pure): a fix is taken only when its speed is
//! physically possible and it follows from the fix before it by the motion both report. A fix
//! that jumps (a forged GLOBAL_POSITION_INT, a GPS glitch, an EKF reset) is refused; a new,
//! self-consistent stream is adopted only after it has been consistent on its own for
//! [`REANCHOR_S`] of autopilot time. Two streams interleaved (a forger beside the real
//! autopilot) are never consistent for that long, so neither is taken: the daemon's
//! position-stale failsafe then holds the vehicle on the autopilot's own estimate.

use crate::control::Limits;
use crate::geom::Vec3;

/// Seconds of autopilot time a new stream must be self-consistent before it replaces the
/// last accepted one (with at least [`REANCHOR_FIXES`] fixes).
pub const REANCHOR_S: f64 = 1.0;
/// Fixes a new stream must hold before it is adopted.
pub const REANCHOR_FIXES: u32 = 5;

/// The bounds a fix is checked against, from the fleet's `[limits]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixBounds {
    /// Largest believable horizontal speed, m/s: twice `limits.speed_hor_max_mps` plus 2 m/s
    /// (a vehicle overshoots its limit in a gust, never by that much).
    pub speed_hor_max_mps: f64,
    /// Largest believable vertical speed, m/s: twice the larger of the up and down limits
    /// plus 2 m/s.
    pub speed_vert_max_mps: f64,
    /// Largest believable acceleration, m/s²: twice the largest configured acceleration plus
    /// 5 m/s² (gusts, the autopilot's own attitude transients).
    pub accel_max_mps2: f64,
    /// Position slack between two fixes, m: quantisation, estimator corrections (1 m).
    pub pos_slack_m: f64,
    /// Velocity slack between two fixes, m/s (0.5 m/s).
    pub vel_slack_mps: f64,
}

impl FixBounds {
    /// Bounds from the configured speed and acceleration limits.
    pub fn from_limits(l: &Limits) -> Self {
        FixBounds {
            speed_hor_max_mps: 2.0 * l.speed_hor_max_mps + 2.0,
            speed_vert_max_mps: 2.0 * l.speed_up_max_mps.max(l.speed_down_max_mps) + 2.0,
            accel_max_mps2: 2.0
                * l.accel_hor_max_mps2
                    .max(l.accel_up_max_mps2)
                    .max(l.accel_down_max_mps2)
                + 5.0,
            pos_slack_m: 1.0,
            vel_slack_mps: 0.5,
        }
    }
}

/// What a fix was judged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixVerdict {
    /// Consistent with the last accepted fix: use it.
    Accepted,
    /// A new self-consistent stream replaced the old one (after a reset or a glitch).
    Reanchored,
    /// Not finite, or a speed no vehicle of this fleet flies.
    ImplausibleSpeed,
    /// Does not follow from the previous fix (a jump in position or velocity, or time going
    /// backwards).
    Jump,
    /// The same autopilot time as the previous fix with other values, or an older time.
    OutOfOrder,
}

impl FixVerdict {
    /// True when the fix may be used.
    pub fn usable(self) -> bool {
        matches!(self, FixVerdict::Accepted | FixVerdict::Reanchored)
    }
}

/// One fix as the check sees it: fleet ENU, autopilot time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub pos_enu_m: Vec3,
    pub vel_enu_mps: Vec3,
}

/// The check's state: the last accepted fix and the stream being watched.
#[derive(Debug, Clone)]
pub struct FixCheck {
    bounds: FixBounds,
    accepted: Option<Sample>,
    /// The last fix received (accepted or not) and since when its stream has been consistent.
    prev: Option<Sample>,
    /// What `prev` was judged (a repeat of it gets the same verdict).
    prev_verdict: FixVerdict,
    chain_since_s: f64,
    chain_len: u32,
}

impl FixCheck {
    pub fn new(bounds: FixBounds) -> Self {
        FixCheck {
            bounds,
            accepted: None,
            prev: None,
            prev_verdict: FixVerdict::Jump,
            chain_since_s: 0.0,
            chain_len: 0,
        }
    }

    /// Judges `s` and updates the state.
    pub fn check(&mut self, s: Sample) -> FixVerdict {
        let b = &self.bounds;
        let finite = s.t_s.is_finite()
            && s.pos_enu_m.iter().all(|c| c.is_finite())
            && s.vel_enu_mps.iter().all(|c| c.is_finite());
        if !finite
            || s.vel_enu_mps.xy().norm() > b.speed_hor_max_mps
            || s.vel_enu_mps.z.abs() > b.speed_vert_max_mps
        {
            return FixVerdict::ImplausibleSpeed;
        }
        // The stream this fix belongs to.
        let follows_prev = self.prev.map(|p| self.follows(&p, &s));
        match follows_prev {
            Some(Follows::Yes) => self.chain_len += 1,
            // A repeat (telemetry sent twice): judged as the first one was.
            Some(Follows::Same) => {
                return if self.prev_verdict.usable() {
                    FixVerdict::Accepted
                } else {
                    self.prev_verdict
                }
            }
            // Older than the previous fix, or not following it: a new stream starts here
            // (whether it may be used is decided against the last accepted fix below; a
            // forger's future timestamp must not make the real stream out of order).
            Some(Follows::Older) | Some(Follows::No) | None => {
                self.chain_since_s = s.t_s;
                self.chain_len = 1;
            }
        }
        self.prev = Some(s);
        let verdict = match self.accepted.map(|a| self.follows(&a, &s)) {
            None => FixVerdict::Accepted,
            Some(Follows::Yes) | Some(Follows::Same) => FixVerdict::Accepted,
            Some(Follows::No) | Some(Follows::Older)
                if self.chain_len >= REANCHOR_FIXES && s.t_s - self.chain_since_s >= REANCHOR_S =>
            {
                FixVerdict::Reanchored
            }
            Some(Follows::Older) => FixVerdict::OutOfOrder,
            Some(Follows::No) => FixVerdict::Jump,
        };
        if verdict.usable() {
            self.accepted = Some(s);
        }
        self.prev_verdict = verdict;
        verdict
    }

    /// Does `b` follow from `a` by the motion both report?
    fn follows(&self, a: &Sample, b: &Sample) -> Follows {
        let dt = b.t_s - a.t_s;
        if dt == 0.0 {
            return if a == b { Follows::Same } else { Follows::No };
        }
        if dt < 0.0 {
            return Follows::Older;
        }
        let bd = &self.bounds;
        let predicted = a.pos_enu_m + (a.vel_enu_mps + b.vel_enu_mps) * (0.5 * dt);
        let pos_err = (b.pos_enu_m - predicted).norm();
        let vel_err = (b.vel_enu_mps - a.vel_enu_mps).norm();
        if pos_err <= bd.pos_slack_m + bd.accel_max_mps2 * dt * dt
            && vel_err <= bd.vel_slack_mps + bd.accel_max_mps2 * dt
        {
            Follows::Yes
        } else {
            Follows::No
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Follows {
    Yes,
    Same,
    Older,
    No,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds() -> FixBounds {
        FixBounds::from_limits(&Limits::default())
    }

    fn s(t: f64, x: f64, vx: f64) -> Sample {
        Sample {
            t_s: t,
            pos_enu_m: Vec3::new(x, 0.0, 5.0),
            vel_enu_mps: Vec3::new(vx, 0.0, 0.0),
        }
    }

    #[test]
    fn bounds_follow_the_px4_defaults() {
        let b = bounds();
        assert_eq!(b.speed_hor_max_mps, 12.0);
        assert_eq!(b.speed_vert_max_mps, 8.0);
        assert_eq!(b.accel_max_mps2, 15.0);
    }

    #[test]
    fn a_smooth_flight_is_accepted_fix_after_fix() {
        let mut c = FixCheck::new(bounds());
        // Accelerating at 4 m/s² from rest, 50 Hz.
        for k in 0..200 {
            let t = k as f64 * 0.02;
            let v = (4.0 * t).min(5.0);
            let x = if 4.0 * t <= 5.0 {
                2.0 * t * t
            } else {
                3.125 + 5.0 * (t - 1.25)
            };
            assert_eq!(c.check(s(t, x, v)), FixVerdict::Accepted, "t {t}");
        }
    }

    #[test]
    fn speeds_past_the_bounds_and_non_finite_fixes_are_refused() {
        let mut c = FixCheck::new(bounds());
        assert_eq!(c.check(s(0.0, 0.0, 12.5)), FixVerdict::ImplausibleSpeed);
        let mut up = s(0.0, 0.0, 0.0);
        up.vel_enu_mps.z = -8.5;
        assert_eq!(c.check(up), FixVerdict::ImplausibleSpeed);
        assert_eq!(c.check(s(0.0, f64::NAN, 0.0)), FixVerdict::ImplausibleSpeed);
        // Just inside is fine.
        assert_eq!(c.check(s(0.0, 0.0, 11.9)), FixVerdict::Accepted);
    }

    #[test]
    fn a_forged_fix_beside_the_real_stream_is_refused_and_the_real_one_goes_on() {
        let mut c = FixCheck::new(bounds());
        for k in 0..50 {
            let t = k as f64 * 0.02;
            assert!(c.check(s(t, 1.0 * t, 1.0)).usable());
        }
        // A forger claims the vehicle is 5 m back and still (the climb attack: v = 0).
        assert_eq!(c.check(s(1.001, -4.0, 0.0)), FixVerdict::Jump);
        // Sent twice, still refused.
        assert_eq!(c.check(s(1.001, -4.0, 0.0)), FixVerdict::Jump);
        // The real stream continues and is accepted.
        assert_eq!(c.check(s(1.02, 1.02, 1.0)), FixVerdict::Accepted);
    }

    #[test]
    fn two_interleaved_streams_are_never_adopted() {
        let mut c = FixCheck::new(bounds());
        for k in 0..50 {
            let t = k as f64 * 0.02;
            assert!(c.check(s(t, t, 1.0)).usable());
        }
        // From t = 1 s a forger interleaves a consistent stream of its own 10 m away, at 4x
        // the rate: from then on nothing may be adopted for good from the forger.
        let mut forged_taken = 0;
        for k in 0..500 {
            let t = 1.0 + k as f64 * 0.005;
            let v = c.check(s(t, 10.0 + t, 1.0));
            if v.usable() {
                forged_taken += 1;
            }
            if k % 4 == 0 {
                c.check(s(t + 0.001, t + 0.001, 1.0));
            }
        }
        assert_eq!(forged_taken, 0);
    }

    #[test]
    fn a_reset_is_adopted_after_a_second_of_consistent_fixes() {
        let mut c = FixCheck::new(bounds());
        for k in 0..50 {
            let t = k as f64 * 0.02;
            assert!(c.check(s(t, 0.0, 0.0)).usable());
        }
        // The estimator jumps 20 m and stays there.
        let mut verdicts = Vec::new();
        for k in 0..80 {
            let t = 1.0 + k as f64 * 0.02;
            verdicts.push(c.check(s(t, 20.0, 0.0)));
        }
        let first_ok = verdicts.iter().position(|v| v.usable()).unwrap();
        assert_eq!(verdicts[first_ok], FixVerdict::Reanchored);
        // 1 s of the new stream at 50 Hz: index 50.
        assert_eq!(first_ok, 50);
        assert!(verdicts[..first_ok].iter().all(|v| *v == FixVerdict::Jump));
        assert!(verdicts[first_ok + 1..]
            .iter()
            .all(|v| *v == FixVerdict::Accepted));
    }

    #[test]
    fn time_going_back_is_out_of_order_and_duplicates_pass() {
        let mut c = FixCheck::new(bounds());
        assert!(c.check(s(1.0, 0.0, 0.0)).usable());
        assert_eq!(c.check(s(1.0, 0.0, 0.0)), FixVerdict::Accepted);
        assert_eq!(c.check(s(0.5, 0.0, 0.0)), FixVerdict::OutOfOrder);
        assert_eq!(c.check(s(1.02, 0.0, 0.0)), FixVerdict::Accepted);
    }

    #[test]
    fn after_a_long_silence_the_bound_widens_with_the_gap() {
        let mut c = FixCheck::new(bounds());
        assert!(c.check(s(0.0, 0.0, 1.0)).usable());
        // 3 s of link cut: 3 m flown plus a 10 m deviation is within 15 m/s² * 9 s².
        assert_eq!(c.check(s(3.0, 13.0, 1.0)), FixVerdict::Accepted);
    }
}
