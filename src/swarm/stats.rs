//! Counters of one swarm endpoint: frames received (valid), sent, send errors, and drops per
//! reason. Atomic, so a handle can be read from another task while the transport is busy.

use super::wire::DropReason;
use std::sync::atomic::{AtomicU64, Ordering};

/// Live counters (shared through an `Arc`).
#[derive(Debug, Default)]
pub struct SwarmStats {
    received: AtomicU64,
    sent: AtomicU64,
    send_errors: AtomicU64,
    dropped: [AtomicU64; DropReason::ALL.len()],
}

/// A copy of the counters at one moment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SwarmStatsSnapshot {
    /// Valid messages handed out by `recv`.
    pub received: u64,
    /// Datagrams sent successfully (one per peer per message).
    pub sent: u64,
    /// Datagrams whose send failed (e.g. ECONNREFUSED when a peer is down).
    pub send_errors: u64,
    /// Dropped frames (or junk runs), indexed by [`DropReason::index`].
    pub dropped: [u64; DropReason::ALL.len()],
}

impl SwarmStatsSnapshot {
    /// Drops for one reason.
    pub fn dropped(&self, reason: DropReason) -> u64 {
        self.dropped[reason.index()]
    }

    /// All drops.
    pub fn dropped_total(&self) -> u64 {
        self.dropped.iter().sum()
    }
}

impl SwarmStats {
    /// Zeroed counters.
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add_received(&self) {
        self.received.fetch_add(1, Ordering::Relaxed);
    }

    pub fn add_sent(&self) {
        self.sent.fetch_add(1, Ordering::Relaxed);
    }

    pub fn add_send_error(&self) {
        self.send_errors.fetch_add(1, Ordering::Relaxed);
    }

    pub fn add_dropped(&self, reason: DropReason) {
        self.dropped[reason.index()].fetch_add(1, Ordering::Relaxed);
    }

    /// The counters now.
    pub fn snapshot(&self) -> SwarmStatsSnapshot {
        let mut dropped = [0; DropReason::ALL.len()];
        for (d, a) in dropped.iter_mut().zip(&self.dropped) {
            *d = a.load(Ordering::Relaxed);
        }
        SwarmStatsSnapshot {
            received: self.received.load(Ordering::Relaxed),
            sent: self.sent.load(Ordering::Relaxed),
            send_errors: self.send_errors.load(Ordering::Relaxed),
            dropped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_per_reason() {
        let s = SwarmStats::new();
        s.add_received();
        s.add_sent();
        s.add_sent();
        s.add_send_error();
        s.add_dropped(DropReason::Replay);
        s.add_dropped(DropReason::Replay);
        s.add_dropped(DropReason::Malformed);
        let snap = s.snapshot();
        assert_eq!((snap.received, snap.sent, snap.send_errors), (1, 2, 1));
        assert_eq!(snap.dropped(DropReason::Replay), 2);
        assert_eq!(snap.dropped(DropReason::BadSignature), 0);
        assert_eq!(snap.dropped_total(), 3);
        for (i, r) in DropReason::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
    }
}
