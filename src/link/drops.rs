//! What the autopilot link dropped, by reason: counted per frame, logged by the link task
//! (rate-limited, and a summary at info level), never a panic.

/// Frames (and fixes) the driver refused, per reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkDrops {
    /// Frames of another system id (a GCS or another vehicle behind a router, or a forger).
    pub other_system: u64,
    /// Frames of our system id from another component than the locked autopilot.
    pub other_component: u64,
    /// Frames before the autopilot's first HEARTBEAT (nothing is locked yet).
    pub before_heartbeat: u64,
    /// Fixes that were not finite or faster than any vehicle of the fleet flies.
    pub fix_speed: u64,
    /// Fixes that jumped: not the motion the previous fix reported.
    pub fix_jump: u64,
    /// Fixes older than the previous one.
    pub fix_out_of_order: u64,
    /// Times a new consistent telemetry stream replaced the old one (not a drop: a warning).
    pub reanchored: u64,
    /// Fixes stamped ahead of the autopilot's clock as seen from ours (a forged future time).
    pub fix_time_ahead: u64,
}

impl LinkDrops {
    /// Every count with its name, in a fixed order (for logs and reports).
    pub fn fields(&self) -> [(&'static str, u64); 8] {
        [
            ("other_system", self.other_system),
            ("other_component", self.other_component),
            ("before_heartbeat", self.before_heartbeat),
            ("fix_speed", self.fix_speed),
            ("fix_jump", self.fix_jump),
            ("fix_out_of_order", self.fix_out_of_order),
            ("reanchored", self.reanchored),
            ("fix_time_ahead", self.fix_time_ahead),
        ]
    }

    /// Frames and fixes dropped, all reasons (a re-anchoring is not a drop).
    pub fn total(&self) -> u64 {
        self.fields()
            .iter()
            .filter(|(name, _)| *name != "reanchored")
            .map(|(_, n)| n)
            .sum()
    }

    /// The fields whose count rose since `before` to a power of two (1, 2, 4, ...): the ones
    /// worth a log line now (a flood of N frames writes log2 N lines per reason).
    pub fn newly_notable(&self, before: &LinkDrops) -> Vec<(&'static str, u64)> {
        self.fields()
            .into_iter()
            .zip(before.fields())
            .filter(|((_, now), (_, was))| {
                now > was && (was + 1..=*now).any(|n| n.is_power_of_two())
            })
            .map(|(f, _)| f)
            .collect()
    }
}

impl std::fmt::Display for LinkDrops {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut first = true;
        for (name, n) in self.fields() {
            if n > 0 {
                if !first {
                    f.write_str(" ")?;
                }
                write!(f, "{name}={n}")?;
                first = false;
            }
        }
        if first {
            f.write_str("none")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notable_at_powers_of_two_only() {
        let mut d = LinkDrops::default();
        let mut lines = 0;
        for _ in 0..1000 {
            let before = d;
            d.fix_jump += 1;
            lines += d.newly_notable(&before).len();
        }
        // 1, 2, 4, ..., 512.
        assert_eq!(lines, 10);
        let before = d;
        d.other_system += 5;
        assert_eq!(d.newly_notable(&before), vec![("other_system", 5)]);
        assert_eq!(d.to_string(), "other_system=5 fix_jump=1000");
        assert_eq!(LinkDrops::default().to_string(), "none");
        d.reanchored += 3;
        assert_eq!(d.total(), 1005, "a re-anchoring is not a drop");
    }
}
