//! The control plane: requests a client (the CLI, a script, another language through
//! iceoryx2's bindings) sends to the plant (`balance/control`) or to one controller
//! (`balance/control/<name>`), and the replies.
//!
//! A reply is JSON text in a fixed buffer, so scripts read it as they read `balance status
//! --json`, and a new field never changes the wire layout. A refusal also carries a
//! [`Refusal`] code, so that a client decides what to do (retry, give up) without parsing
//! the message, which is written for people and may change.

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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transition {
    /// Ramp from the torque applied last to the new controller's over `plant.transition_ms`.
    #[default]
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

/// Why a request was refused: a number a client can branch on (the reply's text says the
/// same for people). Numbers are part of the wire contract; new reasons get new numbers.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// A field of the request is invalid (out of range, not finite, malformed text, an unknown
    /// kind or transition): the same request is refused again.
    Invalid = 1,
    /// The request names a controller that is not running.
    NotRunning = 2,
    /// What the request needs is not there yet (the controller to swap to has not answered
    /// one of the last ticks): the same request may succeed a few ticks later.
    Retry = 3,
    /// The request is already satisfied (that controller is already active); nothing changed.
    AlreadyDone = 4,
    /// This server does not serve that kind of request (tune sent to the plant, swap sent to
    /// a controller).
    WrongServer = 5,
    /// The reply did not fit in [`REPLY_TEXT_MAX`] bytes.
    TooLong = 6,
}

impl Refusal {
    pub fn from_u32(v: u32) -> Option<Self> {
        use Refusal::*;
        [
            Invalid,
            NotRunning,
            Retry,
            AlreadyDone,
            WrongServer,
            TooLong,
        ]
        .into_iter()
        .find(|r| *r as u32 == v)
    }

    /// The reason's name in a reply's JSON (`"reason"`).
    pub fn name(self) -> &'static str {
        match self {
            Refusal::Invalid => "invalid",
            Refusal::NotRunning => "not-running",
            Refusal::Retry => "retry",
            Refusal::AlreadyDone => "already-done",
            Refusal::WrongServer => "wrong-server",
            Refusal::TooLong => "too-long",
        }
    }
}

/// C layout (8204 bytes): `uint32_t ok, reason, len; uint8_t text[8192];` — `text[..len]`
/// is JSON.
#[repr(C)]
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[type_name("balance::ControlReply")]
pub struct ControlReply {
    /// 1 if the request was carried out, 0 if it was refused (then `text` is
    /// `{"error": "…", "reason": "…"}` and nothing changed).
    pub ok: u32,
    /// 0 when carried out; else a [`Refusal`] as its number.
    pub reason: u32,
    pub len: u32,
    pub text: [u8; REPLY_TEXT_MAX],
}

impl ControlReply {
    /// A reply carrying `json` for a request carried out; JSON too long for the buffer
    /// becomes a refusal ([`Refusal::TooLong`]).
    pub fn ok(json: &str) -> Self {
        if json.len() > REPLY_TEXT_MAX {
            return Self::refused(
                Refusal::TooLong,
                &format!(
                    "reply of {} bytes does not fit in {REPLY_TEXT_MAX}",
                    json.len()
                ),
            );
        }
        Self::with_text(0, json)
    }

    /// A refusal: `{"error": message, "reason": name}`.
    pub fn refused(reason: Refusal, message: &str) -> Self {
        let json = serde_json::json!({ "error": message, "reason": reason.name() }).to_string();
        // A message is a sentence; halve one that would not fit rather than lose the reason.
        if json.len() > REPLY_TEXT_MAX {
            let mut end = message.len() / 2;
            while !message.is_char_boundary(end) {
                end -= 1;
            }
            return Self::refused(reason, &message[..end]);
        }
        let mut reply = Self::with_text(reason as u32, &json);
        reply.ok = 0;
        reply
    }

    fn with_text(reason: u32, json: &str) -> Self {
        let mut reply = Self {
            ok: (reason == 0) as u32,
            reason,
            len: json.len() as u32,
            text: [0; REPLY_TEXT_MAX],
        };
        reply.text[..json.len()].copy_from_slice(json.as_bytes());
        reply
    }

    pub fn text(&self) -> &str {
        let len = (self.len as usize).min(REPLY_TEXT_MAX);
        std::str::from_utf8(&self.text[..len]).unwrap_or("")
    }

    pub fn is_ok(&self) -> bool {
        self.ok == 1
    }

    /// Why it was refused; `None` for a reply carried out, or a reason this build does not
    /// know (a newer server).
    pub fn refusal(&self) -> Option<Refusal> {
        Refusal::from_u32(self.reason)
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
            reason: 0,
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
    fn refusals_are_json_with_a_reason_code() {
        let e = ControlReply::refused(
            Refusal::NotRunning,
            "controller \"lqrr\" is not running; running: pid",
        );
        assert!(!e.is_ok());
        assert_eq!(e.refusal(), Some(Refusal::NotRunning));
        assert_eq!(
            e.text(),
            r#"{"error":"controller \"lqrr\" is not running; running: pid","reason":"not-running"}"#
        );
        let ok = ControlReply::ok("{}");
        assert!(ok.is_ok());
        assert_eq!((ok.reason, ok.refusal()), (0, None));
        let big = ControlReply::ok(&"x".repeat(REPLY_TEXT_MAX + 1));
        assert!(!big.is_ok());
        assert_eq!(big.refusal(), Some(Refusal::TooLong));
        let long = ControlReply::refused(Refusal::Invalid, &"é".repeat(REPLY_TEXT_MAX));
        assert_eq!(long.refusal(), Some(Refusal::Invalid));
        assert!(serde_json::from_str::<serde_json::Value>(long.text()).is_ok());
        for code in 0..10 {
            if let Some(r) = Refusal::from_u32(code) {
                assert_eq!(r as u32, code);
            }
        }
        assert_eq!(std::mem::size_of::<ControlReply>(), 8204);
    }
}
