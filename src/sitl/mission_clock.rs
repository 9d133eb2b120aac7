//! The daemons' mission clocks on the mock's clock, as the daemons recorded them
//! (`aviary uav --mission-clock-csv`: `t_autopilot_s,mission_s`). The scenario's scripted
//! obstacles move on the mission clock (the coordinator's barrier time, carried by every
//! daemon between goals, stopped while a mission waits for MISSION_START or is paused); the
//! mock's ground truth is on the autopilot's clock. A flight is checked with each UAV's
//! obstacles where its own daemon placed them, read off its record, never guessed from the
//! end of the flight (a landing or a silent coordinator ends the goals early, and a wait for
//! MISSION_START moves the start).

/// Mission seconds from which [`FleetClocks::spread_s`] compares the daemons' clocks: the
/// first goal is stamped up to a goal period into the mission, so a clock starts with a jump
/// that the record's rows, [`CLOCK_ROW_PERIOD_S`](crate::uav::run::CLOCK_ROW_PERIOD_S)
/// apart, show as a ramp.
pub const SPREAD_FROM_S: f64 = 1.0;

/// One daemon's record: its mission clock at autopilot times, in time order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionClock {
    /// (autopilot s, mission s), autopilot times increasing.
    rows: Vec<(f64, f64)>,
}

impl MissionClock {
    /// The record from its CSV text; rows that do not parse, and rows whose autopilot time
    /// does not increase (a rebooted autopilot's), are skipped.
    pub fn parse(csv: &str) -> MissionClock {
        let mut rows: Vec<(f64, f64)> = Vec::new();
        for line in csv.lines().skip(1) {
            let mut f = line.split(',').map(|x| x.trim().parse::<f64>());
            let (Some(Ok(t)), Some(Ok(m)), None) = (f.next(), f.next(), f.next()) else {
                continue;
            };
            if t.is_finite() && m.is_finite() && rows.last().is_none_or(|&(t0, _)| t > t0) {
                rows.push((t, m));
            }
        }
        MissionClock { rows }
    }

    /// True when the record holds no row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The mission time at autopilot time `t_s`: interpolated between rows; 0 before the
    /// first (the daemon had no fix yet, so no mission); past the last, carried on at the
    /// rate of the last two rows (the clock running, 1, or standing, 0).
    pub fn at(&self, t_s: f64) -> f64 {
        let i = self.rows.partition_point(|&(t, _)| t <= t_s);
        match (i, self.rows.len()) {
            (_, 0) | (0, _) => 0.0,
            (i, n) if i == n => {
                let (t1, m1) = self.rows[n - 1];
                let rate = match n {
                    1 => 0.0,
                    _ => {
                        let (t0, m0) = self.rows[n - 2];
                        ((m1 - m0) / (t1 - t0)).clamp(0.0, 1.0)
                    }
                };
                m1 + rate * (t_s - t1)
            }
            (i, _) => {
                let ((t0, m0), (t1, m1)) = (self.rows[i - 1], self.rows[i]);
                m0 + (m1 - m0) * (t_s - t0) / (t1 - t0)
            }
        }
    }

    /// The first autopilot time at which the mission clock reads `mission_s` or more.
    pub fn when(&self, mission_s: f64) -> Option<f64> {
        let i = self.rows.iter().position(|&(_, m)| m >= mission_s)?;
        let (t1, m1) = self.rows[i];
        Some(match i {
            0 => t1,
            _ => {
                let (t0, m0) = self.rows[i - 1];
                if m1 > m0 {
                    t0 + (t1 - t0) * (mission_s - m0) / (m1 - m0)
                } else {
                    t1
                }
            }
        })
    }

    /// When, on the autopilot's clock, the mission clock read 0: the first running row's
    /// autopilot time minus its mission time (None before the mission started).
    pub fn start_s(&self) -> Option<f64> {
        self.rows
            .iter()
            .find(|&&(_, m)| m > 0.0)
            .map(|&(t, m)| t - m)
    }
}

/// Every UAV's record, index i = UAV i + 1; a UAV without one (its daemon wrote none) is
/// placed on the median of the others.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FleetClocks {
    clocks: Vec<MissionClock>,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

impl FleetClocks {
    /// The records of UAVs 1..=n in order (empty for a UAV without one).
    pub fn new(clocks: Vec<MissionClock>) -> Self {
        FleetClocks { clocks }
    }

    /// The UAVs (1-based ids) without a record.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.clocks.len())
            .filter(|&i| self.clocks[i].is_empty())
            .map(|i| i + 1)
            .collect()
    }

    /// The mission time UAV `i + 1`'s daemon placed the obstacles at when the mock read `t_s`.
    pub fn at(&self, i: usize, t_s: f64) -> f64 {
        match self.clocks.get(i) {
            Some(c) if !c.is_empty() => c.at(t_s),
            _ => self.median_at(t_s),
        }
    }

    /// The median over the UAVs with a record at mock time `t_s` (0 when none has one).
    pub fn median_at(&self, t_s: f64) -> f64 {
        median(self.recorded().map(|c| c.at(t_s)).collect()).unwrap_or(0.0)
    }

    /// The mock time the mission clock read 0 (the median over the daemons), once it started.
    pub fn start_s(&self) -> Option<f64> {
        median(self.recorded().filter_map(MissionClock::start_s).collect())
    }

    /// The mock time the mission clock reached `mission_s` (the median over the daemons).
    pub fn when(&self, mission_s: f64) -> Option<f64> {
        median(self.recorded().filter_map(|c| c.when(mission_s)).collect())
    }

    /// How far apart the daemons' mission clocks were at the mock times `times_s` (largest
    /// minus smallest, the worst time), once every recorded one has run for
    /// [`SPREAD_FROM_S`]: 0 for one daemon.
    pub fn spread_s(&self, times_s: impl Iterator<Item = f64>) -> f64 {
        let mut worst = 0.0f64;
        for t in times_s {
            let at: Vec<f64> = self.recorded().map(|c| c.at(t)).collect();
            if at.iter().all(|&m| m >= SPREAD_FROM_S) {
                let (lo, hi) = at
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &m| {
                        (lo.min(m), hi.max(m))
                    });
                if hi >= lo {
                    worst = worst.max(hi - lo);
                }
            }
        }
        worst
    }

    fn recorded(&self) -> impl Iterator<Item = &MissionClock> {
        self.clocks.iter().filter(|c| !c.is_empty())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clock(rows: &[(f64, f64)]) -> MissionClock {
        let mut csv = String::from("t_autopilot_s,mission_s\n");
        for (t, m) in rows {
            csv.push_str(&format!("{t},{m}\n"));
        }
        MissionClock::parse(&csv)
    }

    #[test]
    fn a_clock_that_waits_runs_pauses_and_runs_again_is_read_between_its_rows() {
        // Waiting for MISSION_START until 20 s, running, paused from 30 to 35 s, running.
        let c = clock(&[
            (10.0, 0.0),
            (20.0, 0.0),
            (30.0, 10.0),
            (35.0, 10.0),
            (40.0, 15.0),
        ]);
        assert_eq!(c.at(5.0), 0.0);
        assert_eq!(c.at(15.0), 0.0);
        assert!((c.at(25.0) - 5.0).abs() < 1e-12);
        assert!((c.at(32.0) - 10.0).abs() < 1e-12);
        assert!((c.at(38.0) - 13.0).abs() < 1e-12);
        // Past the end it runs on at the last rate.
        assert!((c.at(42.0) - 17.0).abs() < 1e-12);
        assert_eq!(c.start_s(), Some(20.0));
        assert!((c.when(12.0).unwrap() - 37.0).abs() < 1e-12);
        assert_eq!(c.when(16.0), None);
    }

    #[test]
    fn a_held_clock_stands_past_its_last_row() {
        // A landing: the goals stopped, the clock held at 50 s.
        let c = clock(&[(60.0, 50.0), (61.0, 50.0)]);
        assert_eq!(c.at(100.0), 50.0);
    }

    #[test]
    fn rows_that_do_not_parse_or_go_back_are_skipped() {
        let c = MissionClock::parse("t_autopilot_s,mission_s\n1,0\nx,y\n2,1,9\n0.5,3\n3,1\n");
        assert_eq!(c.rows, vec![(1.0, 0.0), (3.0, 1.0)]);
    }

    #[test]
    fn a_uav_without_a_record_is_placed_on_the_others_median() {
        let a = clock(&[(0.0, 0.0), (10.0, 0.0), (20.0, 10.0)]);
        let b = clock(&[(0.0, 0.0), (10.2, 0.0), (20.2, 10.0)]);
        let c = clock(&[(0.0, 0.0), (10.1, 0.0), (20.1, 10.0)]);
        let f = FleetClocks::new(vec![a, MissionClock::default(), b, c]);
        assert_eq!(f.missing(), vec![2]);
        assert!((f.at(1, 15.0) - 4.9).abs() < 1e-9, "{}", f.at(1, 15.0));
        assert!((f.start_s().unwrap() - 10.1).abs() < 1e-9);
        let spread = f.spread_s([15.0, 18.0].into_iter());
        assert!((spread - 0.2).abs() < 1e-9, "{spread}");
    }
}
