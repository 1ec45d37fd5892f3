//! Service names of a process graph. Every name is relative to a domain: the domain goes
//! into the iceoryx2 file prefix (see [`crate::Domain::file_prefix`]), so two graphs never
//! share a service even though the names below are the same in both.

/// Plant → everyone: the true state at the start of each tick ([`crate::PlantState`]).
pub const STATE: &str = "balance/state";
/// Sensor-noise → controllers, logger: the measured state ([`crate::Measurement`]).
pub const MEASUREMENT: &str = "balance/measurement";
/// Every controller → plant, logger: each controller's command ([`crate::Command`]).
pub const COMMAND: &str = "balance/command";

/// Plant and controllers → logger, CLI: what happened besides the data ([`crate::Event`]).
pub const EVENTS: &str = "balance/events";

/// The plant's control-plane server (swap, push, reset, status).
pub const CONTROL: &str = "balance/control";

/// A controller's control-plane server (tune, params): `balance/control/<name>`.
pub fn controller_control(name: &crate::ControllerName) -> String {
    format!("balance/control/{}", name.as_str())
}

/// Event services that wake the waiting side of each hand-off (one per data service).
pub const STATE_READY: &str = "balance/state/ready";
pub const MEASUREMENT_READY: &str = "balance/measurement/ready";
pub const COMMAND_READY: &str = "balance/command/ready";
pub const EVENTS_READY: &str = "balance/events/ready";

/// How many controllers a graph supports at once (publishers on `balance/command`).
pub const MAX_CONTROLLERS: usize = 16;
/// How many subscribers a data service supports (controllers, logger, CLI clients).
pub const MAX_SUBSCRIBERS: usize = 32;
/// Samples a subscriber can hold before the oldest is overwritten. Large enough that a
/// shadow controller or the logger can fall behind by a few hundred milliseconds at 10 kHz
/// without losing a sample.
pub const SUBSCRIBER_BUFFER: usize = 4096;
