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

pub use port::{domain_config, Graph, IpcError, Publisher, Subscriber, Waiter, Wake};
