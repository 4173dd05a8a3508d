//! The error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong while asking a vision-language model.
///
/// No variant ever carries an API key or an authentication header: provider messages are passed
/// through [`crate::secret::redact`] before they are stored here.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VlmError {
    /// A `--vlm` spec string could not be understood.
    #[error("bad VLM spec {spec:?}: {reason}")]
    BadSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The provider needs an API key and none of its environment variables is set.
    #[error("no API key for {provider}: set {variables}")]
    MissingKey {
        /// The provider name.
        provider: String,
        /// The environment variables that were tried, in order.
        variables: String,
    },
    /// The settings cannot be used (for example a zero attempt count).
    #[error("bad VLM settings: {reason}")]
    Settings {
        /// What is wrong.
        reason: String,
    },
    /// An image is neither PNG nor JPEG.
    #[error("image {what} is neither PNG nor JPEG")]
    UnknownImageType {
        /// Which image (a file name or a hash).
        what: String,
    },
    /// Every attempt timed out.
    #[error("request {label:?} to {url} timed out after {attempts} attempt(s) of {timeout_ms} ms")]
    Timeout {
        /// The request's label.
        label: String,
        /// The endpoint.
        url: String,
        /// Attempts made.
        attempts: u32,
        /// The per-attempt timeout in milliseconds.
        timeout_ms: u64,
    },
    /// The connection failed on every attempt (refused, reset, closed early).
    #[error("request {label:?} to {url} failed to connect after {attempts} attempt(s): {detail}")]
    Connection {
        /// The request's label.
        label: String,
        /// The endpoint.
        url: String,
        /// Attempts made.
        attempts: u32,
        /// The last transport error.
        detail: String,
    },
    /// The provider rejected the credentials (HTTP 401 or 403). Never retried.
    #[error("{provider} rejected the credentials for request {label:?} (HTTP {status}): {message}")]
    Auth {
        /// The request's label.
        label: String,
        /// The provider name.
        provider: String,
        /// The HTTP status.
        status: u16,
        /// The provider's message, redacted.
        message: String,
    },
    /// The account is out of quota or credit (a spend-limit 429 or a billing error). Never retried.
    #[error("{provider} refused request {label:?} for quota or billing (HTTP {status}): {message}")]
    SpendLimit {
        /// The request's label.
        label: String,
        /// The provider name.
        provider: String,
        /// The HTTP status.
        status: u16,
        /// The provider's message, redacted.
        message: String,
    },
    /// A retryable HTTP status (429, 5xx, 529) persisted through every attempt.
    #[error(
        "request {label:?} to {url} still failing after {attempts} attempt(s) (HTTP {status}): {message}"
    )]
    Unavailable {
        /// The request's label.
        label: String,
        /// The endpoint.
        url: String,
        /// Attempts made.
        attempts: u32,
        /// The last HTTP status.
        status: u16,
        /// The provider's last message, redacted.
        message: String,
    },
    /// The provider rejected the request (another 4xx). Never retried.
    #[error("{provider} rejected request {label:?} (HTTP {status}): {message}")]
    Rejected {
        /// The request's label.
        label: String,
        /// The provider name.
        provider: String,
        /// The HTTP status.
        status: u16,
        /// The provider's message, redacted.
        message: String,
    },
    /// The provider's response body could not be understood (truncated or malformed JSON).
    #[error(
        "unreadable response to request {label:?} after {attempts} attempt(s): {detail}; body starts {excerpt:?}"
    )]
    BadResponse {
        /// The request's label.
        label: String,
        /// Attempts made.
        attempts: u32,
        /// What was wrong.
        detail: String,
        /// The first characters of the body, redacted.
        excerpt: String,
    },
    /// The model declined to answer (a refusal, a safety stop, a blocked prompt).
    #[error("the model refused request {label:?}: {reason}")]
    Refused {
        /// The request's label.
        label: String,
        /// The refusal text or the provider's stop reason.
        reason: String,
    },
    /// The answer was cut off by the output-token limit.
    #[error(
        "the answer to request {label:?} was cut off at the token limit ({max_tokens}); it starts {excerpt:?}"
    )]
    Truncated {
        /// The request's label.
        label: String,
        /// The token limit that was sent.
        max_tokens: u32,
        /// The first characters of the partial answer.
        excerpt: String,
        /// The whole partial answer.
        raw_answer: String,
    },
    /// The answer did not parse or did not fit the schema, also after one re-ask.
    #[error(
        "the answer to request {label:?} is unusable after a re-ask: {error} (first answer: {first_error})"
    )]
    BadAnswer {
        /// The request's label.
        label: String,
        /// Why the second answer was rejected.
        error: String,
        /// Why the first answer was rejected.
        first_error: String,
        /// The second answer, verbatim.
        raw_answer: String,
    },
    /// Replay found no recorded answer for a request.
    #[error(
        "transcript {transcript} has no answer for request {label:?} (key {key}); the request starts {preview:?}"
    )]
    NotRecorded {
        /// The request's label.
        label: String,
        /// The request key (see [`crate::Request::key`]).
        key: String,
        /// The transcript file.
        transcript: PathBuf,
        /// The first characters of the request's last text part.
        preview: String,
    },
    /// A transcript line is malformed.
    #[error("transcript {path}, line {line}: {reason}")]
    Transcript {
        /// The transcript file.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A prompt template is malformed or was rendered with the wrong variables.
    #[error("prompt {name}: {reason}")]
    Prompt {
        /// The template name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The scripted responder ran out of answers or was told to fail.
    #[error("scripted responder: {reason}")]
    Scripted {
        /// What happened.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl VlmError {
    /// True for provider-side failures (the network, the service, the model's answer), false for
    /// problems with the caller's input (spec, settings, files, prompts).
    pub fn is_provider_failure(&self) -> bool {
        !matches!(
            self,
            VlmError::BadSpec { .. }
                | VlmError::MissingKey { .. }
                | VlmError::Settings { .. }
                | VlmError::UnknownImageType { .. }
                | VlmError::Transcript { .. }
                | VlmError::Prompt { .. }
                | VlmError::Io { .. }
        )
    }
}

/// The first `n` characters of `s` (on a character boundary).
pub(crate) fn excerpt(s: &str, n: usize) -> String {
    s.chars().take(n).collect()
}
