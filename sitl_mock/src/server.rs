//! The tokio adapter: one task per vehicle that moves bytes between its UDP socket and its
//! sans-io core, and advances the core to the simulated time of wall time now whenever a
//! datagram arrives or the core has something due ([`VehicleCore::next_wake`]). The physics
//! steps in between run in a batch at the next wake-up, not on a timer of their own: the
//! flight is the same, and with 50 Hz of telemetry and of setpoints a vehicle wakes about 100
//! times a second instead of 250.
//! Sockets only move bytes; every socket error is logged and counted, never swallowed.

use crate::stats::VehicleStats;
use crate::vehicle::{TruthSample, VehicleCore};
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, warn};

/// Maps wall time to simulated time: sim = (wall - start) * scale.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    /// Wall-clock instant of simulated time 0.
    pub start: Instant,
    /// Simulated seconds per wall second.
    pub scale: f64,
}

impl SimClock {
    /// Simulated time now, s.
    pub fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * self.scale
    }
    /// The wall-clock instant of simulated time `sim_s`.
    pub fn instant_at(&self, sim_s: f64) -> Instant {
        self.start + Duration::from_secs_f64((sim_s / self.scale).clamp(0.0, 1e9))
    }
}

/// What a vehicle task needs besides its core.
pub struct VehicleIo {
    /// The bound socket.
    pub socket: UdpSocket,
    /// Shared counters.
    pub stats: Arc<VehicleStats>,
    /// Latest ground truth, for the fleet handle.
    pub truth_now: watch::Sender<TruthSample>,
    /// Ground-truth samples for the CSV writer, if any.
    pub truth_csv: Option<mpsc::UnboundedSender<TruthSample>>,
    /// Wall time of one physics step: a wake-up later than this past its time counts as a
    /// tick overrun.
    pub tick: Duration,
    /// The simulation clock.
    pub clock: SimClock,
    /// Stops the task.
    pub cancel: CancellationToken,
}

/// Runs one vehicle until cancelled.
pub async fn run_vehicle(mut core: VehicleCore, io: VehicleIo) {
    let id = core.id();
    let mut buf = vec![0u8; 65_536];
    let mut last_err_log: Option<Instant> = None;
    debug!(vehicle = id, addr = ?io.socket.local_addr().ok(), "vehicle task started");
    loop {
        let wake = io.clock.instant_at(core.next_wake());
        tokio::select! {
            biased;
            _ = io.cancel.cancelled() => break,
            r = io.socket.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    advance(&mut core, &io);
                    core.on_datagram(from, &buf[..n]);
                }
                Err(e) => {
                    // On Linux an ICMP "port unreachable" from a vanished client surfaces here.
                    VehicleStats::inc(&io.stats.recv_errors);
                    if last_err_log.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                        warn!(vehicle = id, error = %e, "UDP receive error");
                        last_err_log = Some(Instant::now());
                    }
                }
            },
            () = tokio::time::sleep_until(wake) => {
                let late = wake.elapsed();
                if late > io.tick {
                    VehicleStats::inc(&io.stats.tick_overruns);
                }
                io.stats.max_lag_us.fetch_max(late.as_micros() as u64, Relaxed);
                advance(&mut core, &io);
            }
        }
        send_ready(&mut core, &io, &mut last_err_log).await;
    }
    for s in core.take_truth() {
        if let Some(tx) = &io.truth_csv {
            let _ = tx.send(s);
        }
    }
    info!(vehicle = id, stats = ?io.stats.snapshot(), "vehicle stopped");
}

/// Steps the core to the simulated time of now and hands on its ground truth.
fn advance(core: &mut VehicleCore, io: &VehicleIo) {
    if !core.advance_to(io.clock.now()) {
        VehicleStats::inc(&io.stats.tick_overruns);
    }
    for s in core.take_truth() {
        if let Some(tx) = &io.truth_csv {
            if tx.send(s).is_err() {
                warn!(vehicle = core.id(), "ground-truth writer gone");
            }
        }
    }
    io.truth_now.send_replace(core.truth_now());
}

async fn send_ready(core: &mut VehicleCore, io: &VehicleIo, last_err_log: &mut Option<Instant>) {
    let (dgs, dests) = core.ready();
    if dgs.is_empty() {
        return;
    }
    let dests: Vec<_> = dests.copied().collect();
    for dg in dgs {
        for to in &dests {
            let r = match io.socket.try_send_to(dg, *to) {
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    io.socket.send_to(dg, *to).await
                }
                r => r,
            };
            match r {
                Ok(_) => VehicleStats::inc(&io.stats.tx_datagrams),
                Err(e) => {
                    VehicleStats::inc(&io.stats.send_errors);
                    if last_err_log.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
                        warn!(vehicle = core.id(), to = %to, error = %e, "UDP send error");
                        *last_err_log = Some(Instant::now());
                    }
                }
            }
        }
    }
    core.clear_ready();
}
