//! The HTTP providers: one client type speaking each protocol, with retries.

use std::fmt;
use std::sync::Mutex;
use std::time::{Duration, Instant, SystemTime};

use rand::{Rng as _, SeedableRng as _};
use rand_pcg::Pcg64;
use reqwest::header::{HeaderMap, HeaderValue};

use crate::error::{VlmError, excerpt};
use crate::request::{Reply, Request, RetryNote};
use crate::secret::{ApiKey, redact};
use crate::spec::{HttpSettings, Provider, StructuredMode};
use crate::wire::{self, ErrorClass};
use crate::{Vlm, VlmFuture};

/// A client for one provider and model.
pub struct HttpVlm {
    provider: Provider,
    model: String,
    base_url: String,
    key: Option<ApiKey>,
    settings: HttpSettings,
    client: reqwest::Client,
    rng: Mutex<Pcg64>,
}

impl fmt::Debug for HttpVlm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HttpVlm")
            .field("provider", &self.provider)
            .field("model", &self.model)
            .field("base_url", &self.base_url)
            .field("key", &self.key.as_ref().map(|_| "***"))
            .field("settings", &self.settings)
            .finish()
    }
}

impl HttpVlm {
    /// A client. `base_url` falls back to `settings.base_url`, then to the provider's default.
    pub fn new(
        provider: Provider,
        model: impl Into<String>,
        base_url: Option<String>,
        key: Option<ApiKey>,
        settings: HttpSettings,
    ) -> Result<Self, VlmError> {
        settings.validate()?;
        let base_url = base_url
            .or_else(|| settings.base_url.clone())
            .or_else(|| provider.default_base_url().map(str::to_owned))
            .ok_or_else(|| VlmError::Settings {
                reason: format!("{} needs a base URL", provider.name()),
            })?;
        if !(base_url.starts_with("http://") || base_url.starts_with("https://")) {
            return Err(VlmError::Settings {
                reason: format!("base URL {base_url:?} must start with http:// or https://"),
            });
        }
        if provider.key_required() && key.is_none() {
            return Err(VlmError::MissingKey {
                provider: provider.name().to_owned(),
                variables: provider.key_variables().join(" or "),
            });
        }
        let client = reqwest::Client::builder()
            .timeout(settings.timeout)
            .connect_timeout(settings.connect_timeout)
            .user_agent(concat!("copa-vlm/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| VlmError::Settings {
                reason: format!("cannot build the HTTP client: {e}"),
            })?;
        let rng = Mutex::new(Pcg64::seed_from_u64(settings.retry.seed));
        Ok(HttpVlm {
            provider,
            model: model.into(),
            base_url: base_url.trim_end_matches('/').to_owned(),
            key,
            settings,
            client,
            rng,
        })
    }

    /// A client from a provider, model and optional spec URL, with the key and the base-URL override
    /// read through `env` (pass `|k| std::env::var(k).ok()` for the process environment).
    pub fn from_env(
        provider: Provider,
        model: &str,
        spec_url: Option<String>,
        settings: HttpSettings,
        env: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, VlmError> {
        let key = provider
            .key_variables()
            .iter()
            .find_map(|v| env(v).filter(|k| !k.trim().is_empty()))
            .map(ApiKey::new);
        let env_url = provider.base_url_variable().and_then(&env);
        let url = spec_url.or_else(|| settings.base_url.clone()).or(env_url);
        HttpVlm::new(provider, model, url, key, settings)
    }

    /// The provider.
    pub fn provider(&self) -> Provider {
        self.provider
    }

    /// The model name sent.
    pub fn model(&self) -> &str {
        &self.model
    }

    /// The endpoint URL.
    pub fn url(&self) -> String {
        wire::endpoint(self.provider, &self.base_url, &self.model)
    }

    fn headers(&self) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert("content-type", HeaderValue::from_static("application/json"));
        let Some(key) = &self.key else {
            return h;
        };
        let secret = |s: String| {
            HeaderValue::from_str(&s).ok().map(|mut v| {
                v.set_sensitive(true);
                v
            })
        };
        match self.provider {
            Provider::OpenAi | Provider::OpenAiCompatible => {
                if let Some(v) = secret(format!("Bearer {}", key.expose())) {
                    h.insert("authorization", v);
                }
            }
            Provider::Anthropic => {
                if let Some(v) = secret(key.expose().to_owned()) {
                    h.insert("x-api-key", v);
                }
            }
            Provider::Gemini => {
                if let Some(v) = secret(key.expose().to_owned()) {
                    h.insert("x-goog-api-key", v);
                }
            }
        }
        if self.provider == Provider::Anthropic
            && let Ok(v) = HeaderValue::from_str(&self.settings.anthropic_version)
        {
            h.insert("anthropic-version", v);
        }
        h
    }

    fn red(&self, s: &str) -> String {
        redact(s, self.key.as_ref())
    }

    /// The wait before attempt `attempt + 1` (0-based `attempt` just failed).
    fn backoff(&self, attempt: u32, retry_after: Option<Duration>) -> Duration {
        let r = &self.settings.retry;
        if let Some(ra) = retry_after {
            return ra.min(r.max_retry_after);
        }
        let exp = r.base_delay.as_secs_f64() * 2f64.powi(attempt.min(30) as i32);
        let capped = exp.min(r.max_delay.as_secs_f64());
        let u: f64 = match self.rng.lock() {
            Ok(mut g) => g.random::<f64>(),
            Err(_) => 0.5,
        };
        Duration::from_secs_f64(capped * (1.0 - r.jitter * u))
    }

    async fn run(&self, req: &Request) -> Result<Reply, VlmError> {
        let url = self.url();
        let start = Instant::now();
        let max = self.settings.retry.max_attempts;
        let mut structured =
            req.schema.is_some() && self.settings.structured != StructuredMode::Off;
        let mut retries: Vec<RetryNote> = Vec::new();
        let mut attempt: u32 = 0;
        loop {
            attempt += 1;
            let body = wire::build_body(self.provider, &self.model, req, structured);
            let sent = self
                .client
                .post(&url)
                .headers(self.headers())
                .json(&body)
                .send()
                .await;
            // Outcome of this attempt: Ok(reply) or a (retryable?, error, retry-after) triple.
            let failure: (bool, VlmError, Option<Duration>, String) = match sent {
                Err(e) => self.transport_failure(req, &url, attempt, &e),
                Ok(resp) => {
                    let status = resp.status().as_u16();
                    let retry_after = retry_after(resp.headers());
                    match resp.text().await {
                        Err(e) => self.transport_failure(req, &url, attempt, &e),
                        Ok(text) if (200..300).contains(&status) => {
                            match wire::parse_response(self.provider, &text) {
                                Ok(parsed) => {
                                    return Ok(Reply {
                                        text: parsed.text,
                                        stop: parsed.stop,
                                        model: parsed.model.unwrap_or_else(|| self.model.clone()),
                                        structured,
                                        latency_s: start.elapsed().as_secs_f64(),
                                        retries,
                                    });
                                }
                                Err(detail) => (
                                    true,
                                    VlmError::BadResponse {
                                        label: req.label.clone(),
                                        attempts: attempt,
                                        detail,
                                        excerpt: self.red(&excerpt(&text, 200)),
                                    },
                                    None,
                                    "unreadable body".to_owned(),
                                ),
                            }
                        }
                        Ok(text) => {
                            let message = self.red(&wire::error_message(&text));
                            let class = wire::classify_error(status, &text, structured);
                            let provider = self.provider.name().to_owned();
                            let label = req.label.clone();
                            match class {
                                ErrorClass::Retry => (
                                    true,
                                    VlmError::Unavailable {
                                        label,
                                        url: url.clone(),
                                        attempts: attempt,
                                        status,
                                        message,
                                    },
                                    retry_after,
                                    format!("HTTP {status}"),
                                ),
                                ErrorClass::SchemaRejected
                                    if self.settings.structured == StructuredMode::Auto =>
                                {
                                    structured = false;
                                    retries.push(RetryNote {
                                        reason: format!(
                                            "HTTP {status}: schema not accepted, asking without it"
                                        ),
                                        wait_s: 0.0,
                                    });
                                    continue;
                                }
                                ErrorClass::Auth => {
                                    return Err(VlmError::Auth {
                                        label,
                                        provider,
                                        status,
                                        message,
                                    });
                                }
                                ErrorClass::SpendLimit => {
                                    return Err(VlmError::SpendLimit {
                                        label,
                                        provider,
                                        status,
                                        message,
                                    });
                                }
                                ErrorClass::SchemaRejected | ErrorClass::Rejected => {
                                    return Err(VlmError::Rejected {
                                        label,
                                        provider,
                                        status,
                                        message,
                                    });
                                }
                            }
                        }
                    }
                }
            };
            let (retryable, err, ra, reason) = failure;
            if !retryable || attempt >= max {
                return Err(err);
            }
            let wait = self.backoff(attempt - 1, ra);
            retries.push(RetryNote {
                reason,
                wait_s: wait.as_secs_f64(),
            });
            tokio::time::sleep(wait).await;
        }
    }

    fn transport_failure(
        &self,
        req: &Request,
        url: &str,
        attempt: u32,
        e: &reqwest::Error,
    ) -> (bool, VlmError, Option<Duration>, String) {
        if e.is_timeout() {
            (
                true,
                VlmError::Timeout {
                    label: req.label.clone(),
                    url: url.to_owned(),
                    attempts: attempt,
                    timeout_ms: self.settings.timeout.as_millis() as u64,
                },
                None,
                "timeout".to_owned(),
            )
        } else {
            let mut detail = e.to_string();
            let mut src = std::error::Error::source(e);
            while let Some(s) = src {
                detail.push_str(": ");
                detail.push_str(&s.to_string());
                src = s.source();
            }
            (
                true,
                VlmError::Connection {
                    label: req.label.clone(),
                    url: url.to_owned(),
                    attempts: attempt,
                    detail: self.red(&detail),
                },
                None,
                "connection".to_owned(),
            )
        }
    }
}

impl Vlm for HttpVlm {
    fn describe(&self) -> String {
        match self.provider {
            Provider::OpenAiCompatible => {
                format!("openai-compatible:{}:{}", self.base_url, self.model)
            }
            p => format!("{}:{}", p.name(), self.model),
        }
    }

    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        Box::pin(self.run(request))
    }
}

/// Reads `retry-after-ms` (OpenAI), else `Retry-After` in seconds or as an HTTP date.
pub(crate) fn retry_after(headers: &HeaderMap) -> Option<Duration> {
    if let Some(ms) = headers
        .get("retry-after-ms")
        .and_then(|v| v.to_str().ok())
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|ms| ms.is_finite() && *ms >= 0.0)
    {
        return Some(Duration::from_secs_f64(ms / 1000.0));
    }
    let v = headers.get("retry-after")?.to_str().ok()?.trim();
    parse_retry_after(v, SystemTime::now())
}

/// Parses a `Retry-After` value (delta seconds or an HTTP date) relative to `now`.
pub fn parse_retry_after(value: &str, now: SystemTime) -> Option<Duration> {
    if let Ok(secs) = value.parse::<f64>() {
        return (secs.is_finite() && secs >= 0.0).then(|| Duration::from_secs_f64(secs.min(1e6)));
    }
    let when = httpdate::parse_http_date(value).ok()?;
    Some(when.duration_since(now).unwrap_or(Duration::ZERO))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retry_after_reads_seconds_and_dates() {
        let now = SystemTime::UNIX_EPOCH + Duration::from_secs(1_700_000_000);
        assert_eq!(parse_retry_after("3", now), Some(Duration::from_secs(3)));
        assert_eq!(
            parse_retry_after("0.25", now),
            Some(Duration::from_millis(250))
        );
        let later = httpdate::fmt_http_date(now + Duration::from_secs(7));
        assert_eq!(parse_retry_after(&later, now), Some(Duration::from_secs(7)));
        let earlier = httpdate::fmt_http_date(now - Duration::from_secs(7));
        assert_eq!(parse_retry_after(&earlier, now), Some(Duration::ZERO));
        assert_eq!(parse_retry_after("-1", now), None);
        assert_eq!(parse_retry_after("soon", now), None);
    }

    #[test]
    fn backoff_doubles_within_jitter_and_debug_hides_key() {
        let settings = HttpSettings {
            retry: crate::spec::RetrySettings {
                base_delay: Duration::from_millis(100),
                max_delay: Duration::from_millis(350),
                jitter: 0.5,
                ..Default::default()
            },
            ..Default::default()
        };
        let vlm = HttpVlm::new(
            Provider::OpenAi,
            "m",
            None,
            Some(ApiKey::new("sk-very-secret-key-value")),
            settings,
        )
        .expect("client");
        for (attempt, full) in [(0, 0.1), (1, 0.2), (2, 0.35), (5, 0.35)] {
            let w = vlm.backoff(attempt, None).as_secs_f64();
            assert!(
                w <= full + 1e-9 && w >= full * 0.5 - 1e-9,
                "attempt {attempt}: {w}"
            );
        }
        assert_eq!(
            vlm.backoff(0, Some(Duration::from_secs(2))),
            Duration::from_secs(2)
        );
        let dbg = format!("{vlm:?}");
        assert!(!dbg.contains("very-secret"), "{dbg}");
    }
}
