//! Controller gains (the paper's Table 2 as defaults), the gaps the paper leaves open (docs/contracts.md), and
//! the vehicle limits applied after the sum (Eq. 25).

use serde::{Deserialize, Serialize};

/// Which obstacle-avoidance law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AvoidanceMode {
    /// No obstacle term (the paper's case 1, Eq. 26). The safety shell stays on.
    Off,
    /// Planar pigeon detection and avoidance in the x-y plane (Eq. 9-17).
    Planar,
    /// Nonplanar detection and avoidance with 3D rotations (Eq. 18-24).
    #[serde(rename = "3d")]
    ThreeD,
}

/// Gains and ranges of the control law. Defaults are the paper's Table 2 where it gives a value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlParams {
    /// `r_d`: detection range for neighbours and obstacles, m, (0, 100]. Default 2 (Table 2).
    /// Beyond 100 m every vehicle of a swarm sees every other: the law was not made for that.
    pub detection_range_m: f64,
    /// `r_s`: safety range, m, (0, `detection_range_m`). Default 1 (Table 2).
    pub safety_range_m: f64,
    /// `K_p` diagonal of the formation law (Eq. 6), 1/s^2, each in (0, 100]. Default [3, 3, 3]
    /// (Table 2). The gain bounds here are well above Table 2 and below where a 50 Hz loop
    /// (0.02 s step) goes unstable.
    pub kp: [f64; 3],
    /// `K_v` diagonal of the formation law (Eq. 6), 1/s, each in (0, 100]. Default [5, 5, 5]
    /// (Table 2).
    pub kv: [f64; 3],
    /// `k_c1` of the collision law (Eq. 7), m^3/s^2, (0, 1000]. Default 1.5: Table 2 gives none. With it
    /// the repulsion from one neighbour reaches the 5 m/s^2 horizontal limit at 1.45 m, so a
    /// braking UAV has 0.45 m left before `r_s`, enough to stop a 2 m/s closing speed at
    /// 2 x 5 m/s^2 (0.2 m) with margin for actuator lag.
    pub k_c1: f64,
    /// `k_c2` of the collision law (Eq. 7), 1/s, [0, 100]. Default 1: damps the closing speed of
    /// neighbours inside `r_d` as strongly as `k_o2` damps near obstacles.
    pub k_c2: f64,
    /// Largest magnitude of one repulsion term (neighbour or safety shell), m/s^2, (0, 1000].
    /// Default 20.
    /// Keeps Eq. 8 finite at and inside `r_s` (gap 2); well above every vehicle limit so the
    /// repulsion still wins after saturation.
    pub repulsion_max_mps2: f64,
    /// `k_v` diagonal of the planar/3D potential (Eq. 11), dimensionless, each in (0, 100].
    /// Default [0.1, 0.5, 0.1].
    pub k_v: [f64; 3],
    /// `k_r` of the rotational potential (Eq. 13, 20), 1/s^2, [0, 100]. Default 0.5 (Table 2).
    pub k_r: f64,
    /// `k_o1` of the obstacle law (Eq. 17), 1/s^2, [0, 100]. Default 5 (Table 2).
    pub k_o1: f64,
    /// `k_o2` velocity damping of the obstacle law (Eq. 17), 1/s, [0, 100]. Default 1 (Table 2). Applied
    /// once per UAV, and only while at least one obstacle is detected (gap 5): applied always it
    /// would fight the barrier's motion and leave a steady formation lag of `k_o2 v / K_p`.
    pub k_o2: f64,
    /// `theta_FOV`: half-angle of the field of view around the flight direction, degrees,
    /// (0, 180]. Default 60 (Table 2).
    pub fov_deg: f64,
    /// Obstacle avoidance law. Default `planar`.
    pub avoidance: AvoidanceMode,
    /// Safety shell range around every obstacle and building, m, (0, 100]. Default 1 (= `r_s`). Inside it an
    /// omnidirectional repulsion of the collision law's shape acts, whatever the field of view:
    /// the pigeon law only sees what lies ahead, the shell is what guarantees no contact.
    pub shell_range_m: f64,
    /// Gain of the safety shell, m^3/s^2 (as `k_c1`), [0, 1000]. Default 1.5.
    pub shell_gain: f64,
    /// Below this speed the flight direction is taken from the barrier velocity, m/s, [0, 100].
    /// Default 0.2.
    pub min_flight_speed_mps: f64,
}

impl Default for ControlParams {
    fn default() -> Self {
        ControlParams {
            detection_range_m: 2.0,
            safety_range_m: 1.0,
            kp: [3.0, 3.0, 3.0],
            kv: [5.0, 5.0, 5.0],
            k_c1: 1.5,
            k_c2: 1.0,
            repulsion_max_mps2: 20.0,
            k_v: [0.1, 0.5, 0.1],
            k_r: 0.5,
            k_o1: 5.0,
            k_o2: 1.0,
            fov_deg: 60.0,
            avoidance: AvoidanceMode::Planar,
            shell_range_m: 1.0,
            shell_gain: 1.5,
            min_flight_speed_mps: 0.2,
        }
    }
}

/// Acceleration and speed limits applied after the sum (gap 11). Defaults follow PX4's
/// multicopter position controller (MPC_ACC_HOR_MAX 5, MPC_ACC_UP_MAX 4, MPC_ACC_DOWN_MAX 3).
/// Every limit is in (0, 100] (m/s^2: 10 g; m/s: beyond any multicopter); the lag in [0, 1] s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Largest horizontal acceleration, m/s^2. Default 5.
    pub accel_hor_max_mps2: f64,
    /// Largest upward acceleration, m/s^2. Default 4.
    pub accel_up_max_mps2: f64,
    /// Largest downward acceleration, m/s^2. Default 3.
    pub accel_down_max_mps2: f64,
    /// Largest horizontal speed, m/s. Default 5.
    pub speed_hor_max_mps: f64,
    /// Largest climb rate, m/s. Default 3.
    pub speed_up_max_mps: f64,
    /// Largest descent rate, m/s. Default 1.5.
    pub speed_down_max_mps: f64,
    /// Time constant of the autopilot's response from commanded to achieved acceleration,
    /// modelled as a first-order lag, s, [0, 1]. Default 0.1: sitl_mock's (`DynParams::tau_s`),
    /// and the order of PX4's and ArduPilot's tilt response (PX4 `MC_ROLL_TC`/`MC_PITCH_TC` 0.2 s
    /// and ArduPilot `ATC_INPUT_TC` 0.15 s shape the attitude loop, which responds faster than
    /// those time constants suggest; set it to your airframe's measured value). The speed limits
    /// brake this early (`control/limits.rs::limit_speed`) so the *achieved* speed, not only the
    /// commanded one, stays within them. 0 trusts the vehicle to follow instantly (the
    /// one-step limiter). Larger values cost acceleration near the speed limits: the command
    /// along the velocity falls off linearly over the last `4 tau` times the acceleration limit
    /// below them (2 m/s horizontally at the defaults).
    pub accel_lag_tau_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            accel_hor_max_mps2: 5.0,
            accel_up_max_mps2: 4.0,
            accel_down_max_mps2: 3.0,
            speed_hor_max_mps: 5.0,
            speed_up_max_mps: 3.0,
            speed_down_max_mps: 1.5,
            accel_lag_tau_s: 0.1,
        }
    }
}

/// A parameter that failed validation: its key (as in the TOML) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct InvalidParam {
    pub key: String,
    pub reason: String,
}

fn check(ok: bool, key: &str, reason: &str) -> Result<(), InvalidParam> {
    if ok {
        Ok(())
    } else {
        Err(InvalidParam {
            key: key.to_string(),
            reason: reason.to_string(),
        })
    }
}

/// `v` in (0, hi] (NaN is not).
fn positive(v: f64, hi: f64, key: &str) -> Result<(), InvalidParam> {
    check(
        v > 0.0 && v <= hi,
        key,
        &format!("must be in (0, {hi}], got {v}"),
    )
}

/// `v` in [0, hi] (NaN is not).
fn non_negative(v: f64, hi: f64, key: &str) -> Result<(), InvalidParam> {
    check(
        v >= 0.0 && v <= hi,
        key,
        &format!("must be in [0, {hi}], got {v}"),
    )
}

/// Largest gain of the formation and avoidance laws (1/s, 1/s^2 or dimensionless).
const MAX_GAIN: f64 = 100.0;
/// Largest `k_c1`, `shell_gain` (m^3/s^2) and repulsion (m/s^2).
const MAX_REPULSION: f64 = 1000.0;
/// Largest range (detection, shell), m.
const MAX_RANGE_M: f64 = 100.0;
/// Largest acceleration limit, m/s^2, and speed limit, m/s.
const MAX_LIMIT: f64 = 100.0;
/// Largest acceleration lag the speed limits brake for, s: a multicopter slower than this does not
/// fly a 50 Hz acceleration loop.
const MAX_LAG_TAU_S: f64 = 1.0;

impl ControlParams {
    /// Checks ranges once at start; keys are relative to the `[control]` table.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        positive(self.detection_range_m, MAX_RANGE_M, "detection_range_m")?;
        positive(self.safety_range_m, MAX_RANGE_M, "safety_range_m")?;
        check(
            self.safety_range_m < self.detection_range_m,
            "safety_range_m",
            "must be smaller than detection_range_m",
        )?;
        for (k, v) in self.kp.iter().enumerate() {
            positive(*v, MAX_GAIN, &format!("kp[{k}]"))?;
        }
        for (k, v) in self.kv.iter().enumerate() {
            positive(*v, MAX_GAIN, &format!("kv[{k}]"))?;
        }
        for (k, v) in self.k_v.iter().enumerate() {
            positive(*v, MAX_GAIN, &format!("k_v[{k}]"))?;
        }
        positive(self.k_c1, MAX_REPULSION, "k_c1")?;
        non_negative(self.k_c2, MAX_GAIN, "k_c2")?;
        positive(self.repulsion_max_mps2, MAX_REPULSION, "repulsion_max_mps2")?;
        non_negative(self.k_r, MAX_GAIN, "k_r")?;
        non_negative(self.k_o1, MAX_GAIN, "k_o1")?;
        non_negative(self.k_o2, MAX_GAIN, "k_o2")?;
        check(
            self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg <= 180.0,
            "fov_deg",
            "must be in (0, 180]",
        )?;
        positive(self.shell_range_m, MAX_RANGE_M, "shell_range_m")?;
        non_negative(self.shell_gain, MAX_REPULSION, "shell_gain")?;
        non_negative(self.min_flight_speed_mps, MAX_LIMIT, "min_flight_speed_mps")?;
        Ok(())
    }
}

impl Limits {
    /// Checks ranges once at start; keys are relative to the `[limits]` table.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        positive(self.accel_hor_max_mps2, MAX_LIMIT, "accel_hor_max_mps2")?;
        positive(self.accel_up_max_mps2, MAX_LIMIT, "accel_up_max_mps2")?;
        positive(self.accel_down_max_mps2, MAX_LIMIT, "accel_down_max_mps2")?;
        positive(self.speed_hor_max_mps, MAX_LIMIT, "speed_hor_max_mps")?;
        positive(self.speed_up_max_mps, MAX_LIMIT, "speed_up_max_mps")?;
        positive(self.speed_down_max_mps, MAX_LIMIT, "speed_down_max_mps")?;
        non_negative(self.accel_lag_tau_s, MAX_LAG_TAU_S, "accel_lag_tau_s")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_table_2_and_valid() {
        let p = ControlParams::default();
        assert_eq!(p.detection_range_m, 2.0);
        assert_eq!(p.safety_range_m, 1.0);
        assert_eq!(p.kp, [3.0; 3]);
        assert_eq!(p.kv, [5.0; 3]);
        assert_eq!(p.k_v, [0.1, 0.5, 0.1]);
        assert_eq!((p.k_r, p.k_o1, p.k_o2, p.fov_deg), (0.5, 5.0, 1.0, 60.0));
        p.validate().unwrap();
        Limits::default().validate().unwrap();
    }

    #[test]
    fn validation_names_the_key() {
        let p = ControlParams {
            safety_range_m: 3.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "safety_range_m");
        let p = ControlParams {
            kv: [5.0, -1.0, 5.0],
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "kv[1]");
        let l = Limits {
            speed_up_max_mps: f64::NAN,
            ..Default::default()
        };
        assert_eq!(l.validate().unwrap_err().key, "speed_up_max_mps");
    }

    /// 1e300 passed `is_finite() && > 0` and was flown; every gain and limit has an upper bound.
    #[test]
    fn huge_values_are_refused() {
        for (p, key) in [
            (
                ControlParams {
                    k_c1: 1e300,
                    ..Default::default()
                },
                "k_c1",
            ),
            (
                ControlParams {
                    kp: [3.0, 1e300, 3.0],
                    ..Default::default()
                },
                "kp[1]",
            ),
            (
                ControlParams {
                    k_o2: 1e300,
                    ..Default::default()
                },
                "k_o2",
            ),
            (
                ControlParams {
                    detection_range_m: 1e300,
                    ..Default::default()
                },
                "detection_range_m",
            ),
            (
                ControlParams {
                    min_flight_speed_mps: f64::INFINITY,
                    ..Default::default()
                },
                "min_flight_speed_mps",
            ),
        ] {
            assert_eq!(p.validate().unwrap_err().key, key);
        }
        let l = Limits {
            accel_hor_max_mps2: 1e300,
            ..Default::default()
        };
        assert_eq!(l.validate().unwrap_err().key, "accel_hor_max_mps2");
        // The bounds themselves are accepted.
        let p = ControlParams {
            kp: [100.0; 3],
            k_c1: 1000.0,
            ..Default::default()
        };
        p.validate().unwrap();
    }
}
