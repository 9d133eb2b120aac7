//! Centroidal Voronoi tessellation: the probabilistic Lloyd algorithm of Table 1, its densities,
//! the spatial indices for large generator sets, the sampling RNG, and the moving barrier region it
//! runs in.

mod assign;
pub mod barrier;
mod cells;
pub mod density;
pub mod index;
pub mod lloyd;
pub mod planner;
pub mod rng;

pub use density::{Density, DensityError};
pub use index::{dist2, nearest_brute, GridIndex};
pub use lloyd::{empirical_energy, BoxRegion, Lloyd, LloydError, LloydParams, RunStats, StepStats};
