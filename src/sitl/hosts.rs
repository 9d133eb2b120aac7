//! How `aviary sitl` spreads its daemons over processes, and how a hosting process's log is
//! split back into one log per daemon. Pure: sizes in, groups out; text in, text out.
//!
//! Each `aviary uav` process costs a tokio runtime with its threads; past a few dozen of them
//! on a small machine the scheduler's switching between processes is most of the work. A host
//! runs the very same daemon code for each of its ids (`aviary uav --id A-B`), each daemon with
//! its own sockets, state and tasks, on one runtime.

use std::ops::RangeInclusive;

/// Up to this many UAVs `auto` starts one process per daemon (as on real companion computers,
/// and as every earlier figure was measured); beyond it, one host per core.
pub const ONE_PROCESS_PER_UAV_UP_TO: usize = 16;

/// The ids each process hosts, in order, as contiguous ranges: `processes` groups of `n`
/// UAVs as even as they divide (at least one process, at most one per UAV).
pub fn groups(n: usize, processes: usize) -> Vec<RangeInclusive<u8>> {
    let p = processes.clamp(1, n.max(1));
    let mut out = Vec::with_capacity(p);
    let mut next = 1usize;
    for k in 0..p {
        let size = n / p + usize::from(k < n % p);
        if size == 0 {
            continue;
        }
        out.push(next as u8..=(next + size - 1) as u8);
        next += size;
    }
    out
}

/// `auto`'s number of processes for `n` UAVs on a machine with `cores` cores.
pub fn auto_processes(n: usize, cores: usize) -> usize {
    if n <= ONE_PROCESS_PER_UAV_UP_TO {
        n
    } else {
        cores.clamp(1, n)
    }
}

/// The daemon a host's log line belongs to: the first `uav=N` field that opens a span or
/// follows a space (`control{uav=3}:`, `link{uav=3 link=...}`, ` uav=3 `). None for lines of
/// the host itself.
pub fn line_uav(line: &str) -> Option<u8> {
    let mut from = 0;
    while let Some(at) = line[from..].find("uav=") {
        let i = from + at;
        let before = line[..i].chars().next_back();
        if matches!(before, Some('{') | Some(' ')) {
            let digits: String = line[i + 4..]
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            return digits.parse().ok();
        }
        from = i + 4;
    }
    None
}

/// A host's log split by daemon: for each id of `ids` the lines that belong to it, in order
/// (its own log, as if it had run alone). The host's own lines go to none of them.
pub fn split_log(text: &str, ids: RangeInclusive<u8>) -> Vec<(u8, String)> {
    let mut out: Vec<(u8, String)> = ids.clone().map(|id| (id, String::new())).collect();
    for line in text.lines() {
        if let Some(id) = line_uav(line).filter(|id| ids.contains(id)) {
            let s = &mut out[(id - ids.start()) as usize].1;
            s.push_str(line);
            s.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_cover_every_uav_once_and_evenly() {
        assert_eq!(groups(5, 2), vec![1..=3, 4..=5]);
        assert_eq!(groups(3, 3), vec![1..=1, 2..=2, 3..=3]);
        assert_eq!(groups(3, 10), vec![1..=1, 2..=2, 3..=3]);
        assert_eq!(groups(249, 1), vec![1..=249]);
        for n in 1..=249usize {
            for p in [1, 2, 3, 7, n] {
                let g = groups(n, p);
                let ids: Vec<u8> = g.iter().flat_map(|r| r.clone()).collect();
                assert_eq!(ids, (1..=n as u8).collect::<Vec<_>>(), "n {n} p {p}");
                let sizes: Vec<usize> = g.iter().map(|r| r.clone().count()).collect();
                assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1);
            }
        }
    }

    #[test]
    fn auto_keeps_one_process_per_uav_for_small_fleets() {
        assert_eq!(auto_processes(12, 2), 12);
        assert_eq!(auto_processes(16, 2), 16);
        assert_eq!(auto_processes(17, 2), 2);
        assert_eq!(auto_processes(250, 8), 8);
        assert_eq!(auto_processes(20, 64), 20);
    }

    #[test]
    fn host_lines_go_to_their_daemon() {
        let log = "\
2026-12-21T04:00:00Z  INFO aviary::uav::run: uav daemon starting uav=12 link=udpout:127.0.0.1:5
2026-12-21T04:00:00Z  INFO aviary: hosting daemons in one process daemons=3 workers=2
2026-12-21T04:00:01Z  WARN link{uav=1 link=udpout:127.0.0.1:4}: aviary::uav::run::link_task: no heartbeat
2026-12-21T04:00:02Z  INFO control{uav=11}: aviary::uav::run::control_task: control loop deadlines (scaled time) late_steps=0
2026-12-21T04:00:02Z  INFO swarm{uav=12}: aviary::swarm: from_uav=11 dropped
2026-12-21T04:00:03Z  INFO control{uav=99}: aviary::uav::run::control_task: not ours
";
        assert_eq!(line_uav("x from_uav=3 y"), None);
        assert_eq!(line_uav("swarm{uav=12}: from_uav=11"), Some(12));
        let split = split_log(log, 11..=12);
        assert_eq!(split.len(), 2);
        assert_eq!(split[0].0, 11);
        assert_eq!(split[0].1.lines().count(), 1);
        assert!(split[0].1.contains("control loop deadlines"));
        assert_eq!(split[1].0, 12);
        assert_eq!(split[1].1.lines().count(), 2);
        assert!(split[1].1.starts_with(
            "2026-12-21T04:00:00Z  INFO aviary::uav::run: uav daemon starting uav=12"
        ));
    }
}
