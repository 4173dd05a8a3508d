//! `--vlm` spec strings and client settings.

use std::path::PathBuf;
use std::time::Duration;

use crate::error::VlmError;

/// The wire protocol of a provider.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Provider {
    /// OpenAI Chat Completions at api.openai.com.
    OpenAi,
    /// An OpenAI-compatible server (vLLM, Ollama `/v1`, LM Studio, llama.cpp `llama-server`, SGLang).
    OpenAiCompatible,
    /// Anthropic Messages.
    Anthropic,
    /// Google Gemini `generateContent`.
    Gemini,
}

impl Provider {
    /// The spec prefix (`openai`, `openai-compatible`, `anthropic`, `gemini`).
    pub fn name(self) -> &'static str {
        match self {
            Provider::OpenAi => "openai",
            Provider::OpenAiCompatible => "openai-compatible",
            Provider::Anthropic => "anthropic",
            Provider::Gemini => "gemini",
        }
    }

    /// The default base URL (the version segment included; no trailing slash).
    pub fn default_base_url(self) -> Option<&'static str> {
        match self {
            Provider::OpenAi => Some("https://api.openai.com/v1"),
            Provider::OpenAiCompatible => None,
            Provider::Anthropic => Some("https://api.anthropic.com/v1"),
            Provider::Gemini => Some("https://generativelanguage.googleapis.com/v1beta"),
        }
    }

    /// The environment variables holding the key, tried in order.
    pub fn key_variables(self) -> &'static [&'static str] {
        match self {
            Provider::OpenAi => &["OPENAI_API_KEY"],
            // Never the user's OpenAI key: it must not be sent to an arbitrary server.
            Provider::OpenAiCompatible => &["OPENAI_COMPATIBLE_API_KEY"],
            Provider::Anthropic => &["ANTHROPIC_API_KEY"],
            Provider::Gemini => &["GEMINI_API_KEY", "GOOGLE_API_KEY"],
        }
    }

    /// Whether a request without a key is pointless (local compatible servers need none).
    pub fn key_required(self) -> bool {
        !matches!(self, Provider::OpenAiCompatible)
    }

    /// The environment variable that overrides the base URL.
    pub fn base_url_variable(self) -> Option<&'static str> {
        match self {
            Provider::OpenAi => Some("OPENAI_BASE_URL"),
            Provider::OpenAiCompatible => None,
            Provider::Anthropic => Some("ANTHROPIC_BASE_URL"),
            Provider::Gemini => Some("GEMINI_BASE_URL"),
        }
    }
}

/// A parsed `--vlm` spec.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VlmSpec {
    /// An HTTP provider.
    Http {
        /// The protocol.
        provider: Provider,
        /// The model name, passed through verbatim (it may contain colons, e.g. `llava:13b`).
        model: String,
        /// The base URL given in the spec (only `openai-compatible` has one).
        base_url: Option<String>,
    },
    /// Replay of a recorded transcript (`replay:FILE`).
    Replay {
        /// The transcript file.
        path: PathBuf,
    },
}

impl VlmSpec {
    /// Parses `openai:MODEL`, `anthropic:MODEL`, `gemini:MODEL`,
    /// `openai-compatible:URL:MODEL` or `replay:FILE`.
    ///
    /// The URL of `openai-compatible` holds colons itself (`http://127.0.0.1:8000/v1`): it ends at
    /// the first colon after its path begins, or, for a URL without a path, after the port digits.
    pub fn parse(spec: &str) -> Result<Self, VlmError> {
        let bad = |reason: &str| VlmError::BadSpec {
            spec: spec.to_owned(),
            reason: reason.to_owned(),
        };
        let (kind, rest) = spec
            .split_once(':')
            .ok_or_else(|| bad("expected PROVIDER:MODEL"))?;
        let model_of = |m: &str| -> Result<String, VlmError> {
            let m = m.trim();
            if m.is_empty() {
                Err(bad("the model name is empty"))
            } else {
                Ok(m.to_owned())
            }
        };
        let provider = match kind {
            "openai" => Provider::OpenAi,
            "anthropic" => Provider::Anthropic,
            "gemini" | "google" => Provider::Gemini,
            "replay" => {
                if rest.is_empty() {
                    return Err(bad("replay needs a transcript file"));
                }
                return Ok(VlmSpec::Replay {
                    path: PathBuf::from(rest),
                });
            }
            "openai-compatible" => {
                let (url, model) = split_url_model(rest).ok_or_else(|| {
                    bad("expected openai-compatible:http(s)://HOST[:PORT][/PATH]:MODEL")
                })?;
                return Ok(VlmSpec::Http {
                    provider: Provider::OpenAiCompatible,
                    model: model_of(model)?,
                    base_url: Some(url.trim_end_matches('/').to_owned()),
                });
            }
            _ => {
                return Err(bad(
                    "unknown provider (use openai, anthropic, gemini, openai-compatible or replay)",
                ));
            }
        };
        Ok(VlmSpec::Http {
            provider,
            model: model_of(rest)?,
            base_url: None,
        })
    }
}

/// Splits `http://host:port/path:model` into URL and model.
fn split_url_model(rest: &str) -> Option<(&str, &str)> {
    let scheme_end = if rest.starts_with("http://") {
        7
    } else if rest.starts_with("https://") {
        8
    } else {
        return None;
    };
    let after = &rest[scheme_end..];
    let cut = match after.find('/') {
        Some(slash) => slash + after[slash..].find(':')?,
        None => {
            // host[:port]:model
            let first = after.find(':')?;
            let tail = &after[first + 1..];
            match tail.find(':') {
                Some(second) if tail[..second].chars().all(|c| c.is_ascii_digit()) => {
                    first + 1 + second
                }
                _ => first,
            }
        }
    };
    let url = &rest[..scheme_end + cut];
    let model = &rest[scheme_end + cut + 1..];
    if after[..cut].is_empty() {
        return None;
    }
    Some((url, model))
}

/// How structured (schema-constrained) output is requested.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum StructuredMode {
    /// Send the schema the provider's way; if the server rejects it (HTTP 400 naming the schema
    /// field), ask again once without it and mark the reply unstructured.
    #[default]
    Auto,
    /// Send the schema; a rejection is an error.
    Required,
    /// Never send a schema (the prompt still describes the JSON wanted).
    Off,
}

/// Retry policy: exponential backoff with jitter.
#[derive(Clone, Debug, PartialEq)]
pub struct RetrySettings {
    /// Attempts in total (1 = no retry).
    pub max_attempts: u32,
    /// The wait after the first failure; doubled after each further failure.
    pub base_delay: Duration,
    /// The largest computed wait.
    pub max_delay: Duration,
    /// Fraction of each computed wait drawn at random and removed (0 = no jitter, at most 1).
    pub jitter: f64,
    /// The longest `Retry-After` honoured; a longer one is cut to this.
    pub max_retry_after: Duration,
    /// Seed of the jitter.
    pub seed: u64,
}

impl Default for RetrySettings {
    fn default() -> Self {
        RetrySettings {
            max_attempts: 5,
            base_delay: Duration::from_millis(500),
            max_delay: Duration::from_secs(30),
            jitter: 0.5,
            max_retry_after: Duration::from_secs(120),
            seed: 0,
        }
    }
}

impl RetrySettings {
    /// Millisecond waits, for tests against a local server.
    pub fn fast() -> Self {
        RetrySettings {
            base_delay: Duration::from_millis(1),
            max_delay: Duration::from_millis(10),
            ..RetrySettings::default()
        }
    }
}

/// Settings of an HTTP client.
#[derive(Clone, Debug, PartialEq)]
pub struct HttpSettings {
    /// Replaces the provider's base URL (the version segment included, e.g. `http://127.0.0.1:9/v1`).
    pub base_url: Option<String>,
    /// Time limit of one attempt, from sending to the whole body read.
    pub timeout: Duration,
    /// Time limit for opening a connection.
    pub connect_timeout: Duration,
    /// Retry policy.
    pub retry: RetrySettings,
    /// How structured output is requested.
    pub structured: StructuredMode,
    /// The `anthropic-version` header.
    pub anthropic_version: String,
}

impl Default for HttpSettings {
    fn default() -> Self {
        HttpSettings {
            base_url: None,
            timeout: Duration::from_secs(120),
            connect_timeout: Duration::from_secs(10),
            retry: RetrySettings::default(),
            structured: StructuredMode::Auto,
            anthropic_version: "2023-06-01".to_owned(),
        }
    }
}

impl HttpSettings {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), VlmError> {
        let bad = |reason: &str| {
            Err(VlmError::Settings {
                reason: reason.to_owned(),
            })
        };
        if self.retry.max_attempts == 0 {
            return bad("max_attempts must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.retry.jitter) {
            return bad("jitter must lie in [0, 1]");
        }
        if self.timeout.is_zero() || self.connect_timeout.is_zero() {
            return bad("timeouts must be positive");
        }
        if let Some(url) = &self.base_url
            && !(url.starts_with("http://") || url.starts_with("https://"))
        {
            return bad("base_url must start with http:// or https://");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn http(spec: &str) -> (Provider, String, Option<String>) {
        match VlmSpec::parse(spec).expect(spec) {
            VlmSpec::Http {
                provider,
                model,
                base_url,
            } => (provider, model, base_url),
            VlmSpec::Replay { .. } => panic!("not http"),
        }
    }

    #[test]
    fn specs_parse_including_urls_with_colons() {
        assert_eq!(
            http("openai:gpt-4o"),
            (Provider::OpenAi, "gpt-4o".into(), None)
        );
        assert_eq!(http("anthropic:claude-sonnet-4-5").0, Provider::Anthropic);
        assert_eq!(http("gemini:gemini-2.5-flash").1, "gemini-2.5-flash");
        assert_eq!(
            http("openai-compatible:http://127.0.0.1:8000/v1:Qwen/Qwen2.5-VL-7B"),
            (
                Provider::OpenAiCompatible,
                "Qwen/Qwen2.5-VL-7B".into(),
                Some("http://127.0.0.1:8000/v1".into())
            )
        );
        assert_eq!(
            http("openai-compatible:http://localhost:11434/v1:llava:13b").1,
            "llava:13b"
        );
        assert_eq!(
            http("openai-compatible:http://localhost:11434:llava:13b"),
            (
                Provider::OpenAiCompatible,
                "llava:13b".into(),
                Some("http://localhost:11434".into())
            )
        );
        assert_eq!(
            http("openai-compatible:https://example.org/api/v1/:m").2,
            Some("https://example.org/api/v1".into())
        );
        assert!(matches!(
            VlmSpec::parse("replay:fixtures/vlm/x.jsonl"),
            Ok(VlmSpec::Replay { .. })
        ));
        for bad in [
            "gpt-4o",
            "openai:",
            "mystery:model",
            "openai-compatible:127.0.0.1:8000:m",
            "openai-compatible:http://127.0.0.1:8000/v1",
            "openai-compatible:http://:m",
            "replay:",
        ] {
            let e = VlmSpec::parse(bad).expect_err(bad);
            assert!(matches!(e, VlmError::BadSpec { .. }), "{bad}: {e}");
        }
    }
}
