//! The ground-truth CSV writer: `t,id,x,y,z,vx,vy,vz`, fleet ENU, rows sorted by (t, id).
//!
//! Vehicles run concurrently, so samples arrive slightly out of order; the writer holds them
//! back for a short reorder window before writing, and writes everything left on shutdown.

use crate::vehicle::TruthSample;
use std::collections::BTreeMap;
use std::io::Write;
use tokio::sync::mpsc;

/// The CSV header, exactly.
pub const HEADER: &str = "t,id,x,y,z,vx,vy,vz";
/// Samples are held back this many periods to put rows from different vehicles in order.
pub const REORDER_SAMPLES: u64 = 20;

/// Formats one CSV row (no newline).
pub fn row(s: &TruthSample, period: f64) -> String {
    format!(
        "{:.3},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
        s.k as f64 * period,
        s.id,
        s.pos[0],
        s.pos[1],
        s.pos[2],
        s.vel[0],
        s.vel[1],
        s.vel[2]
    )
}

/// Writes samples from `rx` to `w` until every sender is gone; returns the rows written.
pub async fn write_csv<W: Write>(
    mut w: W,
    mut rx: mpsc::UnboundedReceiver<TruthSample>,
    period: f64,
) -> std::io::Result<u64> {
    writeln!(w, "{HEADER}")?;
    let mut pending: BTreeMap<(u64, u8), TruthSample> = BTreeMap::new();
    let mut max_k = 0;
    let mut rows = 0;
    while let Some(s) = rx.recv().await {
        max_k = max_k.max(s.k);
        pending.insert((s.k, s.id), s);
        while let Some(entry) = pending.first_entry() {
            if entry.key().0 + REORDER_SAMPLES > max_k {
                break;
            }
            writeln!(w, "{}", row(&entry.remove(), period))?;
            rows += 1;
        }
    }
    for s in pending.values() {
        writeln!(w, "{}", row(s, period))?;
        rows += 1;
    }
    w.flush()?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn rows_come_out_sorted_with_the_exact_header() {
        let (tx, rx) = mpsc::unbounded_channel();
        // Vehicle 2 runs 5 samples ahead of vehicle 1: disorder within the reorder window.
        let order = (0..35u64).flat_map(|j| [(j, 2u8), (j.wrapping_sub(5), 1u8)]);
        for (k, id) in order.filter(|&(k, _)| k < 30) {
            {
                tx.send(TruthSample {
                    k,
                    t: k as f64 * 0.1,
                    id,
                    pos: [id as f64, 0.0, k as f64],
                    ..Default::default()
                })
                .unwrap();
            }
        }
        drop(tx);
        let mut buf = Vec::new();
        let n = write_csv(&mut buf, rx, 0.1).await.unwrap();
        assert_eq!(n, 60);
        let text = String::from_utf8(buf).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], HEADER);
        assert_eq!(
            lines[1],
            "0.000,1,1.0000,0.0000,0.0000,0.0000,0.0000,0.0000"
        );
        assert!(lines[2].starts_with("0.000,2,"));
        assert!(lines[60].starts_with("2.900,2,"));
    }
}
