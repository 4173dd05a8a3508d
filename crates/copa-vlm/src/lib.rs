//! Vision-language model clients for copa: providers, prompts, answer parsing, record and replay.
//!
//! CoPa asks a VLM which object and which part to grasp (on Set-of-Mark images), which objects and
//! parts matter for the task, and which spatial constraints and follow-up actions reach the goal.
//! This crate sends those questions and turns the answers into values. It knows no geometry.
//!
//! - [`Vlm`] is what the pipeline calls. It is implemented by [`HttpVlm`] (OpenAI Chat
//!   Completions and OpenAI-compatible servers, Anthropic Messages, Google Gemini
//!   `generateContent`), by [`Replay`] (answers from a recorded transcript, offline), by
//!   [`Scripted`] (answers from a function, for tests and simulation) and by [`Recorder`], which
//!   wraps any of them and writes a transcript.
//! - [`ask()`] sends a [`Request`] with an [`AnswerParser`]'s JSON Schema, checks for refusals and
//!   cut answers, parses, and re-asks once, quoting the parse error, when the answer is unusable.
//!   [`ask_all`] runs independent questions concurrently.
//! - [`prompts`] holds CoPa's prompt templates (versioned files) and builds the questions;
//!   [`answers`] parses the answers, JSON or the reference implementation's text forms
//!   (`Object Label: [2]`, `<Start Constraint>` blocks).
//! - [`Blocking`] is a synchronous facade with its own runtime.
//!
//! Conventions: times are seconds (`latency_s`) or [`std::time::Duration`]; images travel as the
//! encoded PNG or JPEG bytes, base64 on the wire and by SHA-256 in transcripts; centimetres and
//! degrees appear only in the model's text and are converted to metres and radians by the parsers.
//!
//! Providers are chosen by a spec string (see [`VlmSpec::parse`]): `openai:MODEL`,
//! `anthropic:MODEL`, `gemini:MODEL`, `openai-compatible:URL:MODEL`, or `replay:FILE`. Keys come
//! from `OPENAI_API_KEY`, `ANTHROPIC_API_KEY`, `GEMINI_API_KEY` (or `GOOGLE_API_KEY`) and, for
//! compatible servers, the optional `OPENAI_COMPATIBLE_API_KEY`; `OPENAI_BASE_URL`,
//! `ANTHROPIC_BASE_URL` and `GEMINI_BASE_URL` override the endpoints. The request and response
//! formats followed are listed in [`wire`]. Keys never appear in a `Debug` output, an error, or a
//! transcript.
//!
//! Notes on OpenAI-compatible servers: vLLM, SGLang, LM Studio, Ollama (`/v1`) and llama.cpp's
//! `llama-server` all accept `response_format` with `json_schema` in current releases, but some
//! builds or models reject it; with [`StructuredMode::Auto`] a 400 naming the schema field makes
//! the client ask once more without the schema (the prompt still describes the JSON) and mark the
//! reply `structured: false`. Compatible servers get `max_tokens`, OpenAI gets
//! `max_completion_tokens`. Ollama needs a model name with its tag (`llava:13b`), which the spec
//! parser keeps intact.
//!
//! ```
//! use copa_vlm::{Blocking, Image, MediaType, Reply, Scripted, answers::MarkParser, prompts};
//!
//! let answer_text = "The hammer is mark 2.\nObject Label: [2]";
//! let vlm = Scripted::new("demo", move |_req, _i| Ok(Reply::text(answer_text, "demo")));
//! let image = Image::new(MediaType::Png, b"\x89PNG\r\n\x1a\n(not a real image)".to_vec());
//! let q = prompts::grasp_object("hammer the nail", &image, 3).expect("template");
//! let blocking = Blocking::new(vlm).expect("runtime");
//! let answer = blocking.ask(&q.request, &q.parser).expect("answer");
//! assert_eq!(answer.value.labels, vec![2]);
//! ```

#![warn(missing_docs)]

use std::future::Future;
use std::path::Path;
use std::pin::Pin;
use std::sync::Arc;

pub mod answers;
mod ask;
mod error;
mod http;
pub mod prompts;
mod request;
mod scripted;
pub mod secret;
mod spec;
pub mod transcript;
pub mod wire;

pub use ask::{Answer, AnswerParser, ask, ask_all, reask_text};
pub use error::VlmError;
pub use http::{HttpVlm, parse_retry_after};
pub use request::{
    Image, MediaType, Message, Part, Reply, Request, ResponseSchema, RetryNote, Role, StopReason,
    sha256_hex,
};
pub use scripted::Scripted;
pub use secret::ApiKey;
pub use spec::{HttpSettings, Provider, RetrySettings, StructuredMode, VlmSpec};
pub use transcript::{Recorder, Replay};

/// The future a [`Vlm`] returns.
pub type VlmFuture<'a> = Pin<Box<dyn Future<Output = Result<Reply, VlmError>> + Send + 'a>>;

/// A vision-language model: sends one request, returns the reply.
///
/// Implementations retry transient failures themselves; the reply's [`StopReason`] says whether
/// the answer is complete (use [`ask()`] to turn refusals and cut answers into errors).
pub trait Vlm: Send + Sync + std::fmt::Debug {
    /// A short description (`openai:gpt-4o`, `replay:FILE`), written into transcripts.
    fn describe(&self) -> String;
    /// Sends one request.
    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a>;
}

impl<V: Vlm + ?Sized> Vlm for Arc<V> {
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        (**self).complete(request)
    }
}

impl<V: Vlm + ?Sized> Vlm for Box<V> {
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        (**self).complete(request)
    }
}

/// Opens the client a spec names, reading keys and base-URL overrides through `env`
/// (`|k| std::env::var(k).ok()` for the process environment).
pub fn open(
    spec: &str,
    settings: HttpSettings,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Box<dyn Vlm>, VlmError> {
    match VlmSpec::parse(spec)? {
        VlmSpec::Http {
            provider,
            model,
            base_url,
        } => Ok(Box::new(HttpVlm::from_env(
            provider, &model, base_url, settings, env,
        )?)),
        VlmSpec::Replay { path } => Ok(Box::new(Replay::open(path)?)),
    }
}

/// Opens the client a spec names and records its exchanges into `transcript`.
pub fn open_recording(
    spec: &str,
    settings: HttpSettings,
    env: impl Fn(&str) -> Option<String>,
    transcript: &Path,
) -> Result<Box<dyn Vlm>, VlmError> {
    Ok(Box::new(Recorder::new(
        open(spec, settings, env)?,
        transcript,
    )?))
}

/// A synchronous facade: owns a small runtime and blocks on each call.
///
/// Use it from synchronous code only; async callers should await [`Vlm::complete`] and [`ask()`]
/// directly (blocking inside a running Tokio runtime panics in Tokio).
#[derive(Debug)]
pub struct Blocking<V> {
    runtime: tokio::runtime::Runtime,
    vlm: V,
}

impl<V: Vlm> Blocking<V> {
    /// Wraps a client. Fails only if the runtime cannot start.
    pub fn new(vlm: V) -> Result<Self, VlmError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .map_err(|source| VlmError::Io {
                path: "tokio runtime".into(),
                source,
            })?;
        Ok(Blocking { runtime, vlm })
    }

    /// The wrapped client.
    pub fn vlm(&self) -> &V {
        &self.vlm
    }

    /// [`Vlm::complete`], blocking.
    pub fn complete(&self, request: &Request) -> Result<Reply, VlmError> {
        self.runtime.block_on(self.vlm.complete(request))
    }

    /// [`ask()`], blocking.
    pub fn ask<P: AnswerParser + ?Sized>(
        &self,
        request: &Request,
        parser: &P,
    ) -> Result<Answer<P::Output>, VlmError> {
        self.runtime.block_on(ask(&self.vlm, request, parser))
    }

    /// [`ask_all`], blocking: the questions run concurrently.
    pub fn ask_all<P: AnswerParser + ?Sized>(
        &self,
        questions: &[(Request, &P)],
    ) -> Vec<Result<Answer<P::Output>, VlmError>> {
        self.runtime.block_on(ask_all(&self.vlm, questions))
    }
}
