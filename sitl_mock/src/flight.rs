//! The autopilot's per-step flight logic: failsafes (offboard loss, GUID_TIMEOUT), land
//! detection and auto-disarm, and the acceleration command for the current task. Pure.

use crate::autopilot::{Autopilot, Out, Task};
use crate::dynamics::{Input, State};
use crate::guidance::{self, Setpoint, KV_VEL};
use crate::modes::{AutopilotKind, CopterMode, Mode, Px4Mode};
use mavlink::dialects::ardupilotmega::MavSeverity;

impl Autopilot {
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
}
