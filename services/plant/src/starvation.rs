//! Starvation: the plant waits on a tick whose measurement has not arrived either, so no
//! controller can answer it — the fault is upstream (sensor-noise dead, being restarted, or
//! stalled), not the active controller's. Pure logic (no IPC, no clock), unit-tested like
//! [`crate::authority`].
//!
//! The safe command (argued in ARCHITECTURE.md, "Faults"): from the first such tick the
//! plant holds the torque it applied last for `hold` ticks — right for a short gap such as
//! a sensor restart or a stall of the machine; then it is *starved*: the torque ramps
//! linearly from the held value to zero over `ramp` ticks and stays zero, so that a stale
//! command never drives the wheels for long. The spell ends with the first tick whose
//! measurement did arrive; the controller's next command is then applied as it is.
//! Misses within a spell are not the active controller's fault: the plant does not count
//! them towards the watchdog.

use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Spell {
    /// The first tick whose measurement had not arrived by its deadline.
    since: u64,
    /// The torque applied over the tick before it [N·m], held and then ramped down.
    held_nm: f64,
    /// The tick at which the hold ran out and the ramp began.
    starved_at: Option<u64>,
}

/// What a tick changed, for the plant to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Change {
    None,
    /// Starvation began: no measurement since tick `since`; `held_nm` now ramps to zero.
    Began {
        since: u64,
        held_nm: f64,
    },
    /// Measurements are back after `unmeasured_ticks` ticks without, of which
    /// `starved_ticks` were under the safe command (0: the gap ended within the hold).
    Ended {
        unmeasured_ticks: u64,
        starved_ticks: u64,
    },
}

/// Counts of a run, for `balance status` and the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StarvationStats {
    /// Deadline misses whose measurement had not arrived either (the sensor's fault, not
    /// the controller's; a subset of `deadline_misses`).
    pub unmeasured_misses: u64,
    /// How often the hold ran out and the plant ramped to zero torque.
    pub episodes: u64,
    /// Ticks under the safe command (ramping or zero).
    pub starved_ticks: u64,
    /// The longest run of ticks without a measurement, the current one included.
    pub longest_unmeasured_ticks: u64,
    /// The tick since which the plant is starved, if it is now.
    pub starved_since_tick: Option<u64>,
}

#[derive(Debug, Clone)]
pub struct Starvation {
    hold_ticks: u64,
    ramp_ticks: u64,
    spell: Option<Spell>,
    stats: StarvationStats,
}

impl Starvation {
    pub fn new(hold_ticks: u64, ramp_ticks: u64) -> Self {
        Self {
            hold_ticks,
            ramp_ticks,
            spell: None,
            stats: StarvationStats::default(),
        }
    }

    /// Tick `k` missed its deadline and its measurement has not arrived; `applied_nm` is the
    /// torque applied over the previous tick. Returns the torque to apply over tick `k`.
    pub fn on_unmeasured(&mut self, k: u64, applied_nm: f64) -> (f64, Change) {
        self.stats.unmeasured_misses += 1;
        let spell = self.spell.get_or_insert(Spell {
            since: k,
            held_nm: applied_nm,
            starved_at: None,
        });
        let unmeasured = k.saturating_sub(spell.since) + 1;
        self.stats.longest_unmeasured_ticks = self.stats.longest_unmeasured_ticks.max(unmeasured);
        if unmeasured <= self.hold_ticks {
            return (spell.held_nm, Change::None);
        }
        let mut change = Change::None;
        let starved_at = match spell.starved_at {
            Some(at) => at,
            None => {
                spell.starved_at = Some(k);
                change = Change::Began {
                    since: spell.since,
                    held_nm: spell.held_nm,
                };
                self.stats.episodes += 1;
                self.stats.starved_since_tick = Some(k);
                k
            }
        };
        self.stats.starved_ticks += 1;
        // The first starved tick is the ramp's first step; after `ramp` steps it is zero.
        let step = k - starved_at + 1;
        let torque = if step >= self.ramp_ticks {
            0.0
        } else {
            spell.held_nm * (1.0 - step as f64 / self.ramp_ticks as f64)
        };
        (torque, change)
    }

    /// Tick `k`'s measurement has arrived (its command came, or the miss was the
    /// controller's own): a spell without measurements ends.
    pub fn on_measured(&mut self, k: u64) -> Change {
        let Some(spell) = self.spell.take() else {
            return Change::None;
        };
        self.stats.starved_since_tick = None;
        Change::Ended {
            unmeasured_ticks: k.saturating_sub(spell.since),
            starved_ticks: spell.starved_at.map(|s| k.saturating_sub(s)).unwrap_or(0),
        }
    }

    pub fn stats(&self) -> StarvationStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Torques of ticks 10.. when ticks `10..10 + n` lack their measurement, held 0.5 N·m.
    fn spell(hold: u64, ramp: u64, n: u64) -> (Starvation, Vec<f64>, Vec<Change>) {
        let mut s = Starvation::new(hold, ramp);
        let (mut torques, mut changes) = (Vec::new(), Vec::new());
        let mut applied = 0.5;
        for k in 10..10 + n {
            let (t, c) = s.on_unmeasured(k, applied);
            applied = t;
            torques.push(t);
            changes.push(c);
        }
        (s, torques, changes)
    }

    #[test]
    fn holds_then_ramps_to_zero_and_stays() {
        // (hold, ramp, ticks without measurement, expected torques)
        let cases: &[(u64, u64, u64, &[f64])] = &[
            (3, 4, 9, &[0.5, 0.5, 0.5, 0.375, 0.25, 0.125, 0.0, 0.0, 0.0]),
            (0, 2, 3, &[0.25, 0.0, 0.0]),
            (2, 0, 4, &[0.5, 0.5, 0.0, 0.0]),
            (5, 10, 5, &[0.5; 5]),
        ];
        for (hold, ramp, n, expect) in cases {
            let (s, torques, changes) = spell(*hold, *ramp, *n);
            assert_eq!(torques, *expect, "hold {hold}, ramp {ramp}");
            let began: Vec<_> = changes.iter().filter(|c| **c != Change::None).collect();
            let starved = *n > *hold;
            assert_eq!(began.len(), starved as usize, "one event per episode");
            if starved {
                assert_eq!(
                    *began[0],
                    Change::Began {
                        since: 10,
                        held_nm: 0.5
                    }
                );
            }
            let st = s.stats();
            assert_eq!(st.unmeasured_misses, *n);
            assert_eq!(st.episodes, starved as u64);
            assert_eq!(st.starved_ticks, n.saturating_sub(*hold));
            assert_eq!(st.longest_unmeasured_ticks, *n);
            assert_eq!(st.starved_since_tick, starved.then_some(10 + hold));
        }
    }

    #[test]
    fn measurements_end_a_spell_and_a_new_one_holds_the_new_torque() {
        let (mut s, _, _) = spell(2, 4, 4);
        assert_eq!(s.stats().starved_since_tick, Some(12));
        assert_eq!(
            s.on_measured(14),
            Change::Ended {
                unmeasured_ticks: 4,
                starved_ticks: 2
            }
        );
        assert_eq!(s.on_measured(15), Change::None, "nothing to end");
        assert_eq!(s.stats().starved_since_tick, None);
        // A short gap within the hold ends without having starved.
        assert_eq!(s.on_unmeasured(20, -0.2), (-0.2, Change::None));
        assert_eq!(
            s.on_measured(21),
            Change::Ended {
                unmeasured_ticks: 1,
                starved_ticks: 0
            }
        );
        let st = s.stats();
        assert_eq!(
            (
                st.episodes,
                st.unmeasured_misses,
                st.longest_unmeasured_ticks
            ),
            (1, 5, 4)
        );
    }
}
