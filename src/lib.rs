//! Aviary: collision-free multi-UAV formation control (probabilistic Lloyd CVT formation,
//! distributed collision avoidance, pigeon-inspired obstacle avoidance) for MAVLink fleets.
//!
//! The pure core (`geom`, `control`, `cvt`, `world`, `sim`) never reads a clock, a socket or a
//! global: time and state come in as arguments, so the simulator, the daemons and the tests all
//! run one and the same math.

pub mod clock;
pub mod control;
pub mod coordinator;
pub mod cvt;
pub mod fleet;
#[doc(hidden)]
pub mod fuzzing;
pub mod geom;
pub mod link;
pub mod log_budget;
pub mod mission;
pub mod numfmt;
pub mod plot;
pub mod preflight;
pub mod serde_fixed;
pub mod sim;
pub mod sitl;
pub mod spool;
pub mod swarm;
pub mod tlog;
pub mod uav;
pub mod world;
