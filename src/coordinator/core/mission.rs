//! The coordinator core's share of a ground station's mission: the stored plan, the gate on
//! the barrier's start (MAV_CMD_MISSION_START), pause / continue of the mission clock, and the
//! route progress MISSION_CURRENT and MISSION_ITEM_REACHED report (see the parent's doc).

use super::Coordinator;
use crate::mission::Plan;

/// The mission as the core sees it.
#[derive(Debug, Clone, Default)]
pub(super) struct MissionState {
    pub(super) plan: Option<Plan>,
    /// MAV_CMD_MISSION_START was accepted (or the barrier was already running).
    pub(super) started: bool,
    /// `now_s` at which the mission clock was paused.
    pub(super) paused_at_s: Option<f64>,
}

/// Which mission item the formation is at ([`Coordinator::route_progress`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouteProgress {
    /// The item the formation is heading for (the end item, or the last waypoint, once every
    /// waypoint is passed).
    pub current_seq: u16,
    /// The waypoint items passed, in order.
    pub reached: Vec<u16>,
}

/// Why a mission command was refused (MAV_RESULT_DENIED).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MissionDenied {
    #[error("no mission is stored")]
    NoMission,
    #[error("the mission has not started: nothing to pause")]
    NotStarted,
}

impl Coordinator {
    /// Stores (or with `None` forgets) the mission from the ground station. With a mission
    /// stored, a barrier that has not started waits for [`Coordinator::start_mission`].
    pub fn set_plan(&mut self, plan: Option<Plan>) {
        if plan.is_none() {
            // Clearing the mission does not stop a running barrier.
            self.mission.started = self.barrier_start_s.is_some();
        }
        self.mission.plan = plan;
    }

    /// The stored mission.
    pub fn plan(&self) -> Option<&Plan> {
        self.mission.plan.as_ref()
    }

    /// MAV_CMD_MISSION_START: the barrier may start (when the fleet is engaged), or runs on if
    /// it was paused. Refused without a stored mission.
    pub fn start_mission(&mut self, now_s: f64) -> Result<(), MissionDenied> {
        if self.mission.plan.is_none() {
            return Err(MissionDenied::NoMission);
        }
        if !self.mission.started {
            tracing::info!("mission start: the barrier starts once the fleet is engaged");
        }
        self.mission.started = true;
        self.resume(now_s);
        Ok(())
    }

    /// Pauses the mission clock at `now_s` (idempotent). Refused before the barrier started.
    pub fn pause(&mut self, now_s: f64) -> Result<(), MissionDenied> {
        if self.barrier_start_s.is_none() {
            return Err(MissionDenied::NotStarted);
        }
        if self.mission.paused_at_s.is_none() {
            let now_s = now_s.max(self.last_now_s);
            self.mission.paused_at_s = Some(now_s);
            tracing::info!(
                t_barrier = self.t_barrier(),
                "mission paused: the barrier holds"
            );
        }
        Ok(())
    }

    /// Runs a paused mission clock on from where it stopped (nothing when not paused).
    pub fn resume(&mut self, now_s: f64) {
        if let Some(at) = self.mission.paused_at_s.take() {
            let now_s = now_s.max(at).max(self.last_now_s);
            if let Some(t0) = &mut self.barrier_start_s {
                *t0 += now_s - at;
            }
            tracing::info!(paused_s = now_s - at, "mission continued");
        }
    }

    /// True while the mission clock is paused.
    pub fn paused(&self) -> bool {
        self.mission.paused_at_s.is_some()
    }

    /// True while a stored mission holds the barrier's start back (waiting for MISSION_START).
    pub fn waiting_for_start(&self) -> bool {
        self.mission.plan.is_some() && !self.mission.started && self.barrier_start_s.is_none()
    }

    /// The stored mission's progress: None without a mission or before the barrier started.
    /// Today's barrier is one leg along x: a waypoint is passed once the barrier's centre is
    /// past its x in the direction of travel (a barrier standing still passes none).
    pub fn route_progress(&self) -> Option<RouteProgress> {
        let plan = self.mission.plan.as_ref()?;
        self.barrier_start_s?;
        let barrier = self.planner.as_ref()?.barrier();
        let dir = self.cfg.barrier.velocity[0].signum();
        let x = barrier.origin_enu_m().x;
        let reached: Vec<u16> = plan
            .waypoints
            .iter()
            .take_while(|w| dir != 0.0 && (x - w.pos_enu_m.x) * dir >= 0.0)
            .map(|w| w.seq)
            .collect();
        let current_seq = match plan.waypoints.get(reached.len()) {
            Some(w) => w.seq,
            None => plan
                .end_seq
                .unwrap_or_else(|| plan.waypoints.last().map_or(0, |w| w.seq)),
        };
        Some(RouteProgress {
            current_seq,
            reached,
        })
    }
}
