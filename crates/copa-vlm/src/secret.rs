//! API keys that cannot leak through `Debug`, `Display` or error messages.

use std::fmt;

/// An API key. Its `Debug` prints `ApiKey(***)`; it has no `Display` and no `Serialize`.
#[derive(Clone, PartialEq, Eq)]
pub struct ApiKey(String);

impl ApiKey {
    /// Wraps a key. Surrounding whitespace (a trailing newline from a file) is dropped.
    pub fn new(key: impl Into<String>) -> Self {
        ApiKey(key.into().trim().to_owned())
    }

    /// The key itself, for building the one header that needs it.
    pub(crate) fn expose(&self) -> &str {
        &self.0
    }
}

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(***)")
    }
}

/// Replaces every occurrence of `key` (and of any 8-character piece of it, which some providers
/// echo in their error messages) in `text` with `[redacted]`.
pub fn redact(text: &str, key: Option<&ApiKey>) -> String {
    let Some(key) = key else {
        return text.to_owned();
    };
    let k = key.expose();
    if k.is_empty() {
        return text.to_owned();
    }
    let mut out = text.replace(k, "[redacted]");
    // Providers echo a prefix and a suffix ("sk-abc***wxyz"): remove any long enough piece.
    let chars: Vec<char> = k.chars().collect();
    if chars.len() >= 16 {
        for window in chars.windows(8) {
            let piece: String = window.iter().collect();
            if out.contains(&piece) {
                out = out.replace(&piece, "[redacted]");
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn debug_hides_the_key_and_redact_removes_echoes() {
        let key = ApiKey::new("sk-test-0123456789abcdefXYZ\n");
        assert_eq!(format!("{key:?}"), "ApiKey(***)");
        let msg =
            "Incorrect API key provided: sk-test-0123456789abcdefXYZ. Also sk-test-01***cdefXYZ";
        let red = redact(msg, Some(&key));
        assert!(!red.contains("0123456789abcdef"), "{red}");
        assert!(!red.contains("sk-test-0123"), "{red}");
        assert!(red.starts_with("Incorrect API key provided: [redacted]"));
        assert_eq!(redact("plain", None), "plain");
    }
}
