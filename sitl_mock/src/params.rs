//! The parameter table of each mock autopilot and its MAVLink wire encoding.
//!
//! The parameters that change the mock's behaviour are listed (see [`Tuning`]), and the failsafe
//! and limit parameters `aviary preflight` judges, with PX4's (v1.14) and ArduPilot Copter's
//! (4.5) real defaults and ranges: PX4 COM_RCL_EXCEPT, MPC_ACC_HOR; ArduPilot FS_THR_ENABLE,
//! FS_GCS_ENABLE, FS_EKF_ACTION, FS_OPTIONS (read and set like the others; the mock does not
//! model RC, a GCS or the EKF, and its dynamics take the acceleration limit from MPC_ACC_HOR_MAX
//! and a fixed 9 m/s^2 for ArduPilot, so these change nothing it does). A ground station that
//! lists or reads parameters gets a complete, consistent answer and does not hang.
//! PX4 encodes INT32 parameters byte-wise into PARAM_VALUE's float (MAV_PROTOCOL_CAPABILITY_
//! PARAM_ENCODE_BYTEWISE); ArduPilot casts them (PARAM_ENCODE_C_CAST). On PARAM_SET of a PX4
//! INT32 parameter the mock accepts both: a value whose bits are a small integer (a denormal
//! float) is read byte-wise, anything else as a cast, so naive clients work too.
//!
//! Both tables also hold the mock's own fault controls, named like ArduPilot SITL's `SIM_*`
//! parameters (a real autopilot has no such parameter and refuses the PARAM_SET):
//! - `SIM_LINK_CUT_S` (float, s, 0..=3600, reads 0): set to `d > 0`, the vehicle's link is cut
//!   for `d` simulated seconds from now — every datagram dropped, both ways, to and from every
//!   client — then restored. The PARAM_VALUE answer to the PARAM_SET goes out just before the
//!   cut starts; the parameter reads 0 again afterwards (a trigger, not a setting).

use crate::modes::AutopilotKind;
use mavlink::dialects::ardupilotmega::MavParamType;

/// Storage type of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// 32-bit integer.
    Int32,
    /// 32-bit float.
    Real32,
}

/// One parameter: name, value and accepted range.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// Name, at most 16 characters.
    pub name: &'static str,
    /// Current value (integers stored exactly).
    pub value: f64,
    /// Storage type.
    pub kind: ParamKind,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
}

/// Why a PARAM_SET was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("no parameter named {0:?}")]
    Unknown(String),
    #[error("value {value} for {name} outside [{min}, {max}]")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// The values the mock's behaviour depends on, derived from the parameter table (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// PX4 COM_OF_LOSS_T: offboard setpoint loss timeout, s.
    pub offboard_loss_s: f64,
    /// PX4 COM_OBL_RC_ACT: action on offboard loss (0-2,5 hold, 3 return, 4 land, 6-7 terminate).
    pub offboard_loss_action: i32,
    /// ArduPilot GUID_TIMEOUT: stop after this long without a velocity/acceleration target, s.
    pub guided_timeout_s: f64,
    /// Horizontal acceleration limit, m/s^2.
    pub max_acc_hor: f64,
    /// Tilt limit, degrees.
    pub max_tilt_deg: f64,
    /// Horizontal speed limit of the position controller, m/s.
    pub max_speed_hor: f64,
    /// Climb-rate limit, m/s.
    pub max_speed_up: f64,
    /// Descent-rate limit, m/s.
    pub max_speed_down: f64,
    /// Landing descent rate, m/s.
    pub land_speed: f64,
    /// Default takeoff altitude above home, m.
    pub takeoff_alt: f64,
    /// Auto-disarm when armed on the ground without taking off for this long, s (0 = never).
    pub disarm_preflight_s: f64,
    /// Disarm this long after touching down in a landing, s.
    pub disarm_land_s: f64,
}

/// The runtime link-cut trigger (see the module documentation).
pub const SIM_LINK_CUT_S: &str = "SIM_LINK_CUT_S";
/// Longest link cut one PARAM_SET may ask for, s.
pub const SIM_LINK_CUT_MAX_S: f64 = 3600.0;

/// A vehicle's parameter table.
#[derive(Debug, Clone)]
pub struct Params {
    kind: AutopilotKind,
    list: Vec<Param>,
}

fn p(name: &'static str, value: f64, kind: ParamKind, min: f64, max: f64) -> Param {
    Param {
        name,
        value,
        kind,
        min,
        max,
    }
}

impl Params {
    /// The default table of `kind` for system id `sysid`.
    pub fn new(kind: AutopilotKind, sysid: u8) -> Self {
        use ParamKind::*;
        let list = match kind {
            AutopilotKind::Px4 => vec![
                p("COM_OF_LOSS_T", 1.0, Real32, 0.0, 60.0),
                p("COM_OBL_RC_ACT", 0.0, Int32, 0.0, 7.0),
                // Bitmask: 1 Mission, 2 Hold, 4 Offboard keep flying on RC loss.
                p("COM_RCL_EXCEPT", 0.0, Int32, 0.0, 7.0),
                p("COM_DISARM_PRFLT", 10.0, Real32, -1.0, 20.0),
                p("COM_DISARM_LAND", 2.0, Real32, -1.0, 20.0),
                p("MAV_SYS_ID", sysid as f64, Int32, 1.0, 254.0),
                p("MIS_TAKEOFF_ALT", 2.5, Real32, 0.0, 100.0),
                p("MPC_ACC_HOR", 3.0, Real32, 2.0, 15.0),
                p("MPC_ACC_HOR_MAX", 5.0, Real32, 2.0, 15.0),
                p("MPC_ACC_UP_MAX", 4.0, Real32, 1.0, 15.0),
                p("MPC_ACC_DOWN_MAX", 3.0, Real32, 1.0, 15.0),
                p("MPC_TILTMAX_AIR", 45.0, Real32, 20.0, 89.0),
                p("MPC_XY_VEL_MAX", 12.0, Real32, 0.0, 20.0),
                p("MPC_Z_VEL_MAX_UP", 3.0, Real32, 0.5, 8.0),
                p("MPC_Z_VEL_MAX_DN", 1.5, Real32, 0.5, 4.0),
                p("MPC_LAND_SPEED", 0.7, Real32, 0.6, 4.0),
                p(SIM_LINK_CUT_S, 0.0, Real32, 0.0, SIM_LINK_CUT_MAX_S),
            ],
            AutopilotKind::ArduPilot => vec![
                p("ANGLE_MAX", 3000.0, Int32, 1000.0, 8000.0),
                p("DISARM_DELAY", 10.0, Int32, 0.0, 127.0),
                // 1 Land, 2 AltHold, 3 Land even in Stabilize.
                p("FS_EKF_ACTION", 1.0, Int32, 1.0, 3.0),
                // 0 off, 1 RTL, 2 (deprecated), 3 SmartRTL or RTL, 4 SmartRTL or Land, 5 Land,
                // 6 DO_LAND_START or RTL, 7 Brake or Land.
                p("FS_GCS_ENABLE", 0.0, Int32, 0.0, 7.0),
                // Bitmask; 4 = continue in GUIDED on RC failsafe.
                p("FS_OPTIONS", 0.0, Int32, 0.0, 63.0),
                // As FS_GCS_ENABLE, for RC (throttle) loss; 3 Land.
                p("FS_THR_ENABLE", 1.0, Int32, 0.0, 7.0),
                p("GUID_TIMEOUT", 3.0, Real32, 0.1, 5.0),
                p("LAND_SPEED", 50.0, Int32, 30.0, 200.0),
                p("PILOT_TKOFF_ALT", 0.0, Real32, 0.0, 1000.0),
                p(SIM_LINK_CUT_S, 0.0, Real32, 0.0, SIM_LINK_CUT_MAX_S),
                p("SYSID_THISMAV", sysid as f64, Int32, 1.0, 255.0),
                p("WPNAV_ACCEL", 250.0, Real32, 50.0, 500.0),
                p("WPNAV_SPEED", 1000.0, Real32, 20.0, 2000.0),
                p("WPNAV_SPEED_DN", 150.0, Real32, 10.0, 500.0),
                p("WPNAV_SPEED_UP", 250.0, Real32, 10.0, 1000.0),
            ],
        };
        Self { kind, list }
    }

    /// All parameters in index order.
    pub fn list(&self) -> &[Param] {
        &self.list
    }

    /// Index of `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.list.iter().position(|p| p.name == name)
    }

    /// Value of `name` (panics on a name not in the table: a programming error).
    pub fn get(&self, name: &str) -> f64 {
        match self.index_of(name) {
            Some(i) => self.list[i].value,
            None => panic!("parameter {name} not in the table"),
        }
    }

    /// Sets `name` from a PARAM_SET value as it came off the wire; returns its index.
    pub fn set_from_wire(&mut self, name: &str, wire: f32) -> Result<usize, ParamError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let par = &mut self.list[i];
        let value = match (self.kind, par.kind) {
            (AutopilotKind::Px4, ParamKind::Int32) => {
                let bits = wire.to_bits() as i32;
                if wire.is_subnormal() || bits == 0 || (bits < 0 && bits > -(1 << 23)) {
                    bits as f64
                } else {
                    (wire as f64).round()
                }
            }
            (_, ParamKind::Int32) => (wire as f64).round(),
            (_, ParamKind::Real32) => wire as f64,
        };
        if !(value >= par.min && value <= par.max) {
            return Err(ParamError::OutOfRange {
                name: par.name,
                value,
                min: par.min,
                max: par.max,
            });
        }
        par.value = value;
        Ok(i)
    }

    /// A trigger parameter's value if it is set (> 0), resetting it to 0.
    pub fn take_trigger(&mut self, name: &str) -> Option<f64> {
        let i = self.index_of(name)?;
        let par = &mut self.list[i];
        (par.value > 0.0).then(|| std::mem::replace(&mut par.value, 0.0))
    }

    /// PARAM_VALUE's (param_value, param_type) for parameter `i`.
    pub fn wire_value(&self, i: usize) -> (f32, MavParamType) {
        let par = &self.list[i];
        match par.kind {
            ParamKind::Real32 => (par.value as f32, MavParamType::MAV_PARAM_TYPE_REAL32),
            ParamKind::Int32 => match self.kind {
                AutopilotKind::Px4 => (
                    f32::from_bits(par.value as i32 as u32),
                    MavParamType::MAV_PARAM_TYPE_INT32,
                ),
                AutopilotKind::ArduPilot => (par.value as f32, MavParamType::MAV_PARAM_TYPE_INT16),
            },
        }
    }

    /// The behaviour-relevant values in SI units.
    pub fn tuning(&self) -> Tuning {
        match self.kind {
            AutopilotKind::Px4 => Tuning {
                offboard_loss_s: self.get("COM_OF_LOSS_T"),
                offboard_loss_action: self.get("COM_OBL_RC_ACT") as i32,
                guided_timeout_s: f64::INFINITY,
                max_acc_hor: self.get("MPC_ACC_HOR_MAX"),
                max_tilt_deg: self.get("MPC_TILTMAX_AIR"),
                max_speed_hor: self.get("MPC_XY_VEL_MAX"),
                max_speed_up: self.get("MPC_Z_VEL_MAX_UP"),
                max_speed_down: self.get("MPC_Z_VEL_MAX_DN"),
                land_speed: self.get("MPC_LAND_SPEED"),
                takeoff_alt: self.get("MIS_TAKEOFF_ALT"),
                disarm_preflight_s: self.get("COM_DISARM_PRFLT").max(0.0),
                disarm_land_s: self.get("COM_DISARM_LAND").max(0.0),
            },
            AutopilotKind::ArduPilot => Tuning {
                offboard_loss_s: f64::INFINITY,
                offboard_loss_action: 0,
                guided_timeout_s: self.get("GUID_TIMEOUT"),
                max_acc_hor: 9.0,
                max_tilt_deg: self.get("ANGLE_MAX") / 100.0,
                max_speed_hor: self.get("WPNAV_SPEED") / 100.0,
                max_speed_up: self.get("WPNAV_SPEED_UP") / 100.0,
                max_speed_down: self.get("WPNAV_SPEED_DN") / 100.0,
                land_speed: self.get("LAND_SPEED") / 100.0,
                takeoff_alt: self.get("PILOT_TKOFF_ALT").max(1.0),
                disarm_preflight_s: self.get("DISARM_DELAY"),
                disarm_land_s: 1.0,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_int_params_are_bytewise_on_the_wire() {
        let mut ps = Params::new(AutopilotKind::Px4, 3);
        let i = ps.index_of("MAV_SYS_ID").unwrap();
        let (v, t) = ps.wire_value(i);
        assert_eq!(t, MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(v.to_bits(), 3);
        // Byte-wise set and naive cast set both work.
        ps.set_from_wire("COM_OBL_RC_ACT", f32::from_bits(4))
            .unwrap();
        assert_eq!(ps.get("COM_OBL_RC_ACT"), 4.0);
        ps.set_from_wire("COM_OBL_RC_ACT", 5.0).unwrap();
        assert_eq!(ps.get("COM_OBL_RC_ACT"), 5.0);
        ps.set_from_wire("COM_OBL_RC_ACT", f32::from_bits(0))
            .unwrap();
        assert_eq!(ps.get("COM_OBL_RC_ACT"), 0.0);
    }

    #[test]
    fn setting_changes_tuning_and_range_is_checked() {
        let mut ps = Params::new(AutopilotKind::Px4, 1);
        assert_eq!(ps.tuning().offboard_loss_s, 1.0);
        ps.set_from_wire("COM_OF_LOSS_T", 2.5).unwrap();
        assert_eq!(ps.tuning().offboard_loss_s, 2.5);
        assert!(matches!(
            ps.set_from_wire("MPC_ACC_HOR_MAX", 100.0),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            ps.set_from_wire("NOPE", 1.0),
            Err(ParamError::Unknown(_))
        ));
    }

    #[test]
    fn link_cut_trigger_in_both_tables() {
        for kind in [AutopilotKind::Px4, AutopilotKind::ArduPilot] {
            let mut ps = Params::new(kind, 1);
            assert_eq!(ps.get(SIM_LINK_CUT_S), 0.0);
            assert_eq!(ps.take_trigger(SIM_LINK_CUT_S), None);
            let i = ps.set_from_wire(SIM_LINK_CUT_S, 3.0).unwrap();
            assert_eq!(ps.wire_value(i), (3.0, MavParamType::MAV_PARAM_TYPE_REAL32));
            assert_eq!(ps.take_trigger(SIM_LINK_CUT_S), Some(3.0));
            assert_eq!(ps.get(SIM_LINK_CUT_S), 0.0);
            assert!(ps.set_from_wire(SIM_LINK_CUT_S, -1.0).is_err());
            assert!(ps.set_from_wire(SIM_LINK_CUT_S, 4000.0).is_err());
        }
    }

    #[test]
    fn failsafe_parameters_have_the_real_defaults() {
        let px4 = Params::new(AutopilotKind::Px4, 1);
        for (n, v) in [
            ("COM_OF_LOSS_T", 1.0),
            ("COM_OBL_RC_ACT", 0.0),
            ("COM_RCL_EXCEPT", 0.0),
            ("MPC_ACC_HOR", 3.0),
            ("MPC_XY_VEL_MAX", 12.0),
        ] {
            assert_eq!(px4.get(n), v, "{n}");
        }
        let ap = Params::new(AutopilotKind::ArduPilot, 1);
        for (n, v) in [
            ("GUID_TIMEOUT", 3.0),
            ("FS_THR_ENABLE", 1.0),
            ("FS_GCS_ENABLE", 0.0),
            ("FS_EKF_ACTION", 1.0),
            ("FS_OPTIONS", 0.0),
            ("WPNAV_ACCEL", 250.0),
            ("ANGLE_MAX", 3000.0),
        ] {
            assert_eq!(ap.get(n), v, "{n}");
        }
    }

    #[test]
    fn ardupilot_cast_encoding_and_units() {
        let mut ps = Params::new(AutopilotKind::ArduPilot, 2);
        let i = ps.index_of("SYSID_THISMAV").unwrap();
        assert_eq!(ps.wire_value(i).0, 2.0);
        assert_eq!(ps.tuning().guided_timeout_s, 3.0);
        assert!((ps.tuning().max_tilt_deg - 30.0).abs() < 1e-9);
        ps.set_from_wire("GUID_TIMEOUT", 1.5).unwrap();
        assert_eq!(ps.tuning().guided_timeout_s, 1.5);
        assert_eq!(ps.tuning().land_speed, 0.5);
    }
}
