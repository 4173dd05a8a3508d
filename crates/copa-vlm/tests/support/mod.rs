//! A scripted HTTP/1.1 server on 127.0.0.1 that speaks just enough of each provider's protocol and
//! can be told to fail in the ways real services do.

#![allow(dead_code)]

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::{Arc, Condvar, Mutex};
use std::thread;
use std::time::Duration;

use serde_json::{Value, json};

/// What the server does with one request.
#[derive(Clone, Debug)]
pub enum Step {
    /// Answer with a status, extra headers and a body.
    Reply {
        status: u16,
        headers: Vec<(String, String)>,
        body: String,
    },
    /// Read the request, then say nothing for this long and close.
    Hang(Duration),
    /// Read the request, then reset the connection (RST).
    Reset,
    /// Claim a longer body than is sent, then close.
    ShortBody(String),
    /// Wait until `n` requests are in flight at once (or 5 s passed), then answer.
    Gather(usize, Box<Step>),
}

pub fn ok(body: Value) -> Step {
    Step::Reply {
        status: 200,
        headers: vec![],
        body: body.to_string(),
    }
}

pub fn status(status: u16, headers: &[(&str, &str)], body: &str) -> Step {
    Step::Reply {
        status,
        headers: headers
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        body: body.to_owned(),
    }
}

/// A 200 whose body is cut mid-JSON.
pub fn broken_json() -> Step {
    status(200, &[], r#"{"choices": [{"message": {"content": "Obj"#)
}

pub fn openai_answer(content: &str) -> Value {
    json!({"id": "c1", "object": "chat.completion", "model": "gpt-test-2026",
           "choices": [{"index": 0, "message": {"role": "assistant", "content": content, "refusal": null},
                        "finish_reason": "stop"}]})
}

pub fn anthropic_answer(text: &str) -> Value {
    json!({"id": "m1", "type": "message", "role": "assistant", "model": "claude-test",
           "content": [{"type": "text", "text": text}], "stop_reason": "end_turn"})
}

pub fn gemini_answer(text: &str) -> Value {
    json!({"candidates": [{"content": {"role": "model", "parts": [{"text": text}]}, "finishReason": "STOP"}],
           "modelVersion": "gemini-test-001"})
}

/// A request as the server saw it.
#[derive(Clone, Debug)]
pub struct Captured {
    pub method: String,
    pub target: String,
    pub headers: Vec<(String, String)>,
    pub body: String,
}

impl Captured {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    pub fn json(&self) -> Value {
        serde_json::from_str(&self.body).expect("request body is JSON")
    }

    /// The whole request as text (for key scans).
    pub fn raw(&self) -> String {
        let mut s = format!("{} {}\n", self.method, self.target);
        for (k, v) in &self.headers {
            s.push_str(&format!("{k}: {v}\n"));
        }
        s.push_str(&self.body);
        s
    }
}

struct Shared {
    script: Mutex<VecDeque<Step>>,
    fallback: Step,
    captured: Mutex<Vec<Captured>>,
    in_flight: Mutex<usize>,
    cv: Condvar,
}

pub struct Server {
    pub port: u16,
    shared: Arc<Shared>,
}

impl Server {
    /// Serves `script` in order, then `fallback` for every further request.
    pub fn start(script: Vec<Step>, fallback: Step) -> Server {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1");
        let port = listener.local_addr().expect("addr").port();
        let shared = Arc::new(Shared {
            script: Mutex::new(script.into()),
            fallback,
            captured: Mutex::new(Vec::new()),
            in_flight: Mutex::new(0),
            cv: Condvar::new(),
        });
        let s = shared.clone();
        thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(stream) = stream else { continue };
                let s = s.clone();
                thread::spawn(move || handle(stream, &s));
            }
        });
        Server { port, shared }
    }

    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    pub fn requests(&self) -> Vec<Captured> {
        self.shared.captured.lock().expect("lock").clone()
    }
}

fn read_request(stream: &mut TcpStream) -> Option<Captured> {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let head_end = loop {
        let n = stream.read(&mut chunk).ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let mut lines = head.split("\r\n");
    let first = lines.next()?;
    let mut parts = first.split(' ');
    let method = parts.next()?.to_owned();
    let target = parts.next()?.to_owned();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_owned()))
        .collect();
    let len: usize = headers
        .iter()
        .find(|(k, _)| k == "content-length")
        .and_then(|(_, v)| v.parse().ok())
        .unwrap_or(0);
    let mut body = buf[head_end + 4..].to_vec();
    while body.len() < len {
        let n = stream.read(&mut chunk).ok()?;
        if n == 0 {
            break;
        }
        body.extend_from_slice(&chunk[..n]);
    }
    Some(Captured {
        method,
        target,
        headers,
        body: String::from_utf8_lossy(&body).into_owned(),
    })
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        401 => "Unauthorized",
        429 => "Too Many Requests",
        500 => "Internal Server Error",
        503 => "Service Unavailable",
        _ => "Status",
    }
}

fn handle(mut stream: TcpStream, s: &Shared) {
    let Some(req) = read_request(&mut stream) else {
        return;
    };
    s.captured.lock().expect("lock").push(req);
    let step = s
        .script
        .lock()
        .expect("lock")
        .pop_front()
        .unwrap_or_else(|| s.fallback.clone());
    serve(&mut stream, step, s);
}

fn serve(stream: &mut TcpStream, step: Step, s: &Shared) {
    match step {
        Step::Reply {
            status,
            headers,
            body,
        } => {
            let mut head = format!(
                "HTTP/1.1 {status} {}\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n",
                reason(status),
                body.len()
            );
            for (k, v) in headers {
                head.push_str(&format!("{k}: {v}\r\n"));
            }
            head.push_str("\r\n");
            let _ = stream.write_all(head.as_bytes());
            let _ = stream.write_all(body.as_bytes());
            let _ = stream.flush();
        }
        Step::Hang(d) => thread::sleep(d),
        Step::Reset => {
            let _ = socket2::SockRef::from(&*stream).set_linger(Some(Duration::ZERO));
        }
        Step::ShortBody(body) => {
            let head = format!(
                "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\nconnection: close\r\n\r\n",
                body.len() + 500
            );
            let _ = stream.write_all(head.as_bytes());
            let _ = stream.write_all(body.as_bytes());
            let _ = stream.flush();
        }
        Step::Gather(n, then) => {
            let mut k = s.in_flight.lock().expect("lock");
            *k += 1;
            s.cv.notify_all();
            let (k, timeout) =
                s.cv.wait_timeout_while(k, Duration::from_secs(5), |k| *k < n)
                    .expect("wait");
            drop(k);
            if timeout.timed_out() {
                serve(
                    stream,
                    status(503, &[], r#"{"error": {"message": "not concurrent"}}"#),
                    s,
                );
            } else {
                serve(stream, *then, s);
            }
        }
    }
}

/// Where the tests write transcripts and logs (scanned for keys by the secrecy test).
pub fn out_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("copa-vlm-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create test output dir");
    dir
}

/// Appends a line to the shared test log.
pub fn log(line: &str) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("copa-vlm-tests");
    let _ = std::fs::create_dir_all(&dir);
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("test.log"))
        .expect("open test log");
    let _ = writeln!(f, "{line}");
}
