//! The thin iceoryx2 layer every balance process shares: joining a domain, opening the
//! graph's services with limits large enough for many controllers, publishing with a
//! wake-up, waiting with the configured strategy, pacing on the monotonic clock, and
//! cleaning up what dead processes leave behind.
//!
//! Nothing here knows what a plant or a controller is; it moves `#[repr(C)]` values.

pub mod clean;
mod port;
pub mod signal;
pub mod time;

/// Keeps iceoryx2's own log to errors: its warnings (e.g. "no config file was loaded") are
/// not for our users, and everything it reports as an error we report too.
pub fn quiet_iceoryx_logs() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

pub use port::{
    domain_config, CallError, Client, Graph, IpcError, PendingRequest, Publisher, Server,
    Subscriber, Waiter, Wake,
};

/// `eprintln!` that never panics: a process of the graph must not die (and leave the rest
/// of its graph orphaned) because whoever read its stderr went away — `balance launch 2>&1 |
/// head`, or a test that stopped reading. A line that cannot be written is dropped.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let _ = ::std::writeln!(::std::io::stderr(), $($arg)*);
    }};
}
