//! One UAV's control law in the simulator: what every law of a step reads, and the buffers a
//! chunk of UAVs reuses, so the laws can run serially or on rayon and give the same numbers.

use super::grid::{FleetGrid, InRange};
use crate::control::{self, AvoidanceMemory, ControlInput, Goal, ObstacleView, UavState};
use crate::geom::Vec3;
use crate::uav::admission::GoalRamp;
use crate::world::obstacle_view;
use crate::world::scenario::Scenario;

/// A chunk's buffers for the law's inputs, allocated once per flight.
pub(super) struct Scratch {
    neighbours: Vec<UavState>,
    candidates: InRange,
    views: Vec<ObstacleView>,
}

impl Scratch {
    pub(super) fn with_capacity(n: usize) -> Self {
        Scratch {
            neighbours: Vec::with_capacity(n),
            candidates: InRange::default(),
            views: Vec::new(),
        }
    }
}

/// What every UAV's law reads in one step (shared, read-only).
pub(super) struct LawInputs<'a> {
    pub(super) scn: &'a Scenario,
    pub(super) params: &'a control::ControlParams,
    pub(super) measured: &'a [UavState],
    pub(super) measured_own: &'a [UavState],
    pub(super) grid: &'a FleetGrid,
    pub(super) goals: &'a [Goal],
    pub(super) range: f64,
    pub(super) act_lead_s: f64,
    pub(super) n_buildings: u32,
    pub(super) t: f64,
    pub(super) h: f64,
}

impl LawInputs<'_> {
    /// UAV `i`'s command now, through its goal ramp and avoidance memory.
    pub(super) fn command(
        &self,
        i: usize,
        ramp: &mut GoalRamp,
        memory: &mut AvoidanceMemory,
        sc: &mut Scratch,
    ) -> Vec3 {
        let scn = self.scn;
        let own = self
            .measured_own
            .get(i)
            .copied()
            .unwrap_or(self.measured[i]);
        // The grid's neighbours come ascending, so the law sums its neighbours and obstacles
        // in the order the all-pairs scan gave them.
        self.grid
            .neighbours_within(i, &own.pos_enu_m, self.range, &mut sc.candidates);
        sc.neighbours.clear();
        sc.neighbours
            .extend(sc.candidates.ids.iter().map(|&j| self.measured[j as usize]));
        sc.views.clear();
        for &kk in self.grid.obstacle_candidates(i) {
            let ob = match kk.checked_sub(self.n_buildings) {
                None => &scn.buildings[kk as usize],
                Some(o) => &scn.obstacles[o as usize],
            };
            sc.views.extend(obstacle_view(
                kk,
                self.n_buildings,
                ob,
                &own.pos_enu_m,
                self.t + self.act_lead_s,
                self.range,
            ));
        }
        let goal = ramp.follow(self.t, self.goals[i], own.pos_enu_m);
        let input = ControlInput {
            own,
            goal: Some(goal),
            neighbours: &sc.neighbours,
            obstacles: &sc.views,
            // The flight direction when hovering: the goal's own velocity (the barrier frame's
            // at the goal, turn included), as the daemon takes it.
            barrier_vel_enu_mps: self.goals[i].vel_enu_mps,
            dt_s: self.h,
        };
        control::compute(self.params, &scn.file.limits, memory, &input).accel_enu_mps2
    }
}
