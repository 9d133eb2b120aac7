//! The world the swarm flies through: obstacles and buildings, and the scenario files that describe them.

pub mod obstacle;
pub mod scenario;

pub use obstacle::{Obstacle, Shape, SurfacePoint};

use crate::control::ObstacleView;
use crate::geom::Vec3;

/// Key offset that keeps obstacle keys apart from building keys in the avoidance latch.
pub const OBSTACLE_KEY_BASE: u32 = 1 << 20;

/// The obstacles and buildings within `range_m` clearance of `p_enu_m` at `t_s`, as the
/// controller sees them.
pub fn obstacle_views(
    p_enu_m: &Vec3,
    t_s: f64,
    buildings: &[Obstacle],
    obstacles: &[Obstacle],
    range_m: f64,
) -> Vec<ObstacleView> {
    let b = buildings.iter().map(|o| (o.id, o));
    let o = obstacles.iter().map(|o| (OBSTACLE_KEY_BASE + o.id, o));
    b.chain(o)
        .filter_map(|(key, ob)| {
            let surface = ob.nearest(p_enu_m, t_s);
            (surface.clearance_m < range_m).then(|| ObstacleView {
                key,
                surface,
                radius_m: ob.pigeon_radius_m(),
                vel_enu_mps: ob.velocity_at(t_s),
            })
        })
        .collect()
}
