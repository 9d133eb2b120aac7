//! The coordinator's logic, without clock or socket: UAV states come in with their arrival time
//! (`on_state`), goals go out from `tick(now_s)`.
//!
//! - Membership: a configured UAV joins when its first state arrives (a new generator at its
//!   position mapped into the barrier) and leaves when not heard for `timeouts.uav_lost_s` (its
//!   generator goes). After a membership change the CVT is redeployed for the UAVs present:
//!   Lloyd's counters restart and `formation.initial_iters / 4` extra iterations run.
//! - The barrier clock `t_barrier` starts at 0 once every configured UAV has been heard, or
//!   [`START_WAIT_S`] after the first one was, whichever is first; it then advances with `now_s`.
//!   At that start the formation of the UAVs present is deployed with `formation.initial_iters`
//!   iterations. Before it, the barrier stays at its t = 0 pose and goals are still sent.
//! - Goals go to the UAVs present only.

use crate::control::Goal;
use crate::cvt::barrier::Barrier;
use crate::cvt::planner::FormationPlanner;
use crate::fleet::FleetConfig;
use crate::geom::{is_finite, Vec3};
use crate::world::Obstacle;
use std::collections::BTreeMap;

/// Seconds after the first UAV is heard at which the barrier starts even if some configured
/// UAVs are still silent.
pub const START_WAIT_S: f64 = 10.0;

/// The last state of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavTrack {
    pub pos_enu_m: Vec3,
    pub vel_enu_mps: Vec3,
    /// Arrival time (coordinator seconds).
    pub last_s: f64,
}

/// The coordinator state machine.
#[derive(Debug, Clone)]
pub struct Coordinator {
    cfg: FleetConfig,
    buildings: Vec<Obstacle>,
    seed: u64,
    planner: Option<FormationPlanner>,
    /// `members[i]` is the UAV id of generator i.
    members: Vec<u8>,
    tracks: BTreeMap<u8, UavTrack>,
    first_heard_s: Option<f64>,
    /// `now_s` at which `t_barrier` = 0.
    barrier_start_s: Option<f64>,
    /// Membership changed since the last tick.
    changed: bool,
    last_now_s: f64,
}

impl Coordinator {
    /// A coordinator for this fleet; `seed` drives Lloyd's sampling (deterministic runs).
    pub fn new(cfg: &FleetConfig, seed: u64) -> Self {
        let buildings = cfg
            .buildings
            .iter()
            .enumerate()
            .map(|(i, b)| Obstacle::building(i as u32 + 1, Vec3::from(b.min), Vec3::from(b.max)))
            .collect();
        Coordinator {
            cfg: cfg.clone(),
            buildings,
            seed,
            planner: None,
            members: Vec::new(),
            tracks: BTreeMap::new(),
            first_heard_s: None,
            barrier_start_s: None,
            changed: false,
            last_now_s: f64::NEG_INFINITY,
        }
    }

    /// A UAV's fleet-frame state arrived at `now_s`. Returns false (and ignores it) for a UAV id
    /// the fleet does not configure or a non-finite state.
    pub fn on_state(&mut self, uav_id: u8, pos_enu_m: Vec3, vel_enu_mps: Vec3, now_s: f64) -> bool {
        if self.cfg.uav(uav_id).is_none() || !is_finite(&pos_enu_m) || !is_finite(&vel_enu_mps) {
            return false;
        }
        self.tracks.insert(
            uav_id,
            UavTrack {
                pos_enu_m,
                vel_enu_mps,
                last_s: now_s,
            },
        );
        self.first_heard_s.get_or_insert(now_s);
        if !self.members.contains(&uav_id) {
            self.join(uav_id, pos_enu_m);
        }
        true
    }

    fn join(&mut self, uav_id: u8, pos_enu_m: Vec3) {
        match &mut self.planner {
            None => {
                let f = &self.cfg.formation;
                self.planner = Some(FormationPlanner::new(
                    Barrier::new(self.cfg.barrier),
                    &[pos_enu_m],
                    self.cfg.lloyd,
                    f.density,
                    f.initial_iters,
                    f.iters_per_step,
                    self.seed,
                ));
            }
            Some(p) => {
                p.add_member(pos_enu_m);
                self.changed = true;
            }
        }
        self.members.push(uav_id);
        tracing::info!(uav_id, "uav joined the formation");
    }

    /// Advances to `now_s`: drops UAVs not heard for `timeouts.uav_lost_s`, starts or advances
    /// the barrier clock, redeploys after membership changes, runs Lloyd, and returns the goal of
    /// every UAV present (sorted by id). Times that go backwards are treated as the last one.
    pub fn tick(&mut self, now_s: f64) -> Vec<(u8, Goal)> {
        let now_s = now_s.max(self.last_now_s);
        self.last_now_s = now_s;
        let lost_s = self.cfg.timeouts.uav_lost_s;
        let mut i = 0;
        while i < self.members.len() {
            let id = self.members[i];
            let stale = self
                .tracks
                .get(&id)
                .is_none_or(|t| now_s - t.last_s > lost_s);
            if stale {
                self.members.remove(i);
                self.tracks.remove(&id);
                if let Some(p) = &mut self.planner {
                    p.remove_member(i);
                }
                self.changed = true;
                tracing::warn!(uav_id = id, "uav lost: left the formation");
            } else {
                i += 1;
            }
        }
        let Some(planner) = &mut self.planner else {
            return Vec::new();
        };
        if self.barrier_start_s.is_none() {
            let all = self.cfg.uav.iter().all(|u| self.tracks.contains_key(&u.id));
            let waited = self
                .first_heard_s
                .is_some_and(|t0| now_s - t0 >= START_WAIT_S);
            if all || waited {
                self.barrier_start_s = Some(now_s);
                planner.redeploy(self.cfg.formation.initial_iters);
                self.changed = false;
                tracing::info!(
                    uavs = self.members.len(),
                    "barrier started: formation deployed"
                );
            }
        }
        if self.changed {
            planner.redeploy(self.cfg.formation.initial_iters / 4);
            self.changed = false;
        }
        let t_barrier = self.barrier_start_s.map_or(0.0, |t0| now_s - t0);
        planner.step(t_barrier, &self.buildings);
        self.members
            .iter()
            .copied()
            .zip(planner.goals())
            .collect::<BTreeMap<_, _>>()
            .into_iter()
            .collect()
    }

    /// The barrier clock at the last tick, once started.
    pub fn t_barrier(&self) -> Option<f64> {
        self.barrier_start_s.map(|t0| self.last_now_s - t0)
    }

    /// The UAVs in the formation, in generator order.
    pub fn members(&self) -> &[u8] {
        &self.members
    }

    /// The last state of a UAV present.
    pub fn track(&self, uav_id: u8) -> Option<&UavTrack> {
        self.tracks.get(&uav_id)
    }

    /// The planner, once the first UAV is heard.
    pub fn planner(&self) -> Option<&FormationPlanner> {
        self.planner.as_ref()
    }

    /// The fleet configuration.
    pub fn config(&self) -> &FleetConfig {
        &self.cfg
    }
}

#[cfg(test)]
mod tests;
