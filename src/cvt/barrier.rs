//! The moving barrier region Q: a box riding at the barrier velocity whose cross-section narrows to
//! the free corridor between buildings as the swarm reaches them (formation change) and grows back
//! once past (formation recovery).
//!
//! The CVT runs in barrier-local coordinates: `world = origin + local`, where the origin moves
//! with the barrier. The region in local coordinates is what Lloyd sees; a planar barrier has a
//! zero z extent.

use super::lloyd::BoxRegion;
use crate::geom::Vec3;
use crate::world::Obstacle;
use serde::{Deserialize, Serialize};

/// The barrier as a scenario describes it (`[barrier]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarrierSpec {
    /// Centre at t = 0, fleet ENU metres, each within +-100 km. Required.
    pub center: [f64; 3],
    /// Nominal size (length along x, width along y, height along z), metres; length and width in
    /// [0.1, 10000], height 0 (planar) or in [0.1, 10000]. Required.
    pub size: [f64; 3],
    /// Velocity, fleet ENU m/s: along x only, in [-50, 50] (beyond any multicopter). Default
    /// [1, 0, 0] (the paper's 1 m/s in x).
    #[serde(default = "default_velocity")]
    pub velocity: [f64; 3],
    /// The barrier starts moving at this time, s, [0, 86400]. Default 0.
    #[serde(default)]
    pub start_s: f64,
    /// Clearance kept from building walls when narrowing, m, [0, 100]. Default 1.5.
    #[serde(default = "default_margin")]
    pub margin_m: f64,
    /// How far ahead of the barrier's front buildings start narrowing it, m, [0, 1000]. Default 15.
    #[serde(default = "default_lookahead")]
    pub lookahead_m: f64,
    /// Largest speed of a barrier edge while narrowing or recovering, m/s, (0, 100]. Default 1.
    #[serde(default = "default_resize_rate")]
    pub resize_rate_mps: f64,
    /// Largest factor by which the barrier lengthens to keep its area when it narrows, [1, 100].
    /// Default 3.
    #[serde(default = "default_max_stretch")]
    pub max_stretch: f64,
}

fn default_velocity() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}
fn default_margin() -> f64 {
    1.5
}
fn default_lookahead() -> f64 {
    15.0
}
fn default_resize_rate() -> f64 {
    1.0
}
fn default_max_stretch() -> f64 {
    3.0
}

/// The barrier's state: where it is and how wide its corridor is now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    spec: BarrierSpec,
    /// Current centre x, m.
    center_x_m: f64,
    /// Current y interval of the corridor, fleet ENU metres.
    y_lo_m: f64,
    y_hi_m: f64,
    /// Time of the state, s.
    t_s: f64,
}

impl Barrier {
    /// The barrier at t = 0, at its nominal size.
    pub fn new(spec: BarrierSpec) -> Self {
        let [_, w, _] = spec.size;
        Barrier {
            spec,
            center_x_m: spec.center[0],
            y_lo_m: spec.center[1] - w / 2.0,
            y_hi_m: spec.center[1] + w / 2.0,
            t_s: 0.0,
        }
    }

    /// The scenario's description.
    pub fn spec(&self) -> &BarrierSpec {
        &self.spec
    }

    /// Barrier velocity at the current time, fleet ENU m/s.
    pub fn velocity_enu_mps(&self) -> Vec3 {
        if self.t_s >= self.spec.start_s {
            Vec3::from(self.spec.velocity)
        } else {
            Vec3::zeros()
        }
    }

    /// True when the barrier has no height: planar formation.
    pub fn is_planar(&self) -> bool {
        self.spec.size[2] <= 0.0
    }

    /// Origin of the barrier-local frame, fleet ENU metres: the current x centre, the nominal y
    /// and z centre.
    pub fn origin_enu_m(&self) -> Vec3 {
        Vec3::new(self.center_x_m, self.spec.center[1], self.spec.center[2])
    }

    /// Current half length along x, m: the nominal one stretched by the narrowing, so the area
    /// (and so the spacing of the formation) is kept.
    pub fn half_length_m(&self) -> f64 {
        let nominal_w = self.spec.size[1];
        let w = (self.y_hi_m - self.y_lo_m).max(1e-6);
        self.spec.size[0] / 2.0 * (nominal_w / w).clamp(1.0, self.spec.max_stretch)
    }

    /// Current corridor width, m.
    pub fn width_m(&self) -> f64 {
        self.y_hi_m - self.y_lo_m
    }

    /// The region in barrier-local coordinates.
    pub fn region_local(&self) -> BoxRegion {
        let hx = self.half_length_m();
        let hz = self.spec.size[2] / 2.0;
        let y0 = self.spec.center[1];
        BoxRegion::new(
            Vec3::new(-hx, self.y_lo_m - y0, -hz),
            Vec3::new(hx, self.y_hi_m - y0, hz),
        )
    }

    /// The region in the fleet frame as (min, max).
    pub fn region_enu_m(&self) -> (Vec3, Vec3) {
        let r = self.region_local();
        let o = self.origin_enu_m();
        (o + r.min_m, o + r.max_m)
    }

    /// Advances the barrier to `t_s`: moves it and moves its edges towards the corridor that the
    /// buildings ahead leave free. Returns the target corridor `(y_lo, y_hi)` it is heading for.
    pub fn step(&mut self, t_s: f64, buildings: &[Obstacle]) -> (f64, f64) {
        let dt = (t_s - self.t_s).max(0.0);
        let moving_from = self.t_s.max(self.spec.start_s);
        if t_s > moving_from {
            self.center_x_m += self.spec.velocity[0] * (t_s - moving_from);
        }
        self.t_s = t_s;
        let (lo, hi) = self.target_corridor(buildings);
        let max_move = self.spec.resize_rate_mps * dt;
        self.y_lo_m += (lo - self.y_lo_m).clamp(-max_move, max_move);
        self.y_hi_m += (hi - self.y_hi_m).clamp(-max_move, max_move);
        (lo, hi)
    }

    /// The free y interval the barrier should have now: the nominal one, minus every building (with
    /// margin) that overlaps the barrier's x extent stretched by the look-ahead and its z extent.
    /// Of the free pieces the widest is taken (ties: nearest to the current centre). When the way is
    /// fully blocked the current corridor is kept.
    pub fn target_corridor(&self, buildings: &[Obstacle]) -> (f64, f64) {
        let hx = self.half_length_m();
        let x_lo = self.center_x_m - hx;
        let x_hi = self.center_x_m + hx + self.spec.lookahead_m;
        let (z_lo, z_hi) = (
            self.spec.center[2] - self.spec.size[2] / 2.0,
            self.spec.center[2] + self.spec.size[2] / 2.0,
        );
        let w = self.spec.size[1];
        let nominal = (self.spec.center[1] - w / 2.0, self.spec.center[1] + w / 2.0);
        let m = self.spec.margin_m;
        let mut blocked: Vec<(f64, f64)> = buildings
            .iter()
            .map(|b| b.aabb_at(self.t_s))
            .filter(|(mn, mx)| {
                mn.x - m < x_hi && mx.x + m > x_lo && mn.z - m < z_hi && mx.z + m > z_lo
            })
            .map(|(mn, mx)| (mn.y - m, mx.y + m))
            .filter(|(lo, hi)| *hi > nominal.0 && *lo < nominal.1)
            .collect();
        if blocked.is_empty() {
            return nominal;
        }
        blocked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut free = Vec::new();
        let mut cursor = nominal.0;
        for (lo, hi) in blocked {
            if lo > cursor {
                free.push((cursor, lo.min(nominal.1)));
            }
            cursor = cursor.max(hi);
        }
        if cursor < nominal.1 {
            free.push((cursor, nominal.1));
        }
        let centre = (self.y_lo_m + self.y_hi_m) / 2.0;
        free.into_iter()
            .filter(|(lo, hi)| hi - lo > 1e-6)
            .max_by(|a, b| {
                let wa = a.1 - a.0;
                let wb = b.1 - b.0;
                wa.total_cmp(&wb).then_with(|| {
                    let da = ((a.0 + a.1) / 2.0 - centre).abs();
                    let db = ((b.0 + b.1) / 2.0 - centre).abs();
                    db.total_cmp(&da)
                })
            })
            .unwrap_or((self.y_lo_m, self.y_hi_m))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A planar 6 x 12 m barrier at 5 m moving at 1 m/s from t = 0 (case 1's).
    pub(crate) fn spec() -> BarrierSpec {
        BarrierSpec {
            center: [0.0, 0.0, 5.0],
            size: [6.0, 12.0, 0.0],
            velocity: [1.0, 0.0, 0.0],
            start_s: 0.0,
            margin_m: 1.5,
            lookahead_m: 15.0,
            resize_rate_mps: 1.0,
            max_stretch: 3.0,
        }
    }

    fn gap_buildings() -> Vec<Obstacle> {
        vec![
            Obstacle::building(1, Vec3::new(30.0, 3.0, 0.0), Vec3::new(45.0, 20.0, 20.0)),
            Obstacle::building(2, Vec3::new(30.0, -20.0, 0.0), Vec3::new(45.0, -3.0, 20.0)),
        ]
    }

    #[test]
    fn moves_at_its_velocity_and_keeps_nominal_size_in_the_open() {
        let mut b = Barrier::new(spec());
        for k in 1..=100 {
            b.step(k as f64 * 0.1, &gap_buildings());
        }
        assert!((b.origin_enu_m().x - 10.0).abs() < 1e-9);
        assert_eq!(b.width_m(), 12.0);
        assert_eq!(b.half_length_m(), 3.0);
        let r = b.region_local();
        assert_eq!((r.min_m.z, r.max_m.z), (0.0, 0.0));
    }

    #[test]
    fn narrows_through_the_gap_and_recovers_after() {
        let mut b = Barrier::new(spec());
        let mut min_width = f64::INFINITY;
        let mut width_at_gap_entry = None;
        let mut max_rate: f64 = 0.0;
        let mut prev = b.width_m();
        for k in 1..=1200 {
            let t = k as f64 * 0.1;
            b.step(t, &gap_buildings());
            let (lo, hi) = b.region_enu_m();
            // Once any part of the barrier is between the buildings, it lies inside the corridor.
            if hi.x > 30.0 && lo.x < 45.0 {
                assert!(
                    hi.y <= 3.0 - 1.5 + 1e-9 && lo.y >= -3.0 + 1.5 - 1e-9,
                    "t = {t}: {lo:?} {hi:?}"
                );
                width_at_gap_entry.get_or_insert(b.width_m());
            }
            min_width = min_width.min(b.width_m());
            max_rate = max_rate.max((b.width_m() - prev).abs() / 0.1);
            prev = b.width_m();
        }
        assert_eq!(width_at_gap_entry, Some(3.0));
        assert!((min_width - 3.0).abs() < 1e-9);
        // Area kept by stretching (capped at 3x).
        assert!(max_rate <= 2.0 + 1e-9, "both edges at 1 m/s: {max_rate}");
        // Recovered after passing.
        assert_eq!(b.width_m(), 12.0);
        assert_eq!(b.half_length_m(), 3.0);
    }

    #[test]
    fn stretches_to_keep_area() {
        let mut b = Barrier::new(spec());
        b.y_lo_m = -3.0;
        b.y_hi_m = 3.0;
        assert!((b.half_length_m() - 6.0).abs() < 1e-12);
        b.y_lo_m = -0.5;
        b.y_hi_m = 0.5;
        assert!(
            (b.half_length_m() - 9.0).abs() < 1e-12,
            "capped at max_stretch"
        );
    }

    #[test]
    fn picks_the_widest_free_piece_and_keeps_course_when_blocked() {
        let b = Barrier::new(spec());
        // A building covering y in [-6, -1] ahead: free pieces [-6,-7.5]=none... [1+1.5, 6] = [2.5, 6].
        let one = vec![Obstacle::building(
            1,
            Vec3::new(5.0, -8.0, 0.0),
            Vec3::new(8.0, -1.0, 20.0),
        )];
        assert_eq!(b.target_corridor(&one), (0.5, 6.0));
        let wall = vec![Obstacle::building(
            1,
            Vec3::new(5.0, -30.0, 0.0),
            Vec3::new(8.0, 30.0, 20.0),
        )];
        assert_eq!(b.target_corridor(&wall), (-6.0, 6.0));
        // A low building under the barrier's height band does not narrow it.
        let low = vec![Obstacle::building(
            1,
            Vec3::new(5.0, -30.0, 0.0),
            Vec3::new(8.0, 30.0, 2.0),
        )];
        assert_eq!(b.target_corridor(&low), (-6.0, 6.0));
    }
}
