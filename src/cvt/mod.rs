//! Centroidal Voronoi tessellation: the probabilistic Lloyd algorithm of Table 1, its densities,
//! a spatial index for large generator sets, and the moving barrier region it runs in.

pub mod barrier;
pub mod density;
pub mod index;
pub mod lloyd;
pub mod planner;

pub use density::{Density, DensityError};
pub use index::{dist2, nearest_brute, GridIndex};
pub use lloyd::{empirical_energy, BoxRegion, Lloyd, LloydError, LloydParams, RunStats, StepStats};
