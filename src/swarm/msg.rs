//! The swarm messages in the fleet frame, and the transport trait they travel through.

use crate::geom::Vec3;

/// One message of swarm traffic, in fleet ENU (the wire format converts to NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SwarmMsg {
    /// A UAV's fleet-frame state (sent by its daemon at `rates.state_hz`).
    /// On the wire: LOCAL_POSITION_NED from (sysid = uav id, MAV_COMP_ID_ONBOARD_COMPUTER).
    /// `time_boot_ms` carries the daemon's mission clock (ms of barrier time it has from the
    /// coordinator's goals, 0 before any), so a restarted coordinator resumes the barrier.
    State {
        uav_id: u8,
        time_boot_ms: u32,
        pos_enu_m: Vec3,
        vel_enu_mps: Vec3,
    },
    /// The coordinator's goal for one UAV. On the wire: SET_POSITION_TARGET_LOCAL_NED (position +
    /// velocity mask, LOCAL_NED = fleet NED) addressed to (uav id, MAV_COMP_ID_ONBOARD_COMPUTER).
    /// From the coordinator, `time_boot_ms` is the mission clock: ms since the barrier started
    /// (0 before). An operator (`swarm.operator_system_id`) may send goals too: they override.
    Goal {
        uav_id: u8,
        /// The sender's system id (taken from the frame on receive; ignored on send, where the
        /// codec's identity is the sender).
        from_system_id: u8,
        time_boot_ms: u32,
        pos_enu_m: Vec3,
        vel_enu_mps: Vec3,
    },
    /// A dynamic obstacle seen by someone. On the wire: OBSTACLE_DISTANCE_3D (ardupilotmega),
    /// obstacle id, fleet-frame position; the radius travels in `min_distance`.
    Obstacle {
        obstacle_id: u16,
        time_boot_ms: u32,
        pos_enu_m: Vec3,
        radius_m: f64,
    },
    /// A heartbeat of a swarm participant (MAV_TYPE_ONBOARD_CONTROLLER or MAV_TYPE_GCS).
    /// `active` travels as `system_status`: MAV_STATE_ACTIVE while a daemon commands its vehicle
    /// (the coordinator: always), MAV_STATE_STANDBY before it has control or after the
    /// autopilot took it away (pilot or failsafe); the coordinator keeps only active UAVs in
    /// the formation.
    Heartbeat { system_id: u8, active: bool },
}

/// Why a transport call failed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("transport closed")]
    Closed,
}

/// The narrow seam between the swarm logic and whatever carries its bytes (UDP sockets in the
/// daemons, in-memory channels in tests). Malformed, unauthenticated or foreign frames never come
/// out of `recv`: the implementation drops, counts and logs them.
pub trait SwarmTransport: Send {
    /// Sends one message to every peer this transport knows.
    fn send(
        &mut self,
        msg: &SwarmMsg,
    ) -> impl std::future::Future<Output = Result<(), TransportError>> + Send;
    /// Waits for the next valid message.
    fn recv(
        &mut self,
    ) -> impl std::future::Future<Output = Result<SwarmMsg, TransportError>> + Send;
    /// The transport's counters, when it keeps any (the UDP transport does).
    fn stats(&self) -> Option<super::stats::SwarmStatsSnapshot> {
        None
    }
}
