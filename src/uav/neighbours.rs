//! The other vehicles a daemon avoids: live neighbours and lost ones, with explicit times.
//!
//! - Live: heard within `neighbour_stale_s`. Each is carried on with its velocity for the age of
//!   its last state, so the collision term sees where it is now, not where it was up to a state
//!   period (and a network delay) ago.
//! - Lost: silent for longer. A silent vehicle has not vanished: when its daemon dies, PX4's
//!   COM_OF_LOSS_T or ArduPilot's GUID_TIMEOUT failsafe leaves it holding (or landing) close to
//!   where it was. It is kept as a *static* vehicle for `lost_neighbour_keep_s`: somewhere on the
//!   stretch from its last heard position to where its velocity could have carried it within
//!   `neighbour_stale_s`, so each tick it stands at the point of that stretch closest to us (the
//!   worst case). Heard again, it is live at once.

use crate::control::UavState;
use crate::geom::{is_finite, Vec3};
use std::collections::BTreeMap;

/// What changed among the neighbours (the runtime logs these).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeighbourEvent {
    /// Not heard for `neighbour_stale_s`: avoided as a static vehicle from now on.
    Lost { uav_id: u8, last_enu_m: Vec3 },
    /// A lost neighbour is heard again.
    Back { uav_id: u8 },
    /// A lost neighbour was silent for `lost_neighbour_keep_s`: no longer avoided.
    Forgotten { uav_id: u8 },
}

#[derive(Debug, Clone, Copy)]
struct Lost {
    from_enu_m: Vec3,
    to_enu_m: Vec3,
    since_s: f64,
}

/// Live and lost neighbours.
#[derive(Debug, Clone)]
pub struct Neighbours {
    stale_s: f64,
    keep_s: f64,
    live: BTreeMap<u8, (UavState, f64)>,
    lost: BTreeMap<u8, Lost>,
}

impl Neighbours {
    /// `stale_s`: live until silent this long; `keep_s`: then avoided this long.
    pub fn new(stale_s: f64, keep_s: f64) -> Self {
        Neighbours {
            stale_s,
            keep_s,
            live: BTreeMap::new(),
            lost: BTreeMap::new(),
        }
    }

    /// A neighbour's state heard at `now_s` (non-finite states are ignored).
    pub fn on_state(&mut self, uav_id: u8, now_s: f64, state: UavState) -> Option<NeighbourEvent> {
        if !is_finite(&state.pos_enu_m) || !is_finite(&state.vel_enu_mps) {
            return None;
        }
        self.live.insert(uav_id, (state, now_s));
        self.lost
            .remove(&uav_id)
            .map(|_| NeighbourEvent::Back { uav_id })
    }

    /// Moves neighbours silent for `stale_s` to the lost ones and forgets lost ones after
    /// `keep_s`.
    pub fn prune(&mut self, now_s: f64) -> Vec<NeighbourEvent> {
        let mut events = Vec::new();
        let stale: Vec<u8> = self
            .live
            .iter()
            .filter(|(_, (_, heard))| now_s - heard > self.stale_s)
            .map(|(id, _)| *id)
            .collect();
        for id in stale {
            let (s, heard) = self.live.remove(&id).expect("listed above");
            self.lost.insert(
                id,
                Lost {
                    from_enu_m: s.pos_enu_m,
                    to_enu_m: s.pos_enu_m + s.vel_enu_mps * self.stale_s,
                    since_s: heard,
                },
            );
            events.push(NeighbourEvent::Lost {
                uav_id: id,
                last_enu_m: s.pos_enu_m,
            });
        }
        let keep_s = self.keep_s;
        self.lost.retain(|&id, l| {
            let keep = now_s - l.since_s <= keep_s;
            if !keep {
                events.push(NeighbourEvent::Forgotten { uav_id: id });
            }
            keep
        });
        events
    }

    /// What the collision term avoids at `now_s`, seen from `own_enu_m`: live neighbours carried
    /// on to now, lost ones static at their closest possible point.
    pub fn states_at(&self, now_s: f64, own_enu_m: &Vec3) -> Vec<UavState> {
        let live = self.live.values().map(|(s, heard)| UavState {
            pos_enu_m: s.pos_enu_m + s.vel_enu_mps * (now_s - heard).clamp(0.0, self.stale_s),
            vel_enu_mps: s.vel_enu_mps,
        });
        let lost = self.lost.values().map(|l| UavState {
            pos_enu_m: closest_on_segment(&l.from_enu_m, &l.to_enu_m, own_enu_m),
            vel_enu_mps: Vec3::zeros(),
        });
        live.chain(lost).collect()
    }

    /// Ids of the live neighbours.
    pub fn live_ids(&self) -> Vec<u8> {
        self.live.keys().copied().collect()
    }

    /// Ids of the lost neighbours still avoided.
    pub fn lost_ids(&self) -> Vec<u8> {
        self.lost.keys().copied().collect()
    }
}

fn closest_on_segment(a: &Vec3, b: &Vec3, p: &Vec3) -> Vec3 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 < 1e-12 {
        return *a;
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(p: [f64; 3], v: [f64; 3]) -> UavState {
        UavState {
            pos_enu_m: Vec3::from(p),
            vel_enu_mps: Vec3::from(v),
        }
    }

    #[test]
    fn live_neighbours_are_carried_on_for_the_age_of_their_state() {
        let mut n = Neighbours::new(1.0, 10.0);
        n.on_state(3, 0.0, st([0.0, 0.0, 5.0], [1.0, 0.0, 0.0]));
        let s = n.states_at(0.4, &Vec3::zeros());
        assert!((s[0].pos_enu_m.x - 0.4).abs() < 1e-12);
        assert_eq!(s[0].vel_enu_mps.x, 1.0);
    }

    #[test]
    fn a_silent_neighbour_is_kept_static_on_its_worst_case_point_then_forgotten() {
        let mut n = Neighbours::new(1.0, 10.0);
        n.on_state(3, 0.0, st([0.0, 0.0, 5.0], [2.0, 0.0, 0.0]));
        assert!(
            n.prune(1.0).is_empty(),
            "silent exactly stale_s: still live"
        );
        let ev = n.prune(1.01);
        assert_eq!(
            ev,
            vec![NeighbourEvent::Lost {
                uav_id: 3,
                last_enu_m: Vec3::new(0.0, 0.0, 5.0)
            }]
        );
        assert_eq!((n.live_ids(), n.lost_ids()), (vec![], vec![3]));
        // Anywhere on x in [0, 2]: each observer sees the closest point, standing still.
        for (own_x, want_x) in [(-5.0, 0.0), (1.3, 1.3), (9.0, 2.0)] {
            let s = n.states_at(3.0, &Vec3::new(own_x, 1.0, 5.0));
            assert_eq!(s.len(), 1);
            assert!(
                (s[0].pos_enu_m.x - want_x).abs() < 1e-12,
                "{own_x}: {}",
                s[0].pos_enu_m
            );
            assert_eq!(s[0].vel_enu_mps, Vec3::zeros());
        }
        assert!(
            n.prune(10.0).is_empty(),
            "kept for keep_s from its last state"
        );
        assert_eq!(
            n.prune(10.02),
            vec![NeighbourEvent::Forgotten { uav_id: 3 }]
        );
        assert!(n.states_at(10.02, &Vec3::zeros()).is_empty());
    }

    #[test]
    fn a_lost_neighbour_heard_again_is_live_at_once() {
        let mut n = Neighbours::new(1.0, 10.0);
        n.on_state(4, 0.0, st([0.0; 3], [0.0; 3]));
        n.prune(2.0);
        assert_eq!(
            n.on_state(4, 2.5, st([1.0, 0.0, 0.0], [0.0; 3])),
            Some(NeighbourEvent::Back { uav_id: 4 })
        );
        assert_eq!((n.live_ids(), n.lost_ids()), (vec![4], vec![]));
        assert_eq!(n.states_at(2.5, &Vec3::zeros()).len(), 1);
        assert_eq!(n.on_state(4, 2.6, st([f64::NAN, 0.0, 0.0], [0.0; 3])), None);
    }
}
