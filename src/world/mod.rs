//! The world the swarm flies through: obstacles and buildings, and the scenario files that describe them.

pub mod obstacle;
pub mod scenario;

pub use obstacle::{Obstacle, Shape, SurfacePoint};
