//! End-to-end tests: each starts the real `balance` binary, whose processes talk over
//! iceoryx2, in a domain of its own, under a watchdog so that a hang fails fast.

mod bench;
mod browser;
mod common;
mod compare;
mod faults;
mod graph;
mod layering;
mod logger;
mod presets;
mod robot;
mod rrd;
mod security;
mod swap;
