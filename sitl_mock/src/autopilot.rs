//! The per-vehicle autopilot state machine: modes, arming, takeoff/land, hold, offboard/guided
//! setpoint following and their failsafes. Pure: every entry point takes the simulated time
//! `now` (seconds since boot) and the current state; nothing here reads a clock or a socket.
//! Message handling lives in `commands.rs`, telemetry in `telemetry.rs`.

use crate::dynamics::{DynParams, Input, State};
use crate::geo::Geodetic;
use crate::guidance::{self, Setpoint, KV_VEL};
use crate::modes::{AutopilotKind, CopterMode, Mode, Px4Mode};
use crate::params::{Params, Tuning};
use crate::telemetry::{self, Snapshot, StreamRates, Streams};
use mavlink::dialects::ardupilotmega::{
    MavLandedState, MavMessage, MavResult, MavSeverity, STATUSTEXT_DATA,
};

/// PX4 accepts OFFBOARD only after setpoints have streamed (faster than 2 Hz) for this long, s.
pub const OFFBOARD_PRESTREAM_S: f64 = 1.0;
/// The slowest setpoint stream PX4 treats as alive: one setpoint per this many seconds (2 Hz).
pub const OFFBOARD_MAX_GAP_S: f64 = 0.5;
/// PX4's `param2` magic number that forces arming/disarming.
pub const FORCE_MAGIC: f32 = 21196.0;

/// Something the autopilot wants to send.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    /// A message of the dialect.
    Msg(MavMessage),
    /// COMMAND_ACK for a command id the dialect does not know.
    RawAck { command: u16, result: MavResult },
}

/// Static description of one vehicle's autopilot.
#[derive(Debug, Clone)]
pub struct AutopilotConfig {
    /// Which autopilot to imitate.
    pub kind: AutopilotKind,
    /// MAVLink system id (1..=254).
    pub sysid: u8,
    /// Geodetic position of the local origin (the spawn point).
    pub origin: Geodetic,
    /// Boot stream rates.
    pub rates: StreamRates,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Task {
    /// Brake to a stop, then hold where it stopped.
    Brake,
    /// Hold this position.
    Hold([f64; 3]),
    /// Climb to this position.
    Takeoff([f64; 3]),
    /// Descend at the landing speed above this horizontal position.
    Land([f64; 2]),
    /// Fly back above the origin, then land.
    Return,
    /// Follow offboard (PX4) / guided (ArduPilot) setpoints; brake when there are none.
    Follow,
}

/// One mock autopilot.
#[derive(Debug, Clone)]
pub struct Autopilot {
    pub(crate) cfg: AutopilotConfig,
    pub(crate) params: Params,
    pub(crate) tuning: Tuning,
    pub(crate) mode: Mode,
    pub(crate) armed: bool,
    pub(crate) armed_at: f64,
    pub(crate) flew_since_arming: bool,
    pub(crate) touchdown_at: Option<f64>,
    /// ArduPilot's land_complete: setpoints do not lift a landed vehicle; takeoff does.
    pub(crate) land_complete: bool,
    pub(crate) task: Task,
    pub(crate) fallback: Task,
    pub(crate) sp: Option<Setpoint>,
    pub(crate) sp_time: f64,
    pub(crate) stream_start: f64,
    pub(crate) streams: Streams,
}

impl Autopilot {
    /// A freshly booted, disarmed autopilot on the ground.
    pub fn new(cfg: AutopilotConfig) -> Self {
        let params = Params::new(cfg.kind, cfg.sysid);
        Self {
            tuning: params.tuning(),
            params,
            mode: Mode::boot(cfg.kind),
            armed: false,
            armed_at: 0.0,
            flew_since_arming: false,
            touchdown_at: None,
            land_complete: true,
            task: Task::Hold([0.0; 3]),
            fallback: Task::Brake,
            sp: None,
            sp_time: f64::NEG_INFINITY,
            stream_start: f64::NEG_INFINITY,
            streams: Streams::new(&cfg.rates),
            cfg,
        }
    }

    /// Which autopilot this is.
    pub fn kind(&self) -> AutopilotKind {
        self.cfg.kind
    }
    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Armed state.
    pub fn armed(&self) -> bool {
        self.armed
    }
    /// The parameter table.
    pub fn params(&self) -> &Params {
        &self.params
    }
    /// The airframe limits the parameters imply.
    pub fn dyn_params(&self) -> DynParams {
        DynParams {
            max_acc_hor: self.tuning.max_acc_hor,
            max_tilt_rad: self.tuning.max_tilt_deg.to_radians(),
            max_acc_up: match self.cfg.kind {
                AutopilotKind::Px4 => self.params.get("MPC_ACC_UP_MAX"),
                AutopilotKind::ArduPilot => 5.0,
            },
            max_acc_down: match self.cfg.kind {
                AutopilotKind::Px4 => self.params.get("MPC_ACC_DOWN_MAX"),
                AutopilotKind::ArduPilot => 5.0,
            },
            ..DynParams::default()
        }
    }

    /// The result for a command the current state forbids.
    pub(crate) fn refused(&self) -> MavResult {
        match self.cfg.kind {
            AutopilotKind::Px4 => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            AutopilotKind::ArduPilot => MavResult::MAV_RESULT_FAILED,
        }
    }

    /// Whether a PX4 offboard setpoint stream is alive and has been for long enough.
    pub fn offboard_available(&self, now: f64) -> bool {
        let gap = OFFBOARD_MAX_GAP_S.min(self.tuning.offboard_loss_s);
        now - self.sp_time <= gap && now - self.stream_start >= OFFBOARD_PRESTREAM_S
    }

    /// MAV_LANDED_STATE for state `s`.
    pub fn landed_state(&self, s: &State) -> MavLandedState {
        if !self.armed || s.on_ground() {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        } else {
            match self.task {
                Task::Takeoff(_) => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                Task::Land(_) => MavLandedState::MAV_LANDED_STATE_LANDING,
                _ => MavLandedState::MAV_LANDED_STATE_IN_AIR,
            }
        }
    }

    pub(crate) fn text(&self, severity: MavSeverity, text: &str, out: &mut Vec<Out>) {
        out.push(Out::Msg(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity,
            text: text.into(),
            ..Default::default()
        })));
    }

    /// Switches mode if the state allows it; `Err` carries the reason.
    pub fn set_mode(&mut self, new: Mode, now: f64, s: &State) -> Result<(), &'static str> {
        match new {
            Mode::Px4(Px4Mode::Offboard) if !self.offboard_available(now) => {
                return Err("Switching to Offboard denied: no setpoint stream");
            }
            Mode::Px4(Px4Mode::AutoMission) | Mode::Copter(CopterMode::Auto) => {
                return Err("Mode change denied: no mission");
            }
            Mode::Px4(_) if self.cfg.kind != AutopilotKind::Px4 => return Err("not a PX4 mode"),
            Mode::Copter(_) if self.cfg.kind != AutopilotKind::ArduPilot => {
                return Err("not an ArduPilot mode")
            }
            _ => {}
        }
        if new != self.mode {
            self.enter(new, s);
        }
        Ok(())
    }

    /// Enters `new` unconditionally and sets the task it implies.
    pub(crate) fn enter(&mut self, new: Mode, s: &State) {
        self.mode = new;
        self.task = match new {
            Mode::Px4(Px4Mode::Offboard) => Task::Follow,
            Mode::Copter(CopterMode::Guided) => {
                self.sp = None;
                self.fallback = Task::Brake;
                Task::Follow
            }
            Mode::Px4(Px4Mode::AutoTakeoff) => {
                Task::Takeoff([s.pos[0], s.pos[1], self.tuning.takeoff_alt])
            }
            Mode::Px4(Px4Mode::AutoLand) | Mode::Copter(CopterMode::Land) => {
                Task::Land([s.pos[0], s.pos[1]])
            }
            Mode::Px4(Px4Mode::AutoRtl)
            | Mode::Copter(CopterMode::Rtl)
            | Mode::Copter(CopterMode::SmartRtl) => Task::Return,
            _ => Task::Brake,
        };
    }

    /// Arms (`arm`) or disarms; `force` skips the checks as PX4's 21196 does.
    pub fn arm(&mut self, arm: bool, force: bool, now: f64, s: &State) -> Result<(), &'static str> {
        if arm == self.armed {
            return Ok(());
        }
        if arm {
            if !force {
                let allowed = match self.mode {
                    Mode::Px4(m) => !matches!(m, Px4Mode::AutoLand | Px4Mode::AutoRtl),
                    Mode::Copter(m) => !matches!(
                        m,
                        CopterMode::Land
                            | CopterMode::Rtl
                            | CopterMode::SmartRtl
                            | CopterMode::Circle
                    ),
                };
                if !allowed {
                    return Err("Arming denied: not in an armable mode");
                }
                if self.mode == Mode::Px4(Px4Mode::Offboard) && !self.offboard_available(now) {
                    return Err("Arming denied: offboard signal lost");
                }
                if !s.on_ground() {
                    return Err("Arming denied: not landed");
                }
            }
            self.armed = true;
            self.armed_at = now;
            self.flew_since_arming = false;
            self.touchdown_at = None;
            if let Task::Hold(_) | Task::Brake = self.task {
                self.task = Task::Hold(s.pos);
            }
        } else {
            if !force && !s.on_ground() {
                return Err("Disarming denied: not landed");
            }
            self.disarm();
        }
        Ok(())
    }

    fn disarm(&mut self) {
        self.armed = false;
        self.land_complete = true;
        if let Task::Takeoff(_) = self.task {
            self.task = Task::Brake;
        }
    }

    /// Starts a takeoff to `alt` metres above the origin.
    pub fn takeoff(&mut self, alt: f64, s: &State) -> Result<(), &'static str> {
        if !self.armed {
            return Err("Takeoff denied: disarmed");
        }
        match self.cfg.kind {
            AutopilotKind::Px4 => {
                self.mode = Mode::Px4(Px4Mode::AutoTakeoff);
            }
            AutopilotKind::ArduPilot => {
                if self.mode != Mode::Copter(CopterMode::Guided) {
                    return Err("Takeoff denied: not in GUIDED");
                }
                if !self.land_complete {
                    return Err("Takeoff denied: already flying");
                }
                if alt <= s.pos[2] {
                    return Err("Takeoff denied: altitude below vehicle");
                }
                self.land_complete = false;
                self.sp = None;
            }
        }
        self.task = Task::Takeoff([s.pos[0], s.pos[1], alt]);
        Ok(())
    }

    /// Records a setpoint received at `now` (the stream is tracked in every mode, as PX4 does).
    pub fn on_setpoint(&mut self, sp: Setpoint, now: f64) {
        if now - self.sp_time > OFFBOARD_MAX_GAP_S.min(self.tuning.offboard_loss_s) {
            self.stream_start = now;
        }
        self.sp_time = now;
        self.sp = Some(sp);
        if self.mode == Mode::Copter(CopterMode::Guided) && matches!(self.task, Task::Takeoff(_)) {
            self.task = Task::Follow;
        }
    }

    /// Applies a parameter change to the behaviour.
    pub(crate) fn params_changed(&mut self) {
        self.tuning = self.params.tuning();
    }

    /// One control step at `now`: failsafes, automatic transitions, then the dynamics input.
    pub fn control(&mut self, now: f64, s: &State, out: &mut Vec<Out>) -> Input {
        self.supervise(now, s, out);
        if !self.armed {
            return Input::default();
        }
        let t = self.tuning;
        let (acc_cmd, yaw_rate_cmd) = match self.task {
            Task::Follow => {
                let idle = self.cfg.kind == AutopilotKind::ArduPilot && self.land_complete;
                match (&self.sp, idle) {
                    (_, true) => ([0.0; 3], 0.0),
                    (Some(sp), _) => guidance::control(sp, s, &t),
                    (None, _) => self.hold_control(s, true),
                }
            }
            Task::Brake | Task::Hold(_) => self.hold_control(s, false),
            Task::Takeoff(target) => {
                if (s.pos[2] - target[2]).abs() < 0.1 && s.vel[2].abs() < 0.3 {
                    self.task = Task::Hold(target);
                    if self.cfg.kind == AutopilotKind::Px4 {
                        self.mode = Mode::Px4(Px4Mode::AutoLoiter);
                    } else {
                        self.task = Task::Follow;
                        self.fallback = Task::Hold(target);
                    }
                }
                guidance::control(&Setpoint::hold(target), s, &t)
            }
            Task::Land(xy) => {
                let (a, _) = guidance::control(&Setpoint::hold([xy[0], xy[1], s.pos[2]]), s, &t);
                ([a[0], a[1], KV_VEL * (-t.land_speed - s.vel[2])], 0.0)
            }
            Task::Return => {
                let d = s.pos[0].hypot(s.pos[1]);
                if d < 0.5 && s.speed() < 0.5 {
                    self.task = Task::Land([0.0, 0.0]);
                }
                guidance::control(&Setpoint::hold([0.0, 0.0, s.pos[2].max(2.0)]), s, &t)
            }
        };
        Input {
            acc_cmd,
            yaw_rate_cmd,
            motors_on: true,
            disturbance: [0.0; 3],
        }
    }

    fn hold_control(&mut self, s: &State, fallback: bool) -> ([f64; 3], f64) {
        let task = if fallback {
            &mut self.fallback
        } else {
            &mut self.task
        };
        if *task == Task::Brake && (s.speed() < 0.1 || s.on_ground()) {
            *task = Task::Hold(s.pos);
        }
        let sp = match *task {
            Task::Hold(p) => Setpoint::hold(p),
            _ => Setpoint {
                vel: Some([0.0; 3]),
                ..Default::default()
            },
        };
        guidance::control(&sp, s, &self.tuning)
    }

    /// Failsafes and land detection.
    fn supervise(&mut self, now: f64, s: &State, out: &mut Vec<Out>) {
        let t = self.tuning;
        // PX4: offboard loss after COM_OF_LOSS_T.
        if self.mode == Mode::Px4(Px4Mode::Offboard) && now - self.sp_time > t.offboard_loss_s {
            let (mode, text) = match t.offboard_loss_action {
                3 => (Px4Mode::AutoRtl, "Failsafe: offboard lost, returning"),
                4 => (Px4Mode::AutoLand, "Failsafe: offboard lost, landing"),
                6 | 7 => (Px4Mode::AutoLoiter, "Failsafe: offboard lost, terminating"),
                _ => (Px4Mode::AutoLoiter, "Failsafe: offboard lost, holding"),
            };
            self.text(MavSeverity::MAV_SEVERITY_WARNING, text, out);
            self.enter(Mode::Px4(mode), s);
            if matches!(t.offboard_loss_action, 6 | 7) {
                self.disarm();
            }
        }
        // ArduPilot: GUIDED velocity/acceleration targets time out after GUID_TIMEOUT.
        if self.mode == Mode::Copter(CopterMode::Guided) {
            if let Some(sp) = self.sp {
                if sp.is_rate_only() && now - self.sp_time > t.guided_timeout_s {
                    self.sp = None;
                    self.fallback = Task::Brake;
                }
            }
        }
        if !self.armed {
            self.touchdown_at = None;
            return;
        }
        // Land detection.
        if !s.on_ground() {
            if s.pos[2] > 0.2 {
                self.flew_since_arming = true;
                self.land_complete = false;
            }
            self.touchdown_at = None;
            return;
        }
        if !self.flew_since_arming {
            if t.disarm_preflight_s > 0.0 && now - self.armed_at > t.disarm_preflight_s {
                self.text(MavSeverity::MAV_SEVERITY_INFO, "Disarmed: no takeoff", out);
                self.disarm();
            }
            return;
        }
        let since = *self.touchdown_at.get_or_insert(now);
        if self.cfg.kind == AutopilotKind::ArduPilot && !matches!(self.task, Task::Takeoff(_)) {
            self.land_complete = true;
        }
        let landing = matches!(self.task, Task::Land(_) | Task::Return);
        let delay = match (self.cfg.kind, landing) {
            (AutopilotKind::Px4, _) | (_, true) => t.disarm_land_s,
            (AutopilotKind::ArduPilot, false) => t.disarm_preflight_s,
        };
        if now - since >= delay && !matches!(self.task, Task::Takeoff(_)) {
            self.text(
                MavSeverity::MAV_SEVERITY_INFO,
                "Landing detected, disarmed",
                out,
            );
            self.disarm();
        }
    }

    /// Appends the telemetry due at `now` (from the estimate `est`).
    pub fn telemetry(&mut self, now: f64, est: &State, out: &mut Vec<Out>) {
        let snap = Snapshot {
            now,
            kind: self.cfg.kind,
            mode: self.mode,
            armed: self.armed,
            landed: self.landed_state(est),
            est,
            origin: self.cfg.origin,
        };
        self.streams.for_each_due(now, |id| {
            if let Some(m) = telemetry::build(id, &snap) {
                out.push(Out::Msg(m));
            }
        });
    }

    /// One message `id` right now (REQUEST_MESSAGE), if the mock produces it.
    pub fn one_shot(&self, id: u32, now: f64, est: &State) -> Option<MavMessage> {
        let snap = Snapshot {
            now,
            kind: self.cfg.kind,
            mode: self.mode,
            armed: self.armed,
            landed: self.landed_state(est),
            est,
            origin: self.cfg.origin,
        };
        telemetry::build(id, &snap)
    }
}
