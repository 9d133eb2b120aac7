//! Real-time capacity benchmark: runs N vehicles streaming telemetry at a given rate to a
//! receiver on loopback and reports whether the process keeps up (achieved vs requested rate,
//! tick overruns, simulation lag behind the wall clock, CPU use).

use crate::config::FleetConfig;
use crate::error::SitlError;
use crate::fleet::Fleet;
use crate::modes::AutopilotKind;
use crate::telemetry::StreamRates;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio_util::sync::CancellationToken;

/// One benchmark setting.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Fleet sizes to try, in order.
    pub vehicles: Vec<usize>,
    /// Requested LOCAL_POSITION_NED, GLOBAL_POSITION_INT and ATTITUDE rate, Hz. Default 50.
    pub rate_hz: f64,
    /// Measured seconds per fleet size (after 1 s of warm-up). Default 5.
    pub seconds: f64,
    /// Autopilot to imitate. Default PX4.
    pub autopilot: AutopilotKind,
    /// Physics rate, Hz. Default 200.
    pub physics_hz: f64,
}

/// The outcome for one fleet size.
#[derive(Debug, Clone, Copy)]
pub struct BenchResult {
    /// Vehicles.
    pub vehicles: usize,
    /// Requested rate per stream per vehicle, Hz.
    pub requested_hz: f64,
    /// LOCAL_POSITION_NED sent per vehicle per second.
    pub sent_hz: f64,
    /// LOCAL_POSITION_NED received by the loopback client per vehicle per second.
    pub received_hz: f64,
    /// All datagrams received by the client per second (every stream, all vehicles).
    pub datagrams_per_s: f64,
    /// Tick overruns per vehicle per second.
    pub overruns_per_s: f64,
    /// Largest lag of simulated time behind the wall clock at the end, ms.
    pub sim_lag_ms: f64,
    /// CPU time of the whole process / wall time, percent (200 % = both cores).
    pub cpu_percent: f64,
    /// Sent and received at least 95 % of the requested rate with the simulation in step.
    pub keeps_up: bool,
}

fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Counts LOCAL_POSITION_NED frames inside MAVLink 2 datagrams.
fn count_local_position(buf: &[u8]) -> u64 {
    let mut i = 0;
    let mut n = 0;
    while i + 12 <= buf.len() && buf[i] == 0xFD {
        let len = 12 + buf[i + 1] as usize + if buf[i + 2] & 1 != 0 { 13 } else { 0 };
        if u32::from_le_bytes([buf[i + 7], buf[i + 8], buf[i + 9], 0]) == 32 {
            n += 1;
        }
        i += len;
    }
    n
}

async fn receiver(
    sock: UdpSocket,
    frames: Arc<AtomicU64>,
    dgs: Arc<AtomicU64>,
    stop: CancellationToken,
) {
    let mut buf = vec![0u8; 65_536];
    loop {
        tokio::select! {
            _ = stop.cancelled() => return,
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, _)) => {
                    dgs.fetch_add(1, Relaxed);
                    frames.fetch_add(count_local_position(&buf[..n]), Relaxed);
                }
                Err(e) => tracing::warn!(error = %e, "bench receiver error"),
            }
        }
    }
}

/// Runs one fleet size.
pub async fn run_one(n: usize, cfg: &BenchConfig) -> Result<BenchResult, SitlError> {
    let sock = UdpSocket::bind("127.0.0.1:0")
        .await
        .map_err(|source| SitlError::Io {
            what: "binding the bench receiver".into(),
            source,
        })?;
    let to: SocketAddr = sock.local_addr().map_err(|source| SitlError::Io {
        what: "bench receiver address".into(),
        source,
    })?;
    let frames = Arc::new(AtomicU64::new(0));
    let dgs = Arc::new(AtomicU64::new(0));
    let stop = CancellationToken::new();
    let rx_task = tokio::spawn(receiver(sock, frames.clone(), dgs.clone(), stop.clone()));
    let fleet = Fleet::start(FleetConfig {
        vehicles: n,
        autopilot: cfg.autopilot,
        base_port: 0,
        physics_hz: cfg.physics_hz,
        rates: StreamRates {
            position_hz: cfg.rate_hz,
            attitude_hz: cfg.rate_hz,
            ..StreamRates::default()
        },
        send_to: vec![to],
        ..FleetConfig::default()
    })
    .await?;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let s0 = fleet.total_stats();
    let (f0, d0) = (frames.load(Relaxed), dgs.load(Relaxed));
    let c0 = cpu_seconds().unwrap_or(0.0);
    let t0 = std::time::Instant::now();
    tokio::time::sleep(Duration::from_secs_f64(cfg.seconds)).await;
    let wall = t0.elapsed().as_secs_f64();
    let s1 = fleet.total_stats();
    let (f1, d1) = (frames.load(Relaxed), dgs.load(Relaxed));
    let cpu = cpu_seconds().unwrap_or(0.0) - c0;
    let now = fleet.sim_time();
    let sim_lag_ms = fleet
        .vehicles()
        .iter()
        .map(|v| (now - v.truth().t).max(0.0) * 1000.0)
        .fold(0.0, f64::max);
    fleet.shutdown().await;
    stop.cancel();
    let _ = rx_task.await;
    let per = |x: u64| x as f64 / n as f64 / wall;
    let sent_hz = per(s1.tx_local_position - s0.tx_local_position);
    let received_hz = per(f1 - f0);
    Ok(BenchResult {
        vehicles: n,
        requested_hz: cfg.rate_hz,
        sent_hz,
        received_hz,
        datagrams_per_s: (d1 - d0) as f64 / wall,
        overruns_per_s: per(s1.tick_overruns - s0.tick_overruns),
        sim_lag_ms,
        cpu_percent: 100.0 * cpu / wall,
        keeps_up: sent_hz >= 0.95 * cfg.rate_hz
            && received_hz >= 0.95 * cfg.rate_hz
            && sim_lag_ms < 100.0,
    })
}

/// Runs every fleet size in turn.
pub async fn run(cfg: &BenchConfig) -> Result<Vec<BenchResult>, SitlError> {
    let mut out = Vec::new();
    for &n in &cfg.vehicles {
        out.push(run_one(n, cfg).await?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_frames_in_a_bundle() {
        let mut c = crate::codec::Codec::new(1, 1, None);
        let mut buf = Vec::new();
        let m =
            mavlink::dialects::ardupilotmega::MavMessage::LOCAL_POSITION_NED(Default::default());
        let h = mavlink::dialects::ardupilotmega::MavMessage::HEARTBEAT(Default::default());
        c.encode(&m, &mut buf);
        c.encode(&h, &mut buf);
        c.encode(&m, &mut buf);
        assert_eq!(count_local_position(&buf), 2);
    }
}
