//! Every provider against a local server: request shapes, faults, re-asks, record and replay,
//! concurrency, and a scan for leaked keys.

mod support;

use std::time::Duration;

use base64::Engine as _;
use copa_vlm::answers::MarkParser;
use copa_vlm::transcript::{images_dir, read_transcript, summarize};
use copa_vlm::{
    ApiKey, Blocking, HttpSettings, HttpVlm, Image, MediaType, Provider, Recorder, Replay, Request,
    RetrySettings, StructuredMode, Vlm, VlmError, prompts,
};
use serde_json::json;
use support::*;

const OPENAI_KEY: &str = "sk-test-openai-7f3a91c2e8b4d605";
const ANTHROPIC_KEY: &str = "sk-ant-test-2b8e4f61a9c3d770";
const GEMINI_KEY: &str = "AIzaTestGemini-93d1c7a5b2e8f4";
const COMPAT_KEY: &str = "compat-test-key-5e71a3c9d2b8";

fn settings() -> HttpSettings {
    HttpSettings {
        timeout: Duration::from_millis(400),
        connect_timeout: Duration::from_millis(400),
        retry: RetrySettings {
            max_attempts: 3,
            ..RetrySettings::fast()
        },
        ..HttpSettings::default()
    }
}

fn key_str(p: Provider) -> &'static str {
    match p {
        Provider::OpenAi => OPENAI_KEY,
        Provider::OpenAiCompatible => COMPAT_KEY,
        Provider::Anthropic => ANTHROPIC_KEY,
        Provider::Gemini => GEMINI_KEY,
    }
}

fn key_for(p: Provider) -> Option<ApiKey> {
    Some(ApiKey::new(key_str(p)))
}

fn base(server: &Server, p: Provider) -> String {
    match p {
        Provider::Gemini => format!("{}/v1beta", server.url()),
        _ => format!("{}/v1", server.url()),
    }
}

fn client(server: &Server, p: Provider, s: HttpSettings) -> Blocking<HttpVlm> {
    let vlm = HttpVlm::new(p, "test-model", Some(base(server, p)), key_for(p), s).expect("client");
    Blocking::new(vlm).expect("runtime")
}

fn answer(p: Provider, text: &str) -> Step {
    ok(match p {
        Provider::OpenAi | Provider::OpenAiCompatible => openai_answer(text),
        Provider::Anthropic => anthropic_answer(text),
        Provider::Gemini => gemini_answer(text),
    })
}

fn image() -> Image {
    let mut bytes = b"\x89PNG\r\n\x1a\n".to_vec();
    bytes.extend((0..200u32).map(|i| (i * 37 % 251) as u8));
    Image::new(MediaType::Png, bytes)
}

fn grasp_question(marks: u32) -> prompts::Question<MarkParser> {
    prompts::grasp_object("hammer the nail", &image(), marks).expect("question")
}

const GOOD: &str = r#"{"analysis": "the hammer is mark 2", "labels": [2]}"#;

fn decode(b64: &str) -> Vec<u8> {
    base64::engine::general_purpose::STANDARD
        .decode(b64)
        .expect("base64")
}

#[test]
fn openai_request_shape() {
    let server = Server::start(vec![], answer(Provider::OpenAi, GOOD));
    let vlm = client(&server, Provider::OpenAi, settings());
    let q = grasp_question(3);
    let a = vlm.ask(&q.request, &q.parser).expect("answer");
    assert_eq!(a.value.labels, vec![2]);
    assert_eq!(a.replies[0].model, "gpt-test-2026");
    assert!(a.replies[0].structured);

    let reqs = server.requests();
    assert_eq!(reqs.len(), 1);
    let r = &reqs[0];
    assert_eq!(r.method, "POST");
    assert_eq!(r.target, "/v1/chat/completions");
    assert_eq!(
        r.header("authorization"),
        Some(format!("Bearer {OPENAI_KEY}").as_str())
    );
    assert_eq!(r.header("content-type"), Some("application/json"));
    assert_eq!(r.header("x-api-key"), None);
    let b = r.json();
    assert_eq!(b["model"], "test-model");
    assert_eq!(b["max_completion_tokens"], 2048);
    assert!(b.get("max_tokens").is_none());
    assert_eq!(b["messages"][0]["role"], "system");
    assert_eq!(b["messages"][0]["content"], q.request.system.as_str());
    let content = &b["messages"][1]["content"];
    assert_eq!(b["messages"][1]["role"], "user");
    assert_eq!(content[0]["type"], "image_url");
    let url = content[0]["image_url"]["url"].as_str().expect("url");
    let data = url
        .strip_prefix("data:image/png;base64,")
        .expect("data url");
    assert_eq!(decode(data), image().bytes());
    assert_eq!(content[1]["type"], "text");
    assert!(
        content[1]["text"]
            .as_str()
            .expect("text")
            .contains("hammer the nail")
    );
    let rf = &b["response_format"];
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["name"], "mark_answer");
    assert_eq!(rf["json_schema"]["strict"], true);
    assert_eq!(
        rf["json_schema"]["schema"],
        q.request.schema.as_ref().expect("schema").schema
    );
}

#[test]
fn openai_compatible_request_shape_and_schema_fallback() {
    let server = Server::start(
        vec![status(
            400,
            &[],
            r#"{"error": {"message": "response_format type json_schema is not supported by this model"}}"#,
        )],
        answer(
            Provider::OpenAiCompatible,
            "It is mark 2.\nObject Label: [2]",
        ),
    );
    let vlm = HttpVlm::new(
        Provider::OpenAiCompatible,
        "llava:13b",
        Some(base(&server, Provider::OpenAiCompatible)),
        None,
        settings(),
    )
    .expect("client");
    assert_eq!(
        vlm.describe(),
        format!("openai-compatible:{}/v1:llava:13b", server.url())
    );
    let vlm = Blocking::new(vlm).expect("runtime");
    let q = grasp_question(3);
    let a = vlm.ask(&q.request, &q.parser).expect("answer");
    assert_eq!(a.value.labels, vec![2]);
    assert!(!a.replies[0].structured, "the schema was refused");
    assert_eq!(a.replies[0].retries.len(), 1);
    let reqs = server.requests();
    assert_eq!(reqs.len(), 2);
    assert_eq!(
        reqs[0].header("authorization"),
        None,
        "no key configured, none sent"
    );
    let (first, second) = (reqs[0].json(), reqs[1].json());
    assert_eq!(first["model"], "llava:13b");
    assert_eq!(first["max_tokens"], 2048);
    assert!(first.get("max_completion_tokens").is_none());
    assert_eq!(first["response_format"]["type"], "json_schema");
    assert!(second.get("response_format").is_none());
    assert_eq!(first["messages"], second["messages"]);

    // StructuredMode::Required turns the same refusal into an error.
    let server = Server::start(
        vec![],
        status(
            400,
            &[],
            r#"{"error": {"message": "unknown field response_format"}}"#,
        ),
    );
    let strict = HttpSettings {
        structured: StructuredMode::Required,
        ..settings()
    };
    let vlm = client(&server, Provider::OpenAiCompatible, strict);
    let e = vlm.ask(&q.request, &q.parser).expect_err("rejected");
    assert!(matches!(e, VlmError::Rejected { status: 400, .. }), "{e}");
    assert_eq!(
        server.requests()[0].header("authorization"),
        Some(format!("Bearer {COMPAT_KEY}").as_str())
    );
}

#[test]
fn anthropic_request_shape() {
    let server = Server::start(vec![], answer(Provider::Anthropic, GOOD));
    let vlm = client(&server, Provider::Anthropic, settings());
    let q = grasp_question(3);
    let a = vlm.ask(&q.request, &q.parser).expect("answer");
    assert_eq!(a.value.labels, vec![2]);
    assert_eq!(a.replies[0].model, "claude-test");
    let r = &server.requests()[0];
    assert_eq!(r.target, "/v1/messages");
    assert_eq!(r.header("x-api-key"), Some(ANTHROPIC_KEY));
    assert_eq!(r.header("anthropic-version"), Some("2023-06-01"));
    assert_eq!(r.header("authorization"), None);
    let b = r.json();
    assert_eq!(b["model"], "test-model");
    assert_eq!(b["max_tokens"], 2048);
    assert_eq!(b["system"], q.request.system.as_str());
    assert_eq!(b["messages"].as_array().expect("messages").len(), 1);
    let c = &b["messages"][0]["content"];
    assert_eq!(c[0]["type"], "image");
    assert_eq!(c[0]["source"]["type"], "base64");
    assert_eq!(c[0]["source"]["media_type"], "image/png");
    assert_eq!(
        decode(c[0]["source"]["data"].as_str().expect("data")),
        image().bytes()
    );
    assert_eq!(c[1]["type"], "text");
    assert_eq!(b["output_config"]["format"]["type"], "json_schema");
    assert_eq!(b["output_config"]["format"]["schema"], q.parser_schema());
}

trait SchemaOf {
    fn parser_schema(&self) -> serde_json::Value;
}
impl SchemaOf for prompts::Question<MarkParser> {
    fn parser_schema(&self) -> serde_json::Value {
        use copa_vlm::AnswerParser;
        self.parser.schema()
    }
}

#[test]
fn gemini_request_shape() {
    let server = Server::start(vec![], answer(Provider::Gemini, GOOD));
    let vlm = client(&server, Provider::Gemini, settings());
    let q = grasp_question(3);
    let a = vlm.ask(&q.request, &q.parser).expect("answer");
    assert_eq!(a.value.labels, vec![2]);
    assert_eq!(a.replies[0].model, "gemini-test-001");
    let r = &server.requests()[0];
    assert_eq!(r.target, "/v1beta/models/test-model:generateContent");
    assert!(
        !r.target.contains("key="),
        "the key travels in a header, not the URL"
    );
    assert_eq!(r.header("x-goog-api-key"), Some(GEMINI_KEY));
    assert_eq!(r.header("authorization"), None);
    let b = r.json();
    assert_eq!(
        b["systemInstruction"]["parts"][0]["text"],
        q.request.system.as_str()
    );
    let parts = &b["contents"][0]["parts"];
    assert_eq!(b["contents"][0]["role"], "user");
    assert_eq!(parts[0]["inline_data"]["mime_type"], "image/png");
    assert_eq!(
        decode(parts[0]["inline_data"]["data"].as_str().expect("data")),
        image().bytes()
    );
    assert!(
        parts[1]["text"]
            .as_str()
            .expect("text")
            .contains("hammer the nail")
    );
    let g = &b["generationConfig"];
    assert_eq!(g["responseMimeType"], "application/json");
    assert_eq!(g["responseJsonSchema"], q.parser_schema());
    assert_eq!(g["maxOutputTokens"], 2048);
}

#[test]
fn rate_limits_honour_retry_after() {
    // Anthropic: Retry-After in seconds.
    let server = Server::start(
        vec![status(
            429,
            &[("retry-after", "1")],
            r#"{"type": "error", "error": {"type": "rate_limit_error", "message": "slow down"}}"#,
        )],
        answer(Provider::Anthropic, GOOD),
    );
    let vlm = client(&server, Provider::Anthropic, settings());
    let q = grasp_question(3);
    let a = vlm.ask(&q.request, &q.parser).expect("answer after 429");
    let retries = &a.replies[0].retries;
    assert_eq!(retries.len(), 1);
    assert_eq!(retries[0].reason, "HTTP 429");
    assert_eq!(
        retries[0].wait_s, 1.0,
        "waited what Retry-After said, not the 1 ms backoff"
    );
    assert!(a.replies[0].latency_s >= 1.0);
    assert_eq!(server.requests().len(), 2);

    // OpenAI: retry-after-ms wins over Retry-After.
    let server = Server::start(
        vec![status(
            429,
            &[("retry-after-ms", "30"), ("retry-after", "9")],
            r#"{"error": {"code": "rate_limit_exceeded", "message": "Rate limit reached"}}"#,
        )],
        answer(Provider::OpenAi, GOOD),
    );
    let vlm = client(&server, Provider::OpenAi, settings());
    let a = vlm.ask(&q.request, &q.parser).expect("answer after 429");
    assert!((a.replies[0].retries[0].wait_s - 0.03).abs() < 1e-9);

    // A 429 that persists ends as Unavailable after max_attempts.
    let server = Server::start(
        vec![],
        status(
            429,
            &[("retry-after", "0")],
            r#"{"error": {"message": "busy"}}"#,
        ),
    );
    let vlm = client(&server, Provider::Gemini, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("gives up");
    assert!(
        matches!(
            e,
            VlmError::Unavailable {
                status: 429,
                attempts: 3,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(server.requests().len(), 3);
}

#[test]
fn server_errors_are_retried() {
    let q = grasp_question(3);
    for (p, code) in [
        (Provider::Gemini, 500),
        (Provider::OpenAi, 503),
        (Provider::Anthropic, 529),
    ] {
        let server = Server::start(
            vec![status(code, &[], r#"{"error": {"message": "overloaded"}}"#)],
            answer(p, GOOD),
        );
        let vlm = client(&server, p, settings());
        let a = vlm
            .ask(&q.request, &q.parser)
            .expect("answer after a server error");
        assert_eq!(a.value.labels, vec![2]);
        assert_eq!(a.replies[0].retries[0].reason, format!("HTTP {code}"));
        assert!(a.replies[0].retries[0].wait_s <= 0.01);
        assert_eq!(server.requests().len(), 2);
    }
}

#[test]
fn hangs_time_out_and_are_retried() {
    let q = grasp_question(3);
    let server = Server::start(
        vec![Step::Hang(Duration::from_secs(3))],
        answer(Provider::OpenAi, GOOD),
    );
    let vlm = client(&server, Provider::OpenAi, settings());
    let a = vlm.ask(&q.request, &q.parser).expect("answer after a hang");
    assert_eq!(a.replies[0].retries[0].reason, "timeout");

    let server = Server::start(vec![], Step::Hang(Duration::from_secs(3)));
    let vlm = client(&server, Provider::Anthropic, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("always hangs");
    assert!(
        matches!(
            e,
            VlmError::Timeout {
                attempts: 3,
                timeout_ms: 400,
                ..
            }
        ),
        "{e}"
    );
    log(&format!("{e}\n{e:?}"));
}

#[test]
fn reset_and_cut_connections_are_retried() {
    let q = grasp_question(3);
    let server = Server::start(
        vec![Step::Reset, Step::ShortBody("{\"cho".into())],
        answer(Provider::Gemini, GOOD),
    );
    let vlm = client(&server, Provider::Gemini, settings());
    let a = vlm
        .ask(&q.request, &q.parser)
        .expect("answer after a reset");
    let reasons: Vec<&str> = a.replies[0]
        .retries
        .iter()
        .map(|r| r.reason.as_str())
        .collect();
    assert_eq!(reasons, ["connection", "connection"]);

    let server = Server::start(vec![], Step::Reset);
    let vlm = client(&server, Provider::OpenAi, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("always reset");
    assert!(matches!(e, VlmError::Connection { attempts: 3, .. }), "{e}");
    log(&format!("{e}\n{e:?}"));
}

#[test]
fn truncated_json_bodies_are_retried_then_reported() {
    let q = grasp_question(3);
    let server = Server::start(vec![broken_json()], answer(Provider::OpenAi, GOOD));
    let vlm = client(&server, Provider::OpenAi, settings());
    let a = vlm
        .ask(&q.request, &q.parser)
        .expect("answer after a broken body");
    assert_eq!(a.replies[0].retries[0].reason, "unreadable body");

    let server = Server::start(vec![], broken_json());
    let vlm = client(&server, Provider::Anthropic, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("always broken");
    match &e {
        VlmError::BadResponse {
            attempts,
            detail,
            excerpt,
            ..
        } => {
            assert_eq!(*attempts, 3);
            assert!(detail.contains("invalid JSON"), "{detail}");
            assert!(excerpt.starts_with("{\"choices\""));
        }
        other => panic!("expected BadResponse, got {other}"),
    }
}

#[test]
fn refusals_are_reported_per_provider() {
    let q = grasp_question(3);
    let cases = [
        (
            Provider::OpenAi,
            json!({"model": "m", "choices": [{"message": {"role": "assistant", "content": null,
            "refusal": "I can't help with that."}, "finish_reason": "stop"}]}),
            "I can't help with that.",
        ),
        (
            Provider::Anthropic,
            json!({"model": "m", "content": [], "stop_reason": "refusal"}),
            "refusal",
        ),
        (
            Provider::Gemini,
            json!({"candidates": [{"content": {"parts": []}, "finishReason": "SAFETY"}]}),
            "SAFETY",
        ),
        (
            Provider::Gemini,
            json!({"promptFeedback": {"blockReason": "PROHIBITED_CONTENT"}}),
            "prompt blocked: PROHIBITED_CONTENT",
        ),
    ];
    for (p, body, want) in cases {
        let server = Server::start(vec![], ok(body));
        let vlm = client(&server, p, settings());
        match vlm.ask(&q.request, &q.parser) {
            Err(VlmError::Refused { reason, label }) => {
                assert_eq!(reason, want);
                assert_eq!(label, "grasp_object");
            }
            other => panic!("{p:?}: expected a refusal, got {other:?}"),
        }
        assert_eq!(server.requests().len(), 1, "a refusal is not retried");
    }
}

#[test]
fn cut_answers_are_reported_per_provider() {
    let q = grasp_question(3);
    let partial = r#"{"analysis": "the hammer is"#;
    let cases = [
        (
            Provider::OpenAi,
            json!({"model": "m", "choices": [{"message": {"content": partial}, "finish_reason": "length"}]}),
        ),
        (
            Provider::Anthropic,
            json!({"model": "m", "content": [{"type": "text", "text": partial}], "stop_reason": "max_tokens"}),
        ),
        (
            Provider::Gemini,
            json!({"candidates": [{"content": {"parts": [{"text": partial}]}, "finishReason": "MAX_TOKENS"}]}),
        ),
    ];
    for (p, body) in cases {
        let server = Server::start(vec![], ok(body));
        let vlm = client(&server, p, settings());
        match vlm.ask(&q.request, &q.parser) {
            Err(VlmError::Truncated {
                raw_answer,
                max_tokens,
                ..
            }) => {
                assert_eq!(raw_answer, partial);
                assert_eq!(max_tokens, 2048);
            }
            other => panic!("{p:?}: expected a cut answer, got {other:?}"),
        }
    }
}

#[test]
fn an_answer_that_misses_the_schema_gets_one_reask() {
    let q = grasp_question(3);
    for p in [Provider::OpenAi, Provider::Anthropic, Provider::Gemini] {
        let server = Server::start(
            vec![answer(
                p,
                r#"{"analysis": "it is the nail", "labels": [9]}"#,
            )],
            answer(p, GOOD),
        );
        let vlm = client(&server, p, settings());
        let a = vlm
            .ask(&q.request, &q.parser)
            .expect("answer after the re-ask");
        assert_eq!(a.value.labels, vec![2]);
        let reason = a.reask_reason.expect("re-asked");
        assert!(reason.contains("label 9 does not exist"), "{reason}");
        let reqs = server.requests();
        assert_eq!(reqs.len(), 2);
        let second = reqs[1].json();
        let text = second.to_string();
        assert!(
            text.contains("label 9 does not exist"),
            "the re-ask quotes the error"
        );
        assert!(
            text.contains("it is the nail"),
            "the re-ask shows the first answer"
        );
        let turns = match p {
            Provider::Gemini => second["contents"].as_array().expect("contents").len(),
            _ => second["messages"].as_array().expect("messages").len(),
        };
        let system_turn = usize::from(p == Provider::OpenAi);
        assert_eq!(turns, 3 + system_turn);
        let assistant_role = if p == Provider::Gemini {
            "model"
        } else {
            "assistant"
        };
        assert!(text.contains(&format!("\"role\":\"{assistant_role}\"")));
    }
    // Twice unusable: a clear error keeping the raw answer.
    let server = Server::start(
        vec![],
        answer(Provider::OpenAi, "I think it is the red one."),
    );
    let vlm = client(&server, Provider::OpenAi, settings());
    match vlm.ask(&q.request, &q.parser) {
        Err(VlmError::BadAnswer {
            raw_answer,
            error,
            first_error,
            ..
        }) => {
            assert_eq!(raw_answer, "I think it is the red one.");
            assert!(error.contains("no labels found"));
            assert!(first_error.contains("no labels found"));
        }
        other => panic!("expected BadAnswer, got {other:?}"),
    }
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn auth_and_spend_limit_errors_are_not_retried_and_never_show_the_key() {
    let q = grasp_question(3);
    let echo = format!(
        r#"{{"error": {{"message": "Incorrect API key provided: {OPENAI_KEY}.", "code": "invalid_api_key"}}}}"#
    );
    let server = Server::start(vec![], status(401, &[], &echo));
    let vlm = client(&server, Provider::OpenAi, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("401");
    assert!(matches!(e, VlmError::Auth { status: 401, .. }), "{e}");
    let shown = format!("{e} {e:?} {:?}", vlm.vlm());
    assert!(
        !shown.contains(OPENAI_KEY) && !shown.contains(&OPENAI_KEY[..12]),
        "{shown}"
    );
    assert!(shown.contains("[redacted]"));
    log(&shown);
    assert_eq!(server.requests().len(), 1);

    let server = Server::start(
        vec![],
        status(
            429,
            &[("retry-after", "0")],
            r#"{"error": {"message": "You exceeded your current quota", "code": "insufficient_quota"}}"#,
        ),
    );
    let vlm = client(&server, Provider::OpenAi, settings());
    let e = vlm.ask(&q.request, &q.parser).expect_err("quota");
    assert!(matches!(e, VlmError::SpendLimit { status: 429, .. }), "{e}");
    assert_eq!(server.requests().len(), 1);

    let server = Server::start(
        vec![],
        status(
            403,
            &[],
            r#"{"error": {"code": 403, "message": "API key not valid", "status": "PERMISSION_DENIED"}}"#,
        ),
    );
    let vlm = client(&server, Provider::Gemini, settings());
    assert!(matches!(
        vlm.ask(&q.request, &q.parser),
        Err(VlmError::Auth { status: 403, .. })
    ));
    assert_eq!(server.requests().len(), 1);
}

#[test]
fn independent_questions_run_concurrently() {
    // The server answers only once three requests are open at the same time.
    let server = Server::start(
        vec![],
        Step::Gather(3, Box::new(answer(Provider::Anthropic, GOOD))),
    );
    let vlm = client(
        &server,
        Provider::Anthropic,
        HttpSettings {
            timeout: Duration::from_secs(10),
            retry: RetrySettings {
                max_attempts: 1,
                ..RetrySettings::fast()
            },
            ..settings()
        },
    );
    let qs: Vec<_> = ["hammer the nail", "pour the tea", "open the drawer"]
        .iter()
        .map(|i| prompts::grasp_object(i, &image(), 3).expect("question"))
        .collect();
    let pairs: Vec<(Request, &MarkParser)> =
        qs.iter().map(|q| (q.request.clone(), &q.parser)).collect();
    let results = vlm.ask_all(&pairs);
    assert_eq!(results.len(), 3);
    for r in results {
        assert_eq!(r.expect("concurrent answer").value.labels, vec![2]);
    }
}

#[test]
fn record_then_replay_round_trip() {
    let dir = out_dir("replay");
    let path = dir.join("run.jsonl");
    let server = Server::start(
        vec![answer(Provider::OpenAi, r#"{"labels": [7]}"#)],
        answer(Provider::OpenAi, GOOD),
    );
    let http = HttpVlm::new(
        Provider::OpenAi,
        "gpt-test",
        Some(base(&server, Provider::OpenAi)),
        key_for(Provider::OpenAi),
        settings(),
    )
    .expect("client");
    let rec = Blocking::new(Recorder::new(http, &path).expect("recorder")).expect("runtime");
    let q1 = grasp_question(3);
    let q2 = prompts::task_parts("hammer the nail", "the hammer", &image(), 4).expect("q2");
    let a1 = rec.ask(&q1.request, &q1.parser).expect("a1");
    assert!(
        a1.reask_reason.is_some(),
        "the first answer was out of range"
    );
    let a2 = rec.ask(&q2.request, &q2.parser).expect("a2");
    drop(rec);

    let lines = read_transcript(&path).expect("transcript");
    assert_eq!(lines.len(), 3, "first answer, re-ask, second question");
    assert!(lines.iter().all(|l| l.vlm == "openai:gpt-test"));
    let img = image();
    let stored = images_dir(&path).join(format!("{}.png", img.sha256()));
    assert_eq!(
        std::fs::read(&stored).expect("image stored beside"),
        img.bytes()
    );
    assert_eq!(
        lines[0].request["messages"][0]["parts"][0]["image"]["sha256"],
        img.sha256()
    );
    assert!(
        !lines[0].request.to_string().contains(&img.base64()),
        "images are stored by hash"
    );

    let summary = summarize(&path).expect("summary");
    assert_eq!(summary.exchanges, 3);
    assert_eq!(summary.answered, 3);
    assert_eq!(summary.images, 1);
    assert!(summary.missing_images.is_empty());
    assert_eq!(
        summary.labels,
        vec![("grasp_object".to_owned(), 2), ("task_parts".to_owned(), 1)]
    );

    // Offline: the server is gone and replay gives the same answers.
    drop(server);
    let replay = Blocking::new(Replay::open(&path).expect("replay")).expect("runtime");
    let b1 = replay.ask(&q1.request, &q1.parser).expect("b1");
    let b2 = replay.ask(&q2.request, &q2.parser).expect("b2");
    assert_eq!(b1.value, a1.value);
    assert_eq!(b1.reask_reason, a1.reask_reason);
    assert_eq!(b2.value, a2.value);
    assert_eq!(b2.raw, a2.raw);

    let q3 = prompts::grasp_object("wipe the table", &image(), 3).expect("q3");
    match replay.ask(&q3.request, &q3.parser) {
        Err(e @ VlmError::NotRecorded { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("grasp_object") && msg.contains(&q3.request.key()),
                "{msg}"
            );
            assert!(msg.contains("run.jsonl"));
        }
        other => panic!("expected NotRecorded, got {other:?}"),
    }
}

/// Runs exchanges against every provider with recording (successes and failures, including a
/// provider that echoes the key), then scans every file the tests wrote for keys and auth headers.
#[test]
fn no_key_reaches_a_transcript_a_log_or_an_error() {
    let dir = out_dir("secrets");
    let mut header_values = Vec::new();
    let q = grasp_question(3);
    for p in [
        Provider::OpenAi,
        Provider::OpenAiCompatible,
        Provider::Anthropic,
        Provider::Gemini,
    ] {
        let key = key_str(p);
        let echo = format!(r#"{{"error": {{"message": "bad key {key} for {key}"}}}}"#);
        let server = Server::start(
            vec![status(500, &[], &echo), answer(p, GOOD)],
            status(401, &[], &echo),
        );
        let http =
            HttpVlm::new(p, "m", Some(base(&server, p)), key_for(p), settings()).expect("client");
        let path = dir.join(format!("{}.jsonl", p.name()));
        let rec = Blocking::new(Recorder::new(http, &path).expect("recorder")).expect("runtime");
        let ok = rec.ask(&q.request, &q.parser).expect("answer");
        let err = rec
            .ask(&q.request, &MarkParser::single("Object Label", 1))
            .expect_err("401");
        log(&format!("{p:?}: {ok:?}\n{err}\n{err:?}\n{:?}", rec.vlm()));
        for r in server.requests() {
            for name in ["authorization", "x-api-key", "x-goog-api-key"] {
                if let Some(v) = r.header(name) {
                    header_values.push(v.to_owned());
                }
            }
            assert!(
                r.raw().contains(key),
                "the server did receive the key (the scan is meaningful)"
            );
        }
    }
    assert!(header_values.len() >= 8);
    let mut needles: Vec<String> = vec![
        OPENAI_KEY.into(),
        ANTHROPIC_KEY.into(),
        GEMINI_KEY.into(),
        COMPAT_KEY.into(),
    ];
    needles.extend(header_values);
    needles.extend(["Bearer ".to_owned()]);

    let root = dir.parent().expect("test output root").to_owned();
    let mut scanned = 0;
    let mut stack = vec![root];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let bytes = std::fs::read(&path).expect("read file");
            let text = String::from_utf8_lossy(&bytes);
            for n in &needles {
                assert!(
                    !text.contains(n.as_str()),
                    "{} contains a secret ({}...)",
                    path.display(),
                    &n[..6]
                );
            }
            scanned += 1;
        }
    }
    assert!(scanned >= 5, "scanned {scanned} files");
}
