//! Per-vehicle counters (lock-free atomics shared between a vehicle task and the fleet handle).

use crate::codec::DropReason;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

macro_rules! counters {
    ($($(#[$doc:meta])* $name:ident),* $(,)?) => {
        /// Live counters of one vehicle; read them with [`VehicleStats::snapshot`].
        #[derive(Debug, Default)]
        pub struct VehicleStats { $($(#[$doc])* pub $name: AtomicU64,)* }
        /// A copy of [`VehicleStats`] at one moment.
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct StatsSnapshot { $($(#[$doc])* pub $name: u64,)* }
        impl VehicleStats {
            /// Reads every counter.
            pub fn snapshot(&self) -> StatsSnapshot {
                StatsSnapshot { $($name: self.$name.load(Relaxed),)* }
            }
        }
        impl std::ops::Add for StatsSnapshot {
            type Output = StatsSnapshot;
            fn add(self, o: StatsSnapshot) -> StatsSnapshot {
                StatsSnapshot { $($name: self.$name + o.$name,)* }
            }
        }
    };
}

counters! {
    /// Datagrams received.
    rx_datagrams,
    /// Frames accepted (passed every check).
    rx_frames,
    /// Frames sent.
    tx_frames,
    /// Datagrams sent.
    tx_datagrams,
    /// Telemetry messages sent (LOCAL_POSITION_NED only: the benchmark's yardstick).
    tx_local_position,
    /// Junk bytes, truncated frames, bad flags, undecodable payloads.
    drop_malformed,
    /// Checksum mismatches.
    drop_bad_crc,
    /// Message ids outside the dialect.
    drop_unknown_message,
    /// Unsigned frames on a signed link.
    drop_unsigned,
    /// Bad or replayed signatures.
    drop_bad_signature,
    /// Frames for another system or component.
    drop_wrong_target,
    /// Datagrams lost to injected faults (both directions).
    drop_fault,
    /// Setpoints refused (mask or frame the autopilot does not accept).
    setpoints_rejected,
    /// Socket receive errors.
    recv_errors,
    /// Socket send errors.
    send_errors,
    /// Wake-ups (a telemetry message or delayed datagram due) that ran late by more than one
    /// physics step, and advances cut short by `MAX_STEPS_PER_ADVANCE`.
    tick_overruns,
    /// Largest lag of the simulation behind the wall clock, microseconds of wall time.
    max_lag_us,
}

impl VehicleStats {
    /// Counts one dropped frame.
    pub fn count_drop(&self, r: DropReason) {
        let c = match r {
            DropReason::Malformed => &self.drop_malformed,
            DropReason::BadCrc => &self.drop_bad_crc,
            DropReason::UnknownMessage => &self.drop_unknown_message,
            DropReason::Unsigned => &self.drop_unsigned,
            DropReason::BadSignature => &self.drop_bad_signature,
            DropReason::WrongTarget => &self.drop_wrong_target,
        };
        c.fetch_add(1, Relaxed);
    }

    /// Adds one to `c`.
    pub fn inc(c: &AtomicU64) {
        c.fetch_add(1, Relaxed);
    }
}

impl StatsSnapshot {
    /// All frames dropped by the decoder (not counting injected faults).
    pub fn dropped_frames(&self) -> u64 {
        self.drop_malformed
            + self.drop_bad_crc
            + self.drop_unknown_message
            + self.drop_unsigned
            + self.drop_bad_signature
            + self.drop_wrong_target
    }
}
