//! Events: what happened in a run besides the per-tick data — swaps, tunes, pushes, resets,
//! watchdog trips, deadline misses, rejected commands, falls, controllers joining and leaving,
//! the plant starved of measurements and fed again.
//! Published on `balance/events` by the plant (and by controllers for their own tunes), so a
//! logger shows them on the same timelines as the data.

use iceoryx2::prelude::ZeroCopySend;

use crate::name::ControllerName;

/// Longest event text in bytes (UTF-8, NUL-padded).
pub const EVENT_TEXT_MAX: usize = 192;

/// What an [`Event`] reports.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// The active controller changed: `controller` is the new one, `previous` the old one,
    /// `value` the torque step at the swap [N·m].
    Swap = 1,
    /// A controller's parameter changed: `controller` is the one tuned.
    Tune = 2,
    /// An impulse was applied: `value` [N·s].
    Push = 3,
    /// The plant was reset: `value` is the new pitch [rad].
    Reset = 4,
    /// The watchdog replaced the active controller (`previous`) with the fallback.
    Watchdog = 5,
    /// The active command of a tick came late: `value` is the miss count so far.
    DeadlineMiss = 6,
    /// A command was refused as garbage: `controller` is its sender.
    Rejected = 7,
    /// The robot fell.
    Fall = 8,
    /// A controller was seen for the first time.
    Joined = 9,
    /// A controller stopped answering.
    Left = 10,
    /// The plant is starved: no measurement for `plant.starvation_hold_ms`, so no
    /// controller can answer; it ramps the torque to zero. `value` is the torque held [N·m].
    Starved = 11,
    /// Measurements are back after a starvation: `value` is how long it lasted [ms].
    Fed = 12,
}

impl EventKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        use EventKind::*;
        [
            Swap,
            Tune,
            Push,
            Reset,
            Watchdog,
            DeadlineMiss,
            Rejected,
            Fall,
            Joined,
            Left,
            Starved,
            Fed,
        ]
        .into_iter()
        .find(|k| *k as u32 == v)
    }

    pub fn name(self) -> &'static str {
        match self {
            EventKind::Swap => "swap",
            EventKind::Tune => "tune",
            EventKind::Push => "push",
            EventKind::Reset => "reset",
            EventKind::Watchdog => "watchdog",
            EventKind::DeadlineMiss => "deadline-miss",
            EventKind::Rejected => "rejected",
            EventKind::Fall => "fall",
            EventKind::Joined => "joined",
            EventKind::Left => "left",
            EventKind::Starved => "starved",
            EventKind::Fed => "fed",
        }
    }
}

/// C layout (288 bytes): `uint64_t seq, sim_time_nanos; uint32_t kind, _reserved;
/// uint8_t controller[32], previous[32]; double value; uint8_t text[192];`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("balance::Event")]
pub struct Event {
    /// The tick at which it happened.
    pub seq: u64,
    pub sim_time_nanos: u64,
    /// An [`EventKind`] as its number.
    pub kind: u32,
    pub _reserved: u32,
    pub controller: ControllerName,
    pub previous: ControllerName,
    pub value: f64,
    /// A sentence for people, e.g. "swap pid -> lqr (bumpless), torque step 0.002 N·m".
    pub text: [u8; EVENT_TEXT_MAX],
}

impl Event {
    /// An event with `text` (cut at a character boundary to fit).
    pub fn new(kind: EventKind, seq: u64, sim_time_nanos: u64, text: &str) -> Self {
        let mut bytes = [0u8; EVENT_TEXT_MAX];
        let mut end = text.len().min(EVENT_TEXT_MAX - 1);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self {
            seq,
            sim_time_nanos,
            kind: kind as u32,
            _reserved: 0,
            controller: ControllerName::NONE,
            previous: ControllerName::NONE,
            value: 0.0,
            text: bytes,
        }
    }

    pub fn kind(&self) -> Option<EventKind> {
        EventKind::from_u32(self.kind)
    }

    /// The text; bytes that are not UTF-8 (a corrupt message) read as empty.
    pub fn text(&self) -> &str {
        let len = self
            .text
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(EVENT_TEXT_MAX);
        std::str::from_utf8(&self.text[..len]).unwrap_or("")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_cut_at_a_character_boundary() {
        let long = "é".repeat(200);
        let e = Event::new(EventKind::Tune, 1, 2, &long);
        assert!(e.text().len() < EVENT_TEXT_MAX);
        assert!(e.text().chars().all(|c| c == 'é'));
        assert_eq!(e.kind(), Some(EventKind::Tune));
        assert_eq!(std::mem::size_of::<Event>(), 288);
    }
}
