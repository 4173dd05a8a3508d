//! Requests to a VLM and its replies, independent of any provider.

use std::fmt;
use std::sync::Arc;
use std::time::Duration;

use base64::Engine as _;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use sha2::{Digest, Sha256};

use crate::error::VlmError;

/// The encoding of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum MediaType {
    /// `image/png`
    #[serde(rename = "image/png")]
    Png,
    /// `image/jpeg`
    #[serde(rename = "image/jpeg")]
    Jpeg,
}

impl MediaType {
    /// The MIME type, e.g. `image/png`.
    pub fn mime(self) -> &'static str {
        match self {
            MediaType::Png => "image/png",
            MediaType::Jpeg => "image/jpeg",
        }
    }

    /// The usual file extension without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            MediaType::Png => "png",
            MediaType::Jpeg => "jpg",
        }
    }

    /// Recognises PNG and JPEG by their first bytes.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
            Some(MediaType::Png)
        } else if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
            Some(MediaType::Jpeg)
        } else {
            None
        }
    }
}

/// An encoded image (PNG or JPEG bytes) with its SHA-256.
#[derive(Clone, PartialEq, Eq)]
pub struct Image {
    media_type: MediaType,
    bytes: Arc<[u8]>,
    sha256: String,
}

impl Image {
    /// Wraps encoded bytes whose type is known.
    pub fn new(media_type: MediaType, bytes: impl Into<Arc<[u8]>>) -> Self {
        let bytes = bytes.into();
        let sha256 = sha256_hex(&bytes);
        Image {
            media_type,
            bytes,
            sha256,
        }
    }

    /// Wraps encoded bytes, recognising PNG or JPEG; `what` names the image in the error.
    pub fn from_encoded(bytes: Vec<u8>, what: &str) -> Result<Self, VlmError> {
        let media_type = MediaType::sniff(&bytes).ok_or_else(|| VlmError::UnknownImageType {
            what: what.to_owned(),
        })?;
        Ok(Image::new(media_type, bytes))
    }

    /// The encoding.
    pub fn media_type(&self) -> MediaType {
        self.media_type
    }

    /// The encoded bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Lower-case hex SHA-256 of the encoded bytes.
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// Standard base64 (with padding) of the encoded bytes, as every provider expects.
    pub fn base64(&self) -> String {
        base64::engine::general_purpose::STANDARD.encode(&self.bytes)
    }

    /// A `data:` URL (`data:image/png;base64,...`).
    pub fn data_url(&self) -> String {
        format!("data:{};base64,{}", self.media_type.mime(), self.base64())
    }
}

impl fmt::Debug for Image {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Image({}, {} bytes, sha256 {})",
            self.media_type.mime(),
            self.bytes.len(),
            &self.sha256[..12]
        )
    }
}

/// Lower-case hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// Who wrote a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The caller.
    User,
    /// The model (used for the re-ask after an unusable answer).
    Assistant,
}

/// One piece of a message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Part {
    /// Text.
    Text(String),
    /// An image.
    Image(Image),
}

/// One turn of the conversation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    /// Who wrote it.
    pub role: Role,
    /// Its parts, in order.
    pub parts: Vec<Part>,
}

impl Message {
    /// A user turn: the images first, then the text (the order every provider handles well).
    pub fn user(text: impl Into<String>, images: &[Image]) -> Self {
        let mut parts: Vec<Part> = images.iter().cloned().map(Part::Image).collect();
        parts.push(Part::Text(text.into()));
        Message {
            role: Role::User,
            parts,
        }
    }

    /// An assistant turn holding an earlier answer.
    pub fn assistant(text: impl Into<String>) -> Self {
        Message {
            role: Role::Assistant,
            parts: vec![Part::Text(text.into())],
        }
    }

    /// The concatenated text parts.
    pub fn text(&self) -> String {
        let texts: Vec<&str> = self
            .parts
            .iter()
            .filter_map(|p| match p {
                Part::Text(t) => Some(t.as_str()),
                Part::Image(_) => None,
            })
            .collect();
        texts.join("\n")
    }
}

/// The JSON Schema an answer must follow, sent as structured-output request where supported.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResponseSchema {
    /// A short name (`[a-zA-Z0-9_-]`, OpenAI requires one).
    pub name: String,
    /// The JSON Schema.
    pub schema: Value,
}

/// One question to a VLM.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    /// What the question is for (`grasp_object`, `constraints`, ...): names it in transcripts and errors.
    pub label: String,
    /// The system prompt (may be empty).
    pub system: String,
    /// The conversation, starting with a user turn.
    pub messages: Vec<Message>,
    /// The answer's schema, if a structured answer is wanted.
    pub schema: Option<ResponseSchema>,
    /// The output-token limit.
    pub max_tokens: u32,
    /// Sampling temperature; the provider's default when `None`.
    pub temperature: Option<f64>,
}

impl Request {
    /// A single-turn request.
    pub fn new(
        label: impl Into<String>,
        system: impl Into<String>,
        text: impl Into<String>,
        images: &[Image],
    ) -> Self {
        Request {
            label: label.into(),
            system: system.into(),
            messages: vec![Message::user(text, images)],
            schema: None,
            max_tokens: 2048,
            temperature: Some(0.0),
        }
    }

    /// Sets the answer schema.
    pub fn with_schema(mut self, name: impl Into<String>, schema: Value) -> Self {
        self.schema = Some(ResponseSchema {
            name: name.into(),
            schema,
        });
        self
    }

    /// Every image of the request, in order.
    pub fn images(&self) -> impl Iterator<Item = &Image> {
        self.messages.iter().flat_map(|m| {
            m.parts.iter().filter_map(|p| match p {
                Part::Image(i) => Some(i),
                Part::Text(_) => None,
            })
        })
    }

    /// The request as JSON with images replaced by their hashes: what transcripts store and what
    /// the key is computed from.
    pub fn to_record(&self) -> Value {
        let messages: Vec<Value> = self
            .messages
            .iter()
            .map(|m| {
                let parts: Vec<Value> = m
                    .parts
                    .iter()
                    .map(|p| match p {
                        Part::Text(t) => json!({ "text": t }),
                        Part::Image(i) => json!({
                            "image": { "sha256": i.sha256(), "media_type": i.media_type().mime(),
                                       "bytes": i.bytes().len() }
                        }),
                    })
                    .collect();
                json!({ "role": m.role, "parts": parts })
            })
            .collect();
        json!({
            "label": self.label,
            "system": self.system,
            "messages": messages,
            "schema": self.schema,
            "max_tokens": self.max_tokens,
            "temperature": self.temperature,
        })
    }

    /// The replay key: SHA-256 of the system prompt, the conversation (images by hash) and the
    /// schema. The label, the model, the token limit and the temperature do not enter it, so a
    /// transcript recorded with one provider replays for any other.
    pub fn key(&self) -> String {
        let mut rec = self.to_record();
        if let Some(obj) = rec.as_object_mut() {
            obj.remove("label");
            obj.remove("max_tokens");
            obj.remove("temperature");
        }
        sha256_hex(canonical_json(&rec).as_bytes())
    }

    /// The start of the last text the caller wrote, for error messages.
    pub fn preview(&self) -> String {
        let text = self
            .messages
            .iter()
            .rev()
            .find(|m| m.role == Role::User)
            .map(Message::text)
            .unwrap_or_default();
        crate::error::excerpt(text.trim(), 80)
    }
}

/// JSON with object keys sorted at every level, so equal values give equal text.
pub(crate) fn canonical_json(v: &Value) -> String {
    fn sorted(v: &Value) -> Value {
        match v {
            Value::Object(m) => {
                let mut keys: Vec<&String> = m.keys().collect();
                keys.sort();
                let mut out = serde_json::Map::new();
                for k in keys {
                    out.insert(k.clone(), sorted(&m[k]));
                }
                Value::Object(out)
            }
            Value::Array(a) => Value::Array(a.iter().map(sorted).collect()),
            other => other.clone(),
        }
    }
    sorted(v).to_string()
}

/// Why the model stopped writing.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StopReason {
    /// A normal end.
    Complete,
    /// The output-token limit cut the answer (`finish_reason: length`, `max_tokens`, `MAX_TOKENS`).
    MaxTokens,
    /// The model refused, or a safety filter stopped or blocked it.
    Refused {
        /// The refusal text or the provider's reason code.
        reason: String,
    },
    /// Any other provider stop reason, kept verbatim.
    Other {
        /// The provider's value.
        value: String,
    },
}

/// One retry that happened before the final attempt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetryNote {
    /// What failed (`HTTP 429`, `timeout`, `connection`, ...).
    pub reason: String,
    /// How long the client waited before the next attempt, in seconds.
    pub wait_s: f64,
}

/// A model's answer to one request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reply {
    /// The answer text (for structured answers: the JSON text).
    pub text: String,
    /// Why the model stopped.
    pub stop: StopReason,
    /// The model that answered, as the provider names it.
    pub model: String,
    /// Whether the provider was asked for (and accepted) schema-constrained output.
    pub structured: bool,
    /// Wall time from the first attempt to the answer, in seconds.
    pub latency_s: f64,
    /// Retries before the answer.
    #[serde(default)]
    pub retries: Vec<RetryNote>,
}

impl Reply {
    /// A complete, unstructured reply (for scripted and test responders).
    pub fn text(text: impl Into<String>, model: impl Into<String>) -> Self {
        Reply {
            text: text.into(),
            stop: StopReason::Complete,
            model: model.into(),
            structured: false,
            latency_s: 0.0,
            retries: Vec::new(),
        }
    }

    /// The latency as a `Duration`.
    pub fn latency(&self) -> Duration {
        Duration::from_secs_f64(self.latency_s.max(0.0))
    }
}
