//! The control plane: requests a client (the CLI, a script, another language through
//! iceoryx2's bindings) sends to the plant (`balance/control`) or to one controller
//! (`balance/control/<name>`), and the replies.
//!
//! A reply is JSON text in a fixed buffer, so scripts read it as they read `balance status
//! --json`, and a new field never changes the wire layout.

use iceoryx2::prelude::ZeroCopySend;

use crate::name::ControllerName;

/// Longest argument text of a request (tune's `key=value` pairs), bytes.
pub const REQUEST_TEXT_MAX: usize = 256;
/// Longest reply text (JSON), bytes.
pub const REPLY_TEXT_MAX: usize = 8192;

/// What a request asks for.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RequestKind {
    /// Plant: the run's state as JSON.
    Status = 1,
    /// Plant: make `controller` active at the next tick boundary (`transition`).
    Swap = 2,
    /// Plant: an impulse of `value` N·s on the body at the next tick.
    Push = 3,
    /// Plant: put the robot upright at rest, pitch `value` rad.
    Reset = 4,
    /// Controller: set the parameters in `text` (`key=value` separated by spaces), all or none.
    Tune = 5,
    /// Controller: its algorithm and parameters as JSON.
    Params = 6,
}

impl RequestKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        use RequestKind::*;
        [Status, Swap, Push, Reset, Tune, Params]
            .into_iter()
            .find(|k| *k as u32 == v)
    }
}

/// How the plant hands over at a swap.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// Ramp from the torque applied last to the new controller's over `plant.transition_ms`.
    Bumpless = 1,
    /// Apply the new controller's command as it is from the first tick.
    Hard = 2,
}

impl Transition {
    pub fn from_u32(v: u32) -> Option<Self> {
        [Transition::Bumpless, Transition::Hard]
            .into_iter()
            .find(|t| *t as u32 == v)
    }

    pub fn name(self) -> &'static str {
        match self {
            Transition::Bumpless => "bumpless",
            Transition::Hard => "hard",
        }
    }
}

impl std::str::FromStr for Transition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "bumpless" => Ok(Transition::Bumpless),
            "hard" => Ok(Transition::Hard),
            _ => Err(format!(
                "unknown transition {s:?}; use \"bumpless\" or \"hard\""
            )),
        }
    }
}

/// C layout (312 bytes): `uint32_t kind, transition; uint8_t controller[32]; double value;
/// uint8_t text[256]; uint64_t at_tick;`
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("balance::ControlRequest")]
pub struct ControlRequest {
    /// A [`RequestKind`] as its number.
    pub kind: u32,
    /// A [`Transition`] as its number (swap only).
    pub transition: u32,
    pub controller: ControllerName,
    pub value: f64,
    pub text: [u8; REQUEST_TEXT_MAX],
    /// Swap: the tick at whose boundary to swap (0: the next one). Scheduling a swap makes
    /// lockstep experiments with swaps reproducible.
    pub at_tick: u64,
}

impl ControlRequest {
    pub fn new(kind: RequestKind) -> Self {
        Self {
            kind: kind as u32,
            transition: Transition::Bumpless as u32,
            controller: ControllerName::NONE,
            value: 0.0,
            text: [0; REQUEST_TEXT_MAX],
            at_tick: 0,
        }
    }

    /// Sets the argument text; refuses text that does not fit.
    pub fn with_text(mut self, text: &str) -> Result<Self, String> {
        if text.len() >= REQUEST_TEXT_MAX {
            return Err(format!(
                "arguments are {} bytes long; at most {} fit in one request",
                text.len(),
                REQUEST_TEXT_MAX - 1
            ));
        }
        self.text = [0; REQUEST_TEXT_MAX];
        self.text[..text.len()].copy_from_slice(text.as_bytes());
        Ok(self)
    }

    /// The argument text, or `None` if it is not NUL-terminated UTF-8 (a malformed request).
    pub fn text(&self) -> Option<&str> {
        let len = self.text.iter().position(|b| *b == 0)?;
        std::str::from_utf8(&self.text[..len]).ok()
    }
}

/// C layout (8200 bytes): `uint32_t ok, len; uint8_t text[8192];` — `text[..len]` is JSON.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("balance::ControlReply")]
pub struct ControlReply {
    /// 1 if the request was carried out, 0 if it was refused (then `text` is
    /// `{"error": "…"}` and nothing changed).
    pub ok: u32,
    pub len: u32,
    pub text: [u8; REPLY_TEXT_MAX],
}

impl ControlReply {
    /// A reply carrying `json`; JSON too long for the buffer becomes an error reply.
    pub fn new(ok: bool, json: &str) -> Self {
        let mut reply = Self {
            ok: ok as u32,
            len: 0,
            text: [0; REPLY_TEXT_MAX],
        };
        let json = if json.len() <= REPLY_TEXT_MAX {
            json.to_owned()
        } else {
            reply.ok = 0;
            format!(
                "{{\"error\":\"reply of {} bytes does not fit in {REPLY_TEXT_MAX}\"}}",
                json.len()
            )
        };
        reply.text[..json.len()].copy_from_slice(json.as_bytes());
        reply.len = json.len() as u32;
        reply
    }

    pub fn error(message: &str) -> Self {
        Self::new(false, &serde_json::json!({ "error": message }).to_string())
    }

    pub fn text(&self) -> &str {
        let len = (self.len as usize).min(REPLY_TEXT_MAX);
        std::str::from_utf8(&self.text[..len]).unwrap_or("")
    }

    pub fn is_ok(&self) -> bool {
        self.ok == 1
    }
}

impl Default for ControlRequest {
    fn default() -> Self {
        Self::new(RequestKind::Status)
    }
}

impl Default for ControlReply {
    fn default() -> Self {
        Self {
            ok: 0,
            len: 0,
            text: [0; REPLY_TEXT_MAX],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_text_round_trip_and_limits() {
        let r = ControlRequest::new(RequestKind::Tune)
            .with_text("kp=60 kd=0.1")
            .unwrap();
        assert_eq!(r.text(), Some("kp=60 kd=0.1"));
        assert!(ControlRequest::new(RequestKind::Tune)
            .with_text(&"x".repeat(300))
            .is_err());
        let mut bad = r;
        bad.text = [b'a'; REQUEST_TEXT_MAX];
        assert_eq!(bad.text(), None, "no terminator: malformed");
        assert_eq!(RequestKind::from_u32(99), None);
    }

    #[test]
    fn error_replies_are_json() {
        let e = ControlReply::error("unknown controller \"lqrr\"; running: pid");
        assert!(!e.is_ok());
        assert_eq!(
            e.text(),
            r#"{"error":"unknown controller \"lqrr\"; running: pid"}"#
        );
        let big = ControlReply::new(true, &"x".repeat(REPLY_TEXT_MAX + 1));
        assert!(!big.is_ok());
    }
}
