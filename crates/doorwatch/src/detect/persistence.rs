//! `k`-of-`n` persistence of fault flags, one filter per door.

use super::Persistence;
use serde::{Deserialize, Serialize};

/// Alarm when at least `k` of the last `n` operations of one door were faulty.
///
/// Keep one filter per door, feed it each operation's fault flag in time order with
/// [`push`](Self::push). Before `n` operations have been seen the window is the
/// operations seen so far (so an alarm can still be raised once `k` faults arrive).
/// Serialisable, so a service can persist it between restarts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PersistenceFilter {
    rule: Persistence,
    /// Bit `j` = fault flag of the operation `j` steps back (bit 0 the latest).
    history: u64,
    seen: u32,
}

impl PersistenceFilter {
    /// A filter with no history. `rule` should have passed [`Persistence::check`]; an
    /// out-of-range `n` is clamped to `1..=64` and `k` to `1..=n`.
    pub fn new(rule: Persistence) -> Self {
        let n = rule.n.clamp(1, Persistence::MAX_WINDOW);
        let k = rule.k.clamp(1, n);
        PersistenceFilter {
            rule: Persistence { k, n },
            history: 0,
            seen: 0,
        }
    }

    /// The `k/n` rule.
    pub fn rule(&self) -> Persistence {
        self.rule
    }

    /// Records one operation's fault flag; returns whether the alarm is raised.
    pub fn push(&mut self, fault: bool) -> bool {
        let mask = if self.rule.n == 64 {
            u64::MAX
        } else {
            (1u64 << self.rule.n) - 1
        };
        self.history = ((self.history << 1) | u64::from(fault)) & mask;
        self.seen = self.seen.saturating_add(1);
        self.alarm()
    }

    /// Whether at least `k` of the remembered flags are faults.
    pub fn alarm(&self) -> bool {
        self.faults() as usize >= self.rule.k
    }

    /// Faults in the current window.
    pub fn faults(&self) -> u32 {
        self.history.count_ones()
    }

    /// Operations seen since creation or the last [`reset`](Self::reset).
    pub fn seen(&self) -> u32 {
        self.seen
    }

    /// Forgets the history (e.g. after maintenance).
    pub fn reset(&mut self) {
        self.history = 0;
        self.seen = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_of_one_follows_the_flags() {
        let mut f = PersistenceFilter::new(Persistence::default());
        for flag in [false, true, false, true, true, false] {
            assert_eq!(f.push(flag), flag);
        }
    }

    #[test]
    fn two_of_three_needs_two_recent_faults() {
        let mut f = PersistenceFilter::new(Persistence { k: 2, n: 3 });
        let flags = [
            true, false, false, true, false, true, true, false, false, false,
        ];
        let want = [
            false, false, false, false, false, true, true, true, false, false,
        ];
        for (i, (&flag, &w)) in flags.iter().zip(&want).enumerate() {
            assert_eq!(f.push(flag), w, "step {i}");
        }
        f.reset();
        assert_eq!(f.faults(), 0);
        assert_eq!(f.seen(), 0);
    }

    #[test]
    fn full_width_window() {
        let mut f = PersistenceFilter::new(Persistence { k: 64, n: 64 });
        for i in 0..63 {
            assert!(!f.push(true), "step {i}");
        }
        assert!(f.push(true));
        assert!(!f.push(false));
    }
}
