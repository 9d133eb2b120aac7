//! Swarm traffic between the daemons and the coordinator: the messages, their MAVLink 2 wire
//! format (encode/decode on byte slices, signing) and the narrow transport trait sockets and
//! in-memory channels implement.

pub mod msg;

pub use msg::{SwarmMsg, SwarmTransport, TransportError};
