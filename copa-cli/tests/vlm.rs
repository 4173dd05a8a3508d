//! `copa vlm check` against a local OpenAI-compatible server, and `copa vlm replay-info`.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::thread;

const KEY: &str = "compat-cli-test-key-8d2f61b4a7";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Serves each request with the next (status, body), repeating the last; returns the port and the
/// raw requests received.
fn serve(replies: Vec<(u16, String)>) -> (u16, Arc<Mutex<Vec<String>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s = seen.clone();
    thread::spawn(move || {
        for (i, stream) in listener.incoming().enumerate() {
            let Ok(mut stream) = stream else { continue };
            let mut buf = Vec::new();
            let mut chunk = [0u8; 4096];
            while let Ok(n) = stream.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                buf.extend_from_slice(&chunk[..n]);
                let text = String::from_utf8_lossy(&buf);
                if let Some(h) = text.find("\r\n\r\n") {
                    let len = text[..h]
                        .lines()
                        .find_map(|l| {
                            l.to_ascii_lowercase()
                                .strip_prefix("content-length:")
                                .map(|v| v.trim().parse::<usize>().unwrap_or(0))
                        })
                        .unwrap_or(0);
                    if buf.len() >= h + 4 + len {
                        break;
                    }
                }
            }
            s.lock()
                .expect("lock")
                .push(String::from_utf8_lossy(&buf).into_owned());
            let (status, body) = replies[i.min(replies.len() - 1)].clone();
            let resp = format!(
                "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{body}",
                body.len()
            );
            let _ = stream.write_all(resp.as_bytes());
        }
    });
    (port, seen)
}

fn answer(content: &str) -> String {
    serde_json::json!({"model": "local-vlm-7b", "choices": [{"message": {"role": "assistant",
        "content": content}, "finish_reason": "stop"}]})
    .to_string()
}

fn copa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(args)
        .current_dir(root())
        .env("OPENAI_COMPATIBLE_API_KEY", KEY)
        .output()
        .expect("copa runs")
}

#[test]
fn check_reports_latency_and_structured_support() {
    let (port, seen) = serve(vec![(200, answer(r#"{"ok": true}"#))]);
    let spec = format!("openai-compatible:http://127.0.0.1:{port}/v1:local-vlm");
    let out = copa(&["vlm", "check", "--vlm", &spec]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("model              local-vlm-7b"),
        "{stdout}"
    );
    assert!(stdout.contains("structured output  accepted"), "{stdout}");
    assert!(stdout.contains("answer             ok"), "{stdout}");
    assert!(stdout.contains("latency "), "{stdout}");
    assert!(!stdout.contains(KEY));
    let reqs = seen.lock().expect("lock").clone();
    assert_eq!(reqs.len(), 1);
    assert!(reqs[0].starts_with("POST /v1/chat/completions "));
    assert!(reqs[0].to_ascii_lowercase().contains(&format!(
        "authorization: bearer {}",
        KEY.to_ascii_lowercase()
    )));
    assert!(reqs[0].contains("\"json_schema\""));

    // A server that refuses the schema: the check still answers and says so, as JSON.
    let (port, seen) = serve(vec![
        (
            400,
            r#"{"error": {"message": "'response_format' is not supported"}}"#.to_owned(),
        ),
        (200, answer("{\"ok\": true}")),
    ]);
    let spec = format!("openai-compatible:http://127.0.0.1:{port}/v1:local-vlm");
    let out = copa(&["vlm", "check", "--vlm", &spec, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json report");
    assert_eq!(
        v["structured_output"],
        "not accepted (answered without a schema)"
    );
    assert_eq!(v["answer_ok"], true);
    assert_eq!(v["model"], "local-vlm-7b");
    assert!(v["latency_s"].as_f64().expect("latency") >= 0.0);
    assert_eq!(seen.lock().expect("lock").len(), 2);
}

#[test]
fn check_failures_exit_with_the_right_code_and_no_key() {
    // Bad spec: bad input (2).
    let out = copa(&["vlm", "check", "--vlm", "openai-compatible:127.0.0.1:9:m"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad VLM spec"));

    // Missing key for a hosted provider: bad input (2), naming the variable.
    let out = Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(["vlm", "check", "--vlm", "anthropic:claude-test"])
        .env_remove("ANTHROPIC_API_KEY")
        .output()
        .expect("copa runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("ANTHROPIC_API_KEY"));

    // The server rejects the key and echoes it: provider failure (4), key redacted.
    let body = format!(r#"{{"error": {{"message": "Invalid key {KEY}"}}}}"#);
    let (port, seen) = serve(vec![(401, body)]);
    let spec = format!("openai-compatible:http://127.0.0.1:{port}/v1:local-vlm");
    let out = copa(&["vlm", "check", "--vlm", &spec]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("rejected the credentials"), "{stderr}");
    assert!(
        !stderr.contains(KEY) && !stderr.contains(&KEY[..10]),
        "{stderr}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains(KEY));
    assert_eq!(
        seen.lock().expect("lock").len(),
        1,
        "auth errors are not retried"
    );

    // Nothing listening: provider failure (4).
    let port = TcpListener::bind("127.0.0.1:0")
        .expect("bind")
        .local_addr()
        .expect("addr")
        .port();
    let spec = format!("openai-compatible:http://127.0.0.1:{port}/v1:m");
    let out = copa(&["vlm", "check", "--vlm", &spec, "--attempts", "1"]);
    assert_eq!(out.status.code(), Some(4));
}

#[test]
fn replay_info_summarises_the_demo_transcript() {
    let out = copa(&["vlm", "replay-info", "fixtures/vlm/tabletop_hammer.jsonl"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("exchanges          6 (6 answered, 0 failed, 6 distinct requests)"),
        "{stdout}"
    );
    assert!(stdout.contains("task_parts x2"), "{stdout}");
    assert!(
        stdout.contains("images             1 (0 missing)"),
        "{stdout}"
    );

    let out = copa(&[
        "vlm",
        "replay-info",
        "fixtures/vlm/tabletop_hammer.jsonl",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(v["exchanges"], 6);
    assert_eq!(v["models"][0][0], "scripted-demo");

    let out = copa(&["vlm", "replay-info", "fixtures/vlm/no-such-file.jsonl"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-file.jsonl"));

    // replay: as a spec serves the check request only if it was recorded.
    let out = copa(&[
        "vlm",
        "check",
        "--vlm",
        "replay:fixtures/vlm/tabletop_hammer.jsonl",
    ]);
    assert_eq!(out.status.code(), Some(4));
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no answer for request \"check\""));
}
