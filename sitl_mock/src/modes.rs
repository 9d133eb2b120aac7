//! Flight modes of PX4 and ArduPilot Copter and their MAVLink encodings (custom_mode, base_mode).
//!
//! PX4 packs its main mode into bits 16-23 of `custom_mode` and its sub mode (AUTO only) into
//! bits 24-31; OFFBOARD is main mode 6. ArduPilot Copter's `custom_mode` is the mode number
//! itself; GUIDED is 4.

use mavlink::dialects::ardupilotmega::MavModeFlag;

/// Which autopilot the mock imitates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AutopilotKind {
    /// PX4 multicopter (MAV_AUTOPILOT_PX4).
    Px4,
    /// ArduPilot Copter (MAV_AUTOPILOT_ARDUPILOTMEGA).
    ArduPilot,
}

impl std::str::FromStr for AutopilotKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Self::Px4),
            "ardupilot" | "apm" | "arducopter" => Ok(Self::ArduPilot),
            other => Err(format!(
                "unknown autopilot {other:?} (expected px4 or ardupilot)"
            )),
        }
    }
}

/// PX4 main/sub modes the mock knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Px4Mode {
    Manual,
    Altctl,
    Posctl,
    AutoReady,
    AutoTakeoff,
    AutoLoiter,
    AutoMission,
    AutoRtl,
    AutoLand,
    Acro,
    Offboard,
    Stabilized,
}

const PX4_AUTO: u8 = 4;

impl Px4Mode {
    /// (main mode, sub mode) as PX4 numbers them (px4_custom_mode.h).
    pub fn main_sub(self) -> (u8, u8) {
        match self {
            Self::Manual => (1, 0),
            Self::Altctl => (2, 0),
            Self::Posctl => (3, 0),
            Self::AutoReady => (PX4_AUTO, 1),
            Self::AutoTakeoff => (PX4_AUTO, 2),
            Self::AutoLoiter => (PX4_AUTO, 3),
            Self::AutoMission => (PX4_AUTO, 4),
            Self::AutoRtl => (PX4_AUTO, 5),
            Self::AutoLand => (PX4_AUTO, 6),
            Self::Acro => (5, 0),
            Self::Offboard => (6, 0),
            Self::Stabilized => (7, 0),
        }
    }

    /// The mode from PX4's (main, sub) numbers.
    pub fn from_main_sub(main: u8, sub: u8) -> Option<Self> {
        Some(match (main, sub) {
            (1, _) => Self::Manual,
            (2, _) => Self::Altctl,
            (3, _) => Self::Posctl,
            (PX4_AUTO, 1) => Self::AutoReady,
            (PX4_AUTO, 2) => Self::AutoTakeoff,
            (PX4_AUTO, 3) => Self::AutoLoiter,
            (PX4_AUTO, 4) => Self::AutoMission,
            (PX4_AUTO, 5) => Self::AutoRtl,
            (PX4_AUTO, 6) => Self::AutoLand,
            (5, _) => Self::Acro,
            (6, _) => Self::Offboard,
            (7, _) => Self::Stabilized,
            _ => return None,
        })
    }

    /// HEARTBEAT custom_mode: main mode in bits 16-23, sub mode in bits 24-31.
    pub fn custom_mode(self) -> u32 {
        let (m, s) = self.main_sub();
        ((m as u32) << 16) | ((s as u32) << 24)
    }

    /// Inverse of [`Px4Mode::custom_mode`].
    pub fn from_custom_mode(cm: u32) -> Option<Self> {
        Self::from_main_sub(((cm >> 16) & 0xff) as u8, ((cm >> 24) & 0xff) as u8)
    }

    /// The name QGroundControl and pymavlink show.
    pub fn name(self) -> &'static str {
        match self {
            Self::Manual => "MANUAL",
            Self::Altctl => "ALTCTL",
            Self::Posctl => "POSCTL",
            Self::AutoReady => "READY",
            Self::AutoTakeoff => "TAKEOFF",
            Self::AutoLoiter => "LOITER",
            Self::AutoMission => "MISSION",
            Self::AutoRtl => "RTL",
            Self::AutoLand => "LAND",
            Self::Acro => "ACRO",
            Self::Offboard => "OFFBOARD",
            Self::Stabilized => "STABILIZED",
        }
    }
}

/// ArduPilot Copter modes (the `custom_mode` numbers of ArduCopter's mode.h).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CopterMode {
    Stabilize = 0,
    Acro = 1,
    AltHold = 2,
    Auto = 3,
    Guided = 4,
    Loiter = 5,
    Rtl = 6,
    Circle = 7,
    Land = 9,
    Drift = 11,
    Sport = 13,
    PosHold = 16,
    Brake = 17,
    SmartRtl = 21,
}

impl CopterMode {
    /// The mode from its number.
    pub fn from_number(n: u32) -> Option<Self> {
        use CopterMode::*;
        Some(match n {
            0 => Stabilize,
            1 => Acro,
            2 => AltHold,
            3 => Auto,
            4 => Guided,
            5 => Loiter,
            6 => Rtl,
            7 => Circle,
            9 => Land,
            11 => Drift,
            13 => Sport,
            16 => PosHold,
            17 => Brake,
            21 => SmartRtl,
            _ => return None,
        })
    }

    /// The name MAVProxy and pymavlink show.
    pub fn name(self) -> &'static str {
        use CopterMode::*;
        match self {
            Stabilize => "STABILIZE",
            Acro => "ACRO",
            AltHold => "ALT_HOLD",
            Auto => "AUTO",
            Guided => "GUIDED",
            Loiter => "LOITER",
            Rtl => "RTL",
            Circle => "CIRCLE",
            Land => "LAND",
            Drift => "DRIFT",
            Sport => "SPORT",
            PosHold => "POSHOLD",
            Brake => "BRAKE",
            SmartRtl => "SMART_RTL",
        }
    }
}

/// A mode of either autopilot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Px4(Px4Mode),
    Copter(CopterMode),
}

impl Mode {
    /// HEARTBEAT custom_mode as the real autopilot encodes it.
    pub fn custom_mode(self) -> u32 {
        match self {
            Mode::Px4(m) => m.custom_mode(),
            Mode::Copter(m) => m as u32,
        }
    }

    /// Mode name as ground stations show it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Px4(m) => m.name(),
            Mode::Copter(m) => m.name(),
        }
    }

    /// The mode a freshly booted vehicle is in: PX4 Hold (AUTO.LOITER), ArduPilot STABILIZE.
    pub fn boot(kind: AutopilotKind) -> Mode {
        match kind {
            AutopilotKind::Px4 => Mode::Px4(Px4Mode::AutoLoiter),
            AutopilotKind::ArduPilot => Mode::Copter(CopterMode::Stabilize),
        }
    }

    /// HEARTBEAT base_mode flags, as PX4 / ArduCopter set them.
    pub fn base_mode(self, armed: bool) -> MavModeFlag {
        let mut f = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            f |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        match self {
            Mode::Px4(m) => {
                use Px4Mode::*;
                f |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
                match m {
                    Manual | Acro | Stabilized | Altctl => {
                        f |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                    }
                    Posctl => {
                        f |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                            | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                    }
                    Offboard => f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
                    _ => {
                        f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                            | MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
                    }
                }
            }
            Mode::Copter(m) => {
                use CopterMode::*;
                f |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
                if matches!(m, Auto | Guided | Rtl | Circle | Land | SmartRtl) {
                    f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
                }
                if matches!(m, Auto | Rtl | Land | SmartRtl) {
                    f |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED;
                }
            }
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_offboard_is_main_mode_6_in_bits_16_to_23() {
        assert_eq!(Px4Mode::Offboard.custom_mode(), 6 << 16);
        assert_eq!(Px4Mode::Offboard.custom_mode(), 393216);
        // AUTO.LOITER = main 4, sub 3.
        assert_eq!(Px4Mode::AutoLoiter.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(Px4Mode::AutoLand.custom_mode(), (4 << 16) | (6 << 24));
    }

    #[test]
    fn px4_modes_round_trip() {
        use Px4Mode::*;
        for m in [
            Manual,
            Altctl,
            Posctl,
            AutoReady,
            AutoTakeoff,
            AutoLoiter,
            AutoMission,
            AutoRtl,
            AutoLand,
            Acro,
            Offboard,
            Stabilized,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), Some(m));
        }
        assert_eq!(Px4Mode::from_main_sub(4, 0), None);
        assert_eq!(Px4Mode::from_main_sub(9, 0), None);
    }

    #[test]
    fn ardupilot_guided_is_4() {
        assert_eq!(Mode::Copter(CopterMode::Guided).custom_mode(), 4);
        for n in 0..30 {
            if let Some(m) = CopterMode::from_number(n) {
                assert_eq!(m as u32, n);
            }
        }
        assert_eq!(CopterMode::from_number(8), None);
    }

    #[test]
    fn base_mode_flags() {
        let b = Mode::Px4(Px4Mode::Offboard).base_mode(true);
        assert!(b.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(b.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
        let b = Mode::Copter(CopterMode::Stabilize).base_mode(false);
        assert!(!b.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert!(b.contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
        assert!(!b.contains(MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED));
    }

    #[test]
    fn kind_parses() {
        assert_eq!("PX4".parse::<AutopilotKind>(), Ok(AutopilotKind::Px4));
        assert_eq!(
            "ardupilot".parse::<AutopilotKind>(),
            Ok(AutopilotKind::ArduPilot)
        );
        assert!("betaflight".parse::<AutopilotKind>().is_err());
    }
}
