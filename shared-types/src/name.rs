//! Validated names: controller identities (carried in every command) and domains (which keep
//! one process graph's iceoryx2 resources apart from another's).

use std::fmt;

use iceoryx2::prelude::ZeroCopySend;

/// Longest controller name, in bytes. Fixed so that a name fits in a `#[repr(C)]` message.
pub const CONTROLLER_NAME_MAX: usize = 31;

/// Longest domain name, in bytes. It becomes part of every shared-memory file name.
pub const DOMAIN_MAX: usize = 40;

/// Why a name was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum NameError {
    #[error("{what} {value:?} is empty; use 1 to {max} characters from a-z, 0-9, '-' and '_'")]
    Empty {
        what: &'static str,
        value: String,
        max: usize,
    },
    #[error("{what} {value:?} is {len} bytes long; use at most {max} characters")]
    TooLong {
        what: &'static str,
        value: String,
        len: usize,
        max: usize,
    },
    #[error("{what} {value:?} contains {bad:?}; use only a-z, 0-9, '-' and '_'")]
    BadChar {
        what: &'static str,
        value: String,
        bad: char,
    },
}

fn check(what: &'static str, value: &str, max: usize) -> Result<(), NameError> {
    if value.is_empty() {
        return Err(NameError::Empty {
            what,
            value: value.into(),
            max,
        });
    }
    if value.len() > max {
        return Err(NameError::TooLong {
            what,
            value: value.into(),
            len: value.len(),
            max,
        });
    }
    if let Some(bad) = value
        .chars()
        .find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '-' || *c == '_'))
    {
        return Err(NameError::BadChar {
            what,
            value: value.into(),
            bad,
        });
    }
    Ok(())
}

/// A controller's identity: 1–31 bytes of `[a-z0-9_-]`, stored inline, NUL-padded.
///
/// C layout: `uint8_t bytes[32]`, the name followed by zero bytes (always at least one).
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, ZeroCopySend)]
#[type_name("balance::ControllerName")]
pub struct ControllerName {
    bytes: [u8; CONTROLLER_NAME_MAX + 1],
}

impl ControllerName {
    /// The name that stands for "no controller" (all zero bytes); never a valid user name.
    pub const NONE: ControllerName = ControllerName {
        bytes: [0; CONTROLLER_NAME_MAX + 1],
    };

    /// Validates `value` and stores it.
    pub fn new(value: &str) -> Result<Self, NameError> {
        check("controller name", value, CONTROLLER_NAME_MAX)?;
        let mut bytes = [0; CONTROLLER_NAME_MAX + 1];
        bytes[..value.len()].copy_from_slice(value.as_bytes());
        Ok(Self { bytes })
    }

    /// Re-validates a name that arrived over shared memory, where any bytes may appear.
    pub fn is_valid(&self) -> bool {
        let len = self.len();
        len > 0
            && self.bytes[len..].iter().all(|b| *b == 0)
            && check("controller name", self.as_str(), CONTROLLER_NAME_MAX).is_ok()
    }

    fn len(&self) -> usize {
        self.bytes
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(self.bytes.len())
    }

    /// The name as text; bytes that are not UTF-8 (only possible from a corrupt message)
    /// read as an empty name.
    pub fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len()]).unwrap_or("")
    }

    pub fn is_none(&self) -> bool {
        self.bytes[0] == 0
    }
}

impl fmt::Display for ControllerName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_none() {
            "(none)"
        } else {
            self.as_str()
        })
    }
}

impl fmt::Debug for ControllerName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ControllerName({:?})", self.as_str())
    }
}

impl std::str::FromStr for ControllerName {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl TryFrom<String> for ControllerName {
    type Error = NameError;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        Self::new(&s)
    }
}

impl From<ControllerName> for String {
    fn from(n: ControllerName) -> String {
        n.as_str().to_owned()
    }
}

impl serde::Serialize for ControllerName {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> serde::Deserialize<'de> for ControllerName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Self::new(&s).map_err(serde::de::Error::custom)
    }
}

/// A domain: the root of one process graph's service names and shared-memory files.
/// Two graphs in different domains never see each other.
#[derive(Clone, PartialEq, Eq, Hash, Debug)]
pub struct Domain(String);

impl Domain {
    pub fn new(value: &str) -> Result<Self, NameError> {
        check("domain", value, DOMAIN_MAX)?;
        Ok(Self(value.to_owned()))
    }

    /// A fresh domain name, unique on this machine: `b` + process id + nanoseconds since the
    /// epoch, both in base 36.
    pub fn fresh() -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        Self(format!(
            "b{}-{}",
            base36(std::process::id() as u64),
            base36(nanos)
        ))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The prefix of every iceoryx2 file of this domain (shared memory, sockets, node files).
    pub fn file_prefix(&self) -> String {
        format!("balance_{}_", self.0)
    }
}

fn base36(mut v: u64) -> String {
    const DIGITS: &[u8; 36] = b"0123456789abcdefghijklmnopqrstuvwxyz";
    let mut out = Vec::new();
    loop {
        out.push(DIGITS[(v % 36) as usize]);
        v /= 36;
        if v == 0 {
            break;
        }
    }
    out.reverse();
    String::from_utf8(out).unwrap_or_default()
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for Domain {
    type Err = NameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_names() {
        for (input, ok) in [
            ("pid", true),
            ("lqr-2_b", true),
            ("", false),
            ("PID", false),
            ("a b", false),
            ("x".repeat(31).as_str(), true),
            ("x".repeat(32).as_str(), false),
        ] {
            assert_eq!(ControllerName::new(input).is_ok(), ok, "{input:?}");
        }
        let n = ControllerName::new("lqr").unwrap();
        assert_eq!(n.as_str(), "lqr");
        assert!(n.is_valid());
        assert!(!ControllerName::NONE.is_valid());
    }

    #[test]
    fn corrupt_names_are_invalid() {
        let mut n = ControllerName::new("pid").unwrap();
        n.bytes[5] = b'x'; // bytes after the terminator
        assert!(!n.is_valid());
        let mut n = ControllerName::new("pid").unwrap();
        n.bytes[1] = 0xff;
        assert!(!n.is_valid());
    }

    #[test]
    fn fresh_domains_are_valid_and_distinct() {
        let a = Domain::fresh();
        std::thread::sleep(std::time::Duration::from_micros(10));
        let b = Domain::fresh();
        assert!(Domain::new(a.as_str()).is_ok());
        assert_ne!(a, b);
    }
}
