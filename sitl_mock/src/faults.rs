//! Link faults on demand: random drops, added latency, outage windows and a vehicle that stops
//! answering (all from the command line), and a link cut requested at run time (the
//! `SIM_LINK_CUT_S` parameter). Pure and seeded: the same seed gives the same faults; times are
//! simulated seconds.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A time window `[start_s, end_s)` in simulated seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Start, s.
    pub start_s: f64,
    /// End, s.
    pub end_s: f64,
}

impl Window {
    /// True if `t` lies in the window.
    pub fn contains(&self, t: f64) -> bool {
        t >= self.start_s && t < self.end_s
    }
}

/// Faults of one vehicle's link.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultConfig {
    /// Probability in [0, 1] that a datagram is lost, each direction independently. Default 0.
    pub drop_rate: f64,
    /// Added one-way latency, seconds of simulated time, each direction. Default 0.
    pub latency_s: f64,
    /// Windows in which the link is down in both directions. Default none.
    pub outages: Vec<Window>,
    /// From this simulated time on the vehicle neither answers nor sends (it keeps flying on
    /// its own, as a hung companion link would leave it). Default never.
    pub silent_from_s: Option<f64>,
}

/// What happens to one datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Lost.
    Drop,
    /// Delivered at this simulated time (now + latency).
    DeliverAt(f64),
}

/// The fault injector of one vehicle link.
#[derive(Debug, Clone)]
pub struct Faults {
    cfg: FaultConfig,
    rng: StdRng,
    /// A runtime cut (see [`Faults::cut`]): the link is down until this simulated time.
    cut_until_s: Option<f64>,
}

impl Faults {
    /// An injector with its own seeded random stream.
    pub fn new(cfg: FaultConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: StdRng::seed_from_u64(seed),
            cut_until_s: None,
        }
    }

    /// Cuts the link in both directions from `now` for `duration_s` simulated seconds, then
    /// restores it (a runtime fault, like ArduPilot SITL's SIM_* parameters). A new cut replaces
    /// the one in progress; a duration <= 0 (or NaN) restores the link at once.
    pub fn cut(&mut self, now: f64, duration_s: f64) {
        self.cut_until_s = (duration_s > 0.0).then_some(now + duration_s);
    }

    /// True while a runtime cut is in progress at `now`.
    pub fn cut_active(&self, now: f64) -> bool {
        self.cut_until_s.is_some_and(|t| now < t)
    }

    /// True if no fault is configured (lets the hot path skip queueing).
    pub fn is_clean(&self) -> bool {
        self.cfg.drop_rate <= 0.0
            && self.cfg.latency_s <= 0.0
            && self.cfg.outages.is_empty()
            && self.cfg.silent_from_s.is_none()
            && self.cut_until_s.is_none()
    }

    /// True if the vehicle has stopped answering at `now`.
    pub fn silent(&self, now: f64) -> bool {
        self.cfg.silent_from_s.is_some_and(|t| now >= t)
    }

    /// The fate of a datagram crossing the link at `now`.
    pub fn judge(&mut self, now: f64) -> Verdict {
        if self.silent(now)
            || self.cut_active(now)
            || self.cfg.outages.iter().any(|w| w.contains(now))
        {
            return Verdict::Drop;
        }
        if self.cfg.drop_rate > 0.0 && self.rng.random::<f64>() < self.cfg.drop_rate {
            return Verdict::Drop;
        }
        Verdict::DeliverAt(now + self.cfg.latency_s.max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clean_link_delivers_immediately() {
        let mut f = Faults::new(FaultConfig::default(), 1);
        assert!(f.is_clean());
        assert_eq!(f.judge(3.0), Verdict::DeliverAt(3.0));
    }

    #[test]
    fn drop_rate_is_about_right_and_seeded() {
        let cfg = FaultConfig {
            drop_rate: 0.3,
            ..Default::default()
        };
        let mut a = Faults::new(cfg.clone(), 7);
        let mut b = Faults::new(cfg, 7);
        let mut drops = 0;
        for i in 0..10_000 {
            let va = a.judge(i as f64);
            assert_eq!(va, b.judge(i as f64));
            if va == Verdict::Drop {
                drops += 1;
            }
        }
        assert!((2_800..3_200).contains(&drops), "{drops}");
    }

    #[test]
    fn outage_latency_and_silence() {
        let mut f = Faults::new(
            FaultConfig {
                latency_s: 0.05,
                outages: vec![Window {
                    start_s: 2.0,
                    end_s: 3.0,
                }],
                silent_from_s: Some(10.0),
                ..Default::default()
            },
            1,
        );
        assert_eq!(f.judge(1.0), Verdict::DeliverAt(1.05));
        assert_eq!(f.judge(2.5), Verdict::Drop);
        assert_eq!(f.judge(3.0), Verdict::DeliverAt(3.05));
        assert!(!f.silent(9.9));
        assert_eq!(f.judge(10.0), Verdict::Drop);
    }

    #[test]
    fn runtime_cut_drops_for_its_duration_then_restores() {
        let mut f = Faults::new(FaultConfig::default(), 1);
        assert_eq!(f.judge(1.0), Verdict::DeliverAt(1.0));
        f.cut(1.0, 2.5);
        assert!(!f.is_clean());
        assert!(f.cut_active(1.0) && f.cut_active(3.49) && !f.cut_active(3.5));
        assert_eq!(f.judge(1.0), Verdict::Drop);
        assert_eq!(f.judge(3.4), Verdict::Drop);
        assert_eq!(f.judge(3.5), Verdict::DeliverAt(3.5));
        // A zero duration restores at once.
        f.cut(4.0, 10.0);
        assert_eq!(f.judge(5.0), Verdict::Drop);
        f.cut(5.0, 0.0);
        assert_eq!(f.judge(5.0), Verdict::DeliverAt(5.0));
    }
}
