//! Request bodies and response parsing for each provider's protocol (pure functions, no I/O).
//!
//! Formats followed (as documented by the providers at the time of writing):
//! - OpenAI Chat Completions: `messages` with `image_url` parts holding `data:` URLs,
//!   `response_format: {"type": "json_schema", "json_schema": {"name", "schema", "strict"}}`;
//!   `max_completion_tokens` for OpenAI itself, `max_tokens` for compatible servers (vLLM, Ollama,
//!   LM Studio, llama.cpp and SGLang know the older field; newer OpenAI models reject it).
//!   `strict` is only set when the schema meets OpenAI's strict rules (every object closed with
//!   `additionalProperties: false` and every property required); otherwise the schema is sent
//!   non-strict rather than rejected. The answer is `choices[0].message.content`; a
//!   `message.refusal` string or `finish_reason: content_filter` is a refusal, `length` a cut.
//! - Anthropic Messages: top-level `system`, `image` blocks with a `base64` source,
//!   `output_config: {"format": {"type": "json_schema", "schema"}}`; headers `x-api-key` and
//!   `anthropic-version`. `stop_reason` `max_tokens` is a cut and `refusal` a refusal.
//! - Gemini `models/MODEL:generateContent`: `systemInstruction`, `contents[].parts[]` with `text`
//!   and `inline_data {mime_type, data}`, `generationConfig.responseMimeType:
//!   "application/json"` with `responseJsonSchema` (plain JSON Schema); header `x-goog-api-key`.
//!   `finishReason` `MAX_TOKENS` is a cut; `SAFETY`, `RECITATION`, `PROHIBITED_CONTENT`, `BLOCKLIST`,
//!   `SPII` and `promptFeedback.blockReason` are refusals; parts marked `thought` are skipped.
//!
//! Schemas lose `$schema`, `$id` and `$comment` before sending (some servers reject them).

use serde_json::{Map, Value, json};

use crate::request::{Part, Request, Role, StopReason};
use crate::spec::Provider;

/// What a provider's successful response says.
#[derive(Clone, Debug, PartialEq)]
pub struct ParsedResponse {
    /// The answer text.
    pub text: String,
    /// Why the model stopped.
    pub stop: StopReason,
    /// The model named in the response, if any.
    pub model: Option<String>,
}

/// Removes keys some servers refuse, at every level.
pub fn clean_schema(schema: &Value) -> Value {
    match schema {
        Value::Object(m) => {
            let mut out = Map::new();
            for (k, v) in m {
                if matches!(k.as_str(), "$schema" | "$id" | "$comment") {
                    continue;
                }
                out.insert(k.clone(), clean_schema(v));
            }
            Value::Object(out)
        }
        Value::Array(a) => Value::Array(a.iter().map(clean_schema).collect()),
        other => other.clone(),
    }
}

/// Whether a schema satisfies OpenAI's strict mode: each object has `additionalProperties: false`
/// and lists every property as required.
pub fn strict_compatible(schema: &Value) -> bool {
    match schema {
        Value::Object(m) => {
            if let Some(Value::Object(props)) = m.get("properties") {
                if m.get("additionalProperties") != Some(&Value::Bool(false)) {
                    return false;
                }
                let required: Vec<&str> = m
                    .get("required")
                    .and_then(Value::as_array)
                    .map(|r| r.iter().filter_map(Value::as_str).collect())
                    .unwrap_or_default();
                if !props.keys().all(|k| required.contains(&k.as_str())) {
                    return false;
                }
            }
            m.values().all(strict_compatible)
        }
        Value::Array(a) => a.iter().all(strict_compatible),
        _ => true,
    }
}

/// The endpoint path after the base URL.
pub fn endpoint(provider: Provider, base_url: &str, model: &str) -> String {
    let base = base_url.trim_end_matches('/');
    match provider {
        Provider::OpenAi | Provider::OpenAiCompatible => format!("{base}/chat/completions"),
        Provider::Anthropic => format!("{base}/messages"),
        Provider::Gemini => format!("{base}/models/{model}:generateContent"),
    }
}

/// The JSON body for one request. `structured` says whether to send the schema.
pub fn build_body(provider: Provider, model: &str, req: &Request, structured: bool) -> Value {
    let schema = req
        .schema
        .as_ref()
        .filter(|_| structured)
        .map(|s| (s.name.as_str(), clean_schema(&s.schema)));
    match provider {
        Provider::OpenAi | Provider::OpenAiCompatible => {
            let mut messages = Vec::new();
            if !req.system.is_empty() {
                messages.push(json!({"role": "system", "content": req.system}));
            }
            for m in &req.messages {
                match m.role {
                    Role::User => {
                        let content: Vec<Value> = m
                            .parts
                            .iter()
                            .map(|p| match p {
                                Part::Text(t) => json!({"type": "text", "text": t}),
                                Part::Image(i) => {
                                    json!({"type": "image_url", "image_url": {"url": i.data_url()}})
                                }
                            })
                            .collect();
                        messages.push(json!({"role": "user", "content": content}));
                    }
                    Role::Assistant => {
                        messages.push(json!({"role": "assistant", "content": m.text()}));
                    }
                }
            }
            let mut body = json!({"model": model, "messages": messages});
            let limit_field = if provider == Provider::OpenAi {
                "max_completion_tokens"
            } else {
                "max_tokens"
            };
            body[limit_field] = json!(req.max_tokens);
            if let Some(t) = req.temperature {
                body["temperature"] = json!(t);
            }
            if let Some((name, schema)) = schema {
                let strict = strict_compatible(&schema);
                body["response_format"] = json!({
                    "type": "json_schema",
                    "json_schema": {"name": name, "schema": schema, "strict": strict}
                });
            }
            body
        }
        Provider::Anthropic => {
            let messages: Vec<Value> = req
                .messages
                .iter()
                .map(|m| {
                    let content: Vec<Value> = m
                        .parts
                        .iter()
                        .map(|p| match p {
                            Part::Text(t) => json!({"type": "text", "text": t}),
                            Part::Image(i) => json!({
                                "type": "image",
                                "source": {"type": "base64", "media_type": i.media_type().mime(),
                                           "data": i.base64()}
                            }),
                        })
                        .collect();
                    json!({"role": m.role, "content": content})
                })
                .collect();
            let mut body =
                json!({"model": model, "max_tokens": req.max_tokens, "messages": messages});
            if !req.system.is_empty() {
                body["system"] = json!(req.system);
            }
            if let Some(t) = req.temperature {
                body["temperature"] = json!(t);
            }
            if let Some((_, schema)) = schema {
                body["output_config"] =
                    json!({"format": {"type": "json_schema", "schema": schema}});
            }
            body
        }
        Provider::Gemini => {
            let contents: Vec<Value> = req
                .messages
                .iter()
                .map(|m| {
                    let parts: Vec<Value> = m
                        .parts
                        .iter()
                        .map(|p| match p {
                            Part::Text(t) => json!({"text": t}),
                            Part::Image(i) => json!({
                                "inline_data": {"mime_type": i.media_type().mime(), "data": i.base64()}
                            }),
                        })
                        .collect();
                    let role = match m.role {
                        Role::User => "user",
                        Role::Assistant => "model",
                    };
                    json!({"role": role, "parts": parts})
                })
                .collect();
            let mut config = json!({"maxOutputTokens": req.max_tokens});
            if let Some(t) = req.temperature {
                config["temperature"] = json!(t);
            }
            if let Some((_, schema)) = schema {
                config["responseMimeType"] = json!("application/json");
                config["responseJsonSchema"] = schema;
            }
            let mut body = json!({"contents": contents, "generationConfig": config});
            if !req.system.is_empty() {
                body["systemInstruction"] = json!({"parts": [{"text": req.system}]});
            }
            body
        }
    }
}

/// Parses a successful (HTTP 2xx) response body.
pub fn parse_response(provider: Provider, body: &str) -> Result<ParsedResponse, String> {
    let v: Value = serde_json::from_str(body).map_err(|e| format!("invalid JSON: {e}"))?;
    if !v.is_object() {
        return Err("the body is not a JSON object".to_owned());
    }
    let model = v
        .get("model")
        .or_else(|| v.get("modelVersion"))
        .and_then(Value::as_str)
        .map(str::to_owned);
    match provider {
        Provider::OpenAi | Provider::OpenAiCompatible => {
            let choice = v
                .get("choices")
                .and_then(Value::as_array)
                .and_then(|c| c.first())
                .ok_or("no choices[0]")?;
            let message = choice.get("message").ok_or("no choices[0].message")?;
            let text = match message.get("content") {
                Some(Value::String(s)) => s.clone(),
                Some(Value::Array(parts)) => parts
                    .iter()
                    .filter_map(|p| p.get("text").and_then(Value::as_str))
                    .collect::<Vec<_>>()
                    .join(""),
                Some(Value::Null) | None => String::new(),
                Some(_) => return Err("choices[0].message.content is not text".to_owned()),
            };
            let finish = choice.get("finish_reason").and_then(Value::as_str);
            let stop = match (message.get("refusal").and_then(Value::as_str), finish) {
                (Some(r), _) if !r.is_empty() => StopReason::Refused {
                    reason: r.to_owned(),
                },
                (_, Some("length")) => StopReason::MaxTokens,
                (_, Some("content_filter")) => StopReason::Refused {
                    reason: "content_filter".to_owned(),
                },
                (_, Some("stop") | None) => StopReason::Complete,
                (_, Some(other)) => StopReason::Other {
                    value: other.to_owned(),
                },
            };
            Ok(ParsedResponse { text, stop, model })
        }
        Provider::Anthropic => {
            let content = v
                .get("content")
                .and_then(Value::as_array)
                .ok_or("no content array")?;
            let text = content
                .iter()
                .filter(|b| b.get("type").and_then(Value::as_str) == Some("text"))
                .filter_map(|b| b.get("text").and_then(Value::as_str))
                .collect::<Vec<_>>()
                .join("");
            let stop = match v.get("stop_reason").and_then(Value::as_str) {
                Some("end_turn" | "stop_sequence") | None => StopReason::Complete,
                Some("max_tokens") => StopReason::MaxTokens,
                Some("refusal") => StopReason::Refused {
                    reason: if text.trim().is_empty() {
                        "refusal".to_owned()
                    } else {
                        text.clone()
                    },
                },
                Some(other) => StopReason::Other {
                    value: other.to_owned(),
                },
            };
            Ok(ParsedResponse { text, stop, model })
        }
        Provider::Gemini => {
            if let Some(reason) = v
                .get("promptFeedback")
                .and_then(|f| f.get("blockReason"))
                .and_then(Value::as_str)
            {
                return Ok(ParsedResponse {
                    text: String::new(),
                    stop: StopReason::Refused {
                        reason: format!("prompt blocked: {reason}"),
                    },
                    model,
                });
            }
            let cand = v
                .get("candidates")
                .and_then(Value::as_array)
                .and_then(|c| c.first())
                .ok_or("no candidates[0]")?;
            let text = cand
                .get("content")
                .and_then(|c| c.get("parts"))
                .and_then(Value::as_array)
                .map(|parts| {
                    parts
                        .iter()
                        .filter(|p| p.get("thought").and_then(Value::as_bool) != Some(true))
                        .filter_map(|p| p.get("text").and_then(Value::as_str))
                        .collect::<Vec<_>>()
                        .join("")
                })
                .unwrap_or_default();
            let stop = match cand.get("finishReason").and_then(Value::as_str) {
                Some("STOP") | None => StopReason::Complete,
                Some("MAX_TOKENS") => StopReason::MaxTokens,
                Some(
                    r @ ("SAFETY" | "RECITATION" | "PROHIBITED_CONTENT" | "BLOCKLIST" | "SPII"
                    | "IMAGE_SAFETY"),
                ) => StopReason::Refused {
                    reason: r.to_owned(),
                },
                Some(other) => StopReason::Other {
                    value: other.to_owned(),
                },
            };
            Ok(ParsedResponse { text, stop, model })
        }
    }
}

/// How an error response is to be handled.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ErrorClass {
    /// Try again after a wait.
    Retry,
    /// Credentials rejected.
    Auth,
    /// Out of quota or credit.
    SpendLimit,
    /// The server does not accept the schema field.
    SchemaRejected,
    /// Any other rejection.
    Rejected,
}

/// The provider's message in an error body (all three put it at `error.message`), or the body start.
pub fn error_message(body: &str) -> String {
    let from_json = serde_json::from_str::<Value>(body).ok().and_then(|v| {
        let e = v.get("error")?;
        match e {
            Value::String(s) => Some(s.clone()),
            _ => e.get("message").and_then(Value::as_str).map(str::to_owned),
        }
    });
    from_json.unwrap_or_else(|| crate::error::excerpt(body.trim(), 300))
}

/// Classifies an HTTP error status and body.
pub fn classify_error(status: u16, body: &str, sent_schema: bool) -> ErrorClass {
    let lower = body.to_ascii_lowercase();
    let spend = lower.contains("insufficient_quota")
        || lower.contains("billing")
        || lower.contains("credit balance")
        || lower.contains("perday")
        || lower.contains("spend limit");
    match status {
        401 | 403 => ErrorClass::Auth,
        402 => ErrorClass::SpendLimit,
        429 if spend => ErrorClass::SpendLimit,
        408 | 409 | 425 | 429 => ErrorClass::Retry,
        500..=599 => ErrorClass::Retry,
        400 if spend => ErrorClass::SpendLimit,
        400 | 422
            if sent_schema
                && [
                    "response_format",
                    "json_schema",
                    "output_config",
                    "output_format",
                    "responsejsonschema",
                    "responseschema",
                ]
                .iter()
                .any(|f| lower.contains(f)) =>
        {
            ErrorClass::SchemaRejected
        }
        _ => ErrorClass::Rejected,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strictness_is_detected() {
        let closed = json!({"type": "object", "properties": {"a": {"type": "string"}},
                            "required": ["a"], "additionalProperties": false});
        assert!(strict_compatible(&closed));
        let open =
            json!({"type": "object", "properties": {"a": {"type": "string"}}, "required": ["a"]});
        assert!(!strict_compatible(&open));
        let partial = json!({"type": "object", "properties": {"a": {}, "b": {}}, "required": ["a"],
                             "additionalProperties": false});
        assert!(!strict_compatible(&partial));
        let nested = json!({"type": "object", "properties": {"a": {"type": "array", "items": open}},
                            "required": ["a"], "additionalProperties": false});
        assert!(!strict_compatible(&nested));
    }

    #[test]
    fn errors_are_classified() {
        assert_eq!(classify_error(401, "{}", false), ErrorClass::Auth);
        assert_eq!(
            classify_error(429, r#"{"error":{"code":"rate_limit_exceeded"}}"#, false),
            ErrorClass::Retry
        );
        assert_eq!(
            classify_error(429, r#"{"error":{"code":"insufficient_quota"}}"#, false),
            ErrorClass::SpendLimit
        );
        assert_eq!(classify_error(529, "overloaded", false), ErrorClass::Retry);
        assert_eq!(
            classify_error(400, "Your credit balance is too low", false),
            ErrorClass::SpendLimit
        );
        assert_eq!(
            classify_error(400, "response_format not supported", true),
            ErrorClass::SchemaRejected
        );
        assert_eq!(
            classify_error(400, "response_format not supported", false),
            ErrorClass::Rejected
        );
        assert_eq!(
            error_message(r#"{"type":"error","error":{"type":"x","message":"m"}}"#),
            "m"
        );
        assert_eq!(error_message("<html>oops"), "<html>oops");
    }
}
