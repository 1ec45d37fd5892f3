//! Shared memory and config files are untrusted input. These property tests throw arbitrary
//! bytes at every message's validation and arbitrary text at the config parser: nothing may
//! panic, garbage must be refused, and what is accepted must really be valid.

use balance_types::control::{ControlReply, ControlRequest, RequestKind};
use balance_types::{Command, Config, ControllerName, Event, Measurement, PlantState};
use proptest::prelude::*;

/// A value of `T` made of arbitrary bytes, as a corrupt or hostile writer could leave it in
/// shared memory. Only for plain-data types whose every bit pattern is a valid value.
fn from_bytes<T: Copy>(bytes: &[u8]) -> T {
    assert!(bytes.len() >= std::mem::size_of::<T>());
    // SAFETY: the test types are #[repr(C)] structs of integers, floats and byte arrays, for
    // which every bit pattern is valid; read_unaligned copes with the Vec's alignment.
    unsafe { std::ptr::read_unaligned(bytes.as_ptr() as *const T) }
}

/// The largest message, the control reply.
const MAX_SIZE: usize = std::mem::size_of::<ControlReply>();

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn messages_from_garbage_never_panic(bytes in proptest::collection::vec(any::<u8>(), MAX_SIZE)) {
        let c: Command = from_bytes(&bytes);
        if c.validate(1000.0).is_ok() {
            prop_assert!(c.torque_nm.is_finite() && c.torque_nm.abs() <= 1000.0);
            prop_assert!(c.controller.is_valid());
        }
        let m: Measurement = from_bytes(&bytes);
        if m.validate().is_ok() {
            prop_assert!(m.pitch_rad.is_finite() && m.tick_nanos > 0);
        }
        let s: PlantState = from_bytes(&bytes);
        let _ = (s.active.is_valid(), s.active.as_str(), s.active.to_string());
        let e: Event = from_bytes(&bytes);
        let _ = (e.kind(), e.text());
        let r: ControlRequest = from_bytes(&bytes);
        let _ = (RequestKind::from_u32(r.kind), r.text());
        let reply: ControlReply = from_bytes(&bytes);
        let _ = (reply.text(), reply.is_ok(), reply.refusal());
    }

    #[test]
    fn names_from_garbage(bytes in proptest::array::uniform32(any::<u8>())) {
        let name: ControllerName = from_bytes(&bytes);
        if name.is_valid() {
            prop_assert!(ControllerName::new(name.as_str()).is_ok());
        }
    }

    #[test]
    fn config_parser_never_panics_on_text(text in "\\PC{0,400}") {
        let _ = Config::from_toml(&text);
    }

    /// Mutations of the real default config: one line replaced by arbitrary text. Whatever
    /// parses must also validate (from_toml returns only valid configs).
    #[test]
    fn config_parser_on_mutated_defaults(line in 0usize..80, replacement in "[a-z_]{1,12} = (-?[0-9.e]{1,8}|\"[a-z]{0,6}\"|nan|inf|true|\\[\\])") {
        let mut lines: Vec<&str> = balance_types::config::DEFAULT_TOML.lines().collect();
        let at = line % lines.len();
        lines[at] = &replacement;
        let text = lines.join("\n");
        if let Ok(config) = Config::from_toml(&text) {
            prop_assert!(config.validate().is_ok());
            prop_assert!(config.run.rate_hz.is_finite() && config.run.rate_hz > 0.0);
        }
    }
}
