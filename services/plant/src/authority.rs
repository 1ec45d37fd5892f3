//! Who is in charge: the active controller, swaps with their transition ramp, and the
//! watchdog that falls back when the active controller misses deadlines, sends garbage or
//! dies. Pure logic (no IPC, no clock), so every rule here is unit-tested.
//!
//! A bumpless swap blends: on the first tick of the new controller the plant applies the
//! torque it applied last, and the difference to the new controller's command decays
//! linearly to zero over `transition_ms`. Controllers with internal state also track the
//! applied torque while in shadow mode (see the PID), so the difference is small to begin
//! with; the ramp covers stateless ones. A hard swap applies the new command at once.

use balance_types::control::Transition;
use balance_types::ControllerName;
use serde::Serialize;

/// Why the active controller changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SwapReason {
    Request,
    Watchdog,
}

/// The record of the last swap, as `balance status` shows it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SwapRecord {
    pub tick: u64,
    pub from: ControllerName,
    pub to: ControllerName,
    pub transition: &'static str,
    pub reason: SwapReason,
    /// Applied torque on the swap's first tick minus the tick before [N·m]; `None` until the
    /// new controller's first command arrived.
    pub torque_step_nm: Option<f64>,
    /// Loop latency of the swap's first tick [µs] (state published → command received).
    pub latency_us: Option<f64>,
    /// The last tick the previous controller answered (for a watchdog swap: how long the
    /// plant went without it).
    pub from_last_tick: Option<u64>,
}

#[derive(Debug, Clone, Copy)]
struct Ramp {
    start_tick: u64,
    ticks: u64,
    /// Torque applied before the swap minus the new controller's first command; known once
    /// that command arrives.
    offset_nm: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct Authority {
    active: ControllerName,
    fallback: Option<ControllerName>,
    watchdog_ticks: u32,
    transition_ticks: u64,
    consecutive_misses: u32,
    ramp: Option<Ramp>,
    last_swap: Option<SwapRecord>,
    watchdog_events: u64,
}

impl Authority {
    pub fn new(
        active: ControllerName,
        fallback: Option<ControllerName>,
        watchdog_ticks: u32,
        transition_ticks: u64,
    ) -> Self {
        Self {
            active,
            fallback,
            watchdog_ticks: watchdog_ticks.max(1),
            transition_ticks,
            consecutive_misses: 0,
            ramp: None,
            last_swap: None,
            watchdog_events: 0,
        }
    }

    /// The controller whose commands are applied; [`ControllerName::NONE`] means zero torque.
    pub fn active(&self) -> ControllerName {
        self.active
    }

    pub fn fallback(&self) -> Option<ControllerName> {
        self.fallback
    }

    pub fn last_swap(&self) -> Option<SwapRecord> {
        self.last_swap
    }

    pub fn watchdog_events(&self) -> u64 {
        self.watchdog_events
    }

    /// Makes `to` active from tick `tick` on.
    pub fn swap(
        &mut self,
        to: ControllerName,
        transition: Transition,
        tick: u64,
        reason: SwapReason,
    ) {
        self.last_swap = Some(SwapRecord {
            tick,
            from: self.active,
            to,
            transition: transition.name(),
            reason,
            torque_step_nm: None,
            latency_us: None,
            from_last_tick: None,
        });
        self.active = to;
        self.consecutive_misses = 0;
        self.ramp = match transition {
            Transition::Bumpless if self.transition_ticks > 0 => Some(Ramp {
                start_tick: tick,
                ticks: self.transition_ticks,
                offset_nm: None,
            }),
            _ => None,
        };
    }

    /// The torque to apply at `tick` given the active controller's (saturated) command and
    /// the torque applied over the previous tick.
    pub fn on_command(&mut self, tick: u64, commanded_nm: f64, previous_applied_nm: f64) -> f64 {
        self.consecutive_misses = 0;
        let applied = match &mut self.ramp {
            Some(ramp) => {
                let offset = *ramp
                    .offset_nm
                    .get_or_insert(previous_applied_nm - commanded_nm);
                let elapsed = tick.saturating_sub(ramp.start_tick);
                if elapsed >= ramp.ticks {
                    self.ramp = None;
                    commanded_nm
                } else {
                    commanded_nm + offset * (1.0 - elapsed as f64 / ramp.ticks as f64)
                }
            }
            None => commanded_nm,
        };
        if let Some(swap) = &mut self.last_swap {
            if swap.torque_step_nm.is_none() {
                swap.torque_step_nm = Some(applied - previous_applied_nm);
            }
        }
        applied
    }

    /// Notes what the loop measured about the last swap: the previous controller's last
    /// answered tick, and the latency of the swap's first tick.
    pub fn note_swap(&mut self, from_last_tick: Option<u64>, latency_us: Option<f64>) {
        if let Some(swap) = &mut self.last_swap {
            swap.from_last_tick = swap.from_last_tick.or(from_last_tick);
            swap.latency_us = swap.latency_us.or(latency_us);
        }
    }

    /// Counts a missed deadline of the active controller; true when the watchdog must act.
    pub fn on_miss(&mut self) -> bool {
        if self.active.is_none() {
            return false;
        }
        self.consecutive_misses += 1;
        self.consecutive_misses >= self.watchdog_ticks
    }

    /// The watchdog's decision: switch to the fallback if `fallback_alive`; with no live
    /// fallback, keep the active controller if it may still answer (`active_usable`: its
    /// process lives and its commands are not garbage — late commands beat zero torque),
    /// else switch to no controller (zero torque). Returns the controller now active.
    pub fn fail_over(
        &mut self,
        tick: u64,
        fallback_alive: bool,
        active_usable: bool,
    ) -> ControllerName {
        self.watchdog_events += 1;
        let to = match self.fallback {
            Some(f) if fallback_alive && f != self.active => f,
            _ if active_usable => {
                self.consecutive_misses = 0;
                return self.active;
            }
            _ => ControllerName::NONE,
        };
        self.swap(to, Transition::Bumpless, tick, SwapReason::Watchdog);
        to
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name(s: &str) -> ControllerName {
        ControllerName::new(s).unwrap()
    }

    #[test]
    fn bumpless_ramps_and_hard_steps() {
        for (transition, first, later) in [
            (Transition::Bumpless, 0.5, 0.1),
            (Transition::Hard, 0.1, 0.1),
        ] {
            let mut a = Authority::new(name("pid"), None, 5, 10);
            a.swap(name("lqr"), transition, 100, SwapReason::Request);
            // The old loop applied 0.5 N·m; the new controller asks for 0.1.
            assert!(
                (a.on_command(100, 0.1, 0.5) - first).abs() < 1e-12,
                "{transition:?}"
            );
            let mid = a.on_command(105, 0.1, 0.0);
            if transition == Transition::Bumpless {
                assert!((mid - (0.1 + 0.4 * 0.5)).abs() < 1e-12, "halfway: {mid}");
            }
            assert_eq!(a.on_command(110, 0.1, 0.0), later);
            let step = a.last_swap().unwrap().torque_step_nm.unwrap();
            assert!((step - (first - 0.5)).abs() < 1e-12);
        }
    }

    #[test]
    fn watchdog_counts_consecutive_misses_and_falls_back() {
        let mut a = Authority::new(name("lqr"), Some(name("pid")), 3, 0);
        assert!(!a.on_miss());
        assert!(!a.on_miss());
        a.on_command(2, 0.0, 0.0);
        assert!(!a.on_miss(), "a command in between resets the count");
        assert!(!a.on_miss());
        assert!(a.on_miss());
        assert_eq!(a.fail_over(5, true, true), name("pid"));
        assert_eq!(a.last_swap().unwrap().reason, SwapReason::Watchdog);
        // The fallback is late too but alive: late commands beat zero torque.
        assert_eq!(a.fail_over(8, true, true), name("pid"));
        assert_eq!(a.last_swap().unwrap().tick, 5, "no swap happened");
        // The fallback dies or sends garbage: nothing is left but zero torque.
        assert_eq!(a.fail_over(9, true, false), ControllerName::NONE);
        assert!(!a.on_miss(), "no controller, no deadline to miss");
        assert_eq!(a.watchdog_events(), 3);
        let mut b = Authority::new(name("lqr"), Some(name("pid")), 3, 0);
        assert_eq!(
            b.fail_over(1, false, false),
            ControllerName::NONE,
            "dead fallback, dead active"
        );
        assert_eq!(b.active(), ControllerName::NONE);
    }
}
