//! Typed errors of the library.

use std::net::SocketAddr;
use std::path::PathBuf;

/// Everything that can go wrong starting or running a fleet.
#[derive(Debug, thiserror::Error)]
pub enum SitlError {
    /// A UDP socket could not be bound.
    #[error("cannot bind vehicle {id} to {addr}: {source}")]
    Bind {
        id: u8,
        addr: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    /// The configuration is inconsistent.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A spawn file line could not be read.
    #[error("{path}:{line}: {msg}")]
    SpawnFile {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    /// Any other I/O failure (ground-truth file, spawn file).
    #[error("{what}: {source}")]
    Io {
        what: String,
        #[source]
        source: std::io::Error,
    },
}
