//! Headless simulator and metrics: the same control code the daemons run, on double-integrator
//! dynamics (Eq. 1-2).

pub mod trajectory;

pub use trajectory::{Sample, Trajectory};
