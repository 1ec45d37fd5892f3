//! Parameter checking shared by every algorithm: one error type and the helpers that turn a
//! [`ParamValue`] into a number within a range, so every algorithm words its refusals alike.

use balance_types::config::ParamValue;

/// A refused parameter or preset; the message names the key, the value and the fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ParamError(String);

impl ParamError {
    pub fn new(message: impl Into<String>) -> Self {
        Self(message.into())
    }
}

/// Reads `value` as a finite number in `[min, max]`.
pub fn number(key: &str, value: &ParamValue, min: f64, max: f64) -> Result<f64, ParamError> {
    match value {
        ParamValue::Number(v) if v.is_finite() && *v >= min && *v <= max => Ok(*v),
        ParamValue::Number(v) => Err(ParamError::new(format!(
            "{key} = {v} is out of range; give a finite number in [{min}, {max}]"
        ))),
        ParamValue::Text(t) => Err(ParamError::new(format!(
            "{key} = {t:?} is not a number; give a number in [{min}, {max}]"
        ))),
    }
}

/// Reads `value` as one of `choices`.
pub fn choice<'a>(
    key: &str,
    value: &ParamValue,
    choices: &[&'a str],
) -> Result<&'a str, ParamError> {
    let text = match value {
        ParamValue::Text(t) => t.as_str(),
        ParamValue::Number(_) => "",
    };
    choices
        .iter()
        .find(|c| **c == text)
        .copied()
        .ok_or_else(|| {
            ParamError::new(format!(
                "{key} = {value} is not one of: {}",
                choices.join(", ")
            ))
        })
}

/// The error for a key an algorithm does not have.
pub fn unknown_key(algo: &str, key: &str, keys: &[&str]) -> ParamError {
    ParamError::new(format!(
        "unknown parameter {key:?} for {algo}; its parameters: {}",
        keys.join(", ")
    ))
}

/// The error for a preset an algorithm does not have.
pub fn unknown_preset(algo: &str, preset: &str, presets: &[&str]) -> ParamError {
    ParamError::new(format!(
        "unknown {algo} preset {preset:?}; presets: {}",
        presets.join(", ")
    ))
}
