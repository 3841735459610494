//! Strict reading of parameter documents: every unknown field and every value of the
//! wrong type is an error naming its full path from the document's root
//! (`qualmap.typo_field`, `pursuit.lookahead_time`, `sim.odom.trans_per_m`).
//!
//! Every parameter struct of the workspace is `#[serde(default, deny_unknown_fields)]`,
//! so serde itself rejects unknown keys; this module adds the path (serde reports only
//! the offending key), through `serde_path_to_error`. Reading is linear in the size of
//! the document.

use serde::de::DeserializeOwned;

/// A path as written in messages: `a.b.c`, or empty for the document's root (or where
/// the position is unknown, as for malformed JSON).
fn path_text(path: &serde_path_to_error::Path, prefix: &str) -> String {
    let inner = path.to_string();
    let inner = if inner == "." || inner == "?" {
        String::new()
    } else {
        inner
    };
    match (prefix.is_empty(), inner.is_empty()) {
        (true, _) => inner,
        (false, true) => prefix.to_string(),
        (false, false) => format!("{prefix}.{inner}"),
    }
}

/// `path: message`, or the message alone at the root. An unknown field that serde reports
/// from inside a tagged enum (whose path stops at the enum) gets its own name appended, so
/// the path always ends at the offending key.
fn located(mut path: String, msg: impl std::fmt::Display) -> String {
    let msg = msg.to_string();
    if let Some(rest) = msg.strip_prefix("unknown field `")
        && let Some((key, _)) = rest.split_once('`')
        && path.rsplit('.').next() != Some(key)
    {
        path = if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        };
    }
    if path.is_empty() {
        msg
    } else {
        format!("{path}: {msg}")
    }
}

/// Deserialise `T` from a JSON value that sits at `prefix` (dot-separated, empty for the
/// root) in its document; the error text names the full path of the fault. Linear in the
/// size of `value`.
///
/// # Errors
/// The message `path: what is wrong` (for example
/// ``qualmap.typo_field: unknown field `typo_field`, expected one of ...``).
pub fn from_value_at<T: DeserializeOwned>(
    value: serde_json::Value,
    prefix: &str,
) -> Result<T, String> {
    serde_path_to_error::deserialize(value)
        .map_err(|e| located(path_text(e.path(), prefix), e.inner()))
}

/// Deserialise `T` from JSON text; the error names the full path of the fault (and, for
/// malformed JSON, serde's line and column). Linear in the size of `text`.
///
/// # Errors
/// The message `path: what is wrong`.
pub fn from_json_str<T: DeserializeOwned>(text: &str) -> Result<T, String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(&mut de)
        .map_err(|e| located(path_text(e.path(), ""), e.inner()))?;
    de.end().map_err(|e| e.to_string())?;
    Ok(value)
}
