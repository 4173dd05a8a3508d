//! Record and replay: transcripts of VLM exchanges.
//!
//! A transcript is a JSON-lines file, one [`Exchange`] per line, with the images of its requests
//! stored beside it in the folder `<file stem>.images/` as `<sha256>.<png|jpg>`. A line holds the
//! request with images replaced by hashes (see [`Request::to_record`]), the request key, the
//! client that answered, and either the reply or the error text. No header, key or other secret is
//! ever written.

use std::collections::HashMap;
use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::VlmError;
use crate::request::{Reply, Request};
use crate::{Vlm, VlmFuture};

/// The transcript format version written.
pub const TRANSCRIPT_VERSION: u32 = 1;

/// One line of a transcript.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Exchange {
    /// The format version.
    pub version: u32,
    /// The request key ([`Request::key`]).
    pub key: String,
    /// The request label.
    pub label: String,
    /// The client that answered (`openai:gpt-4o`, ...).
    pub vlm: String,
    /// Seconds since the Unix epoch when the request was sent.
    pub started_unix_s: f64,
    /// The request, images by hash.
    pub request: Value,
    /// The reply, when there was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reply: Option<Reply>,
    /// The error text, when the exchange failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The image folder of a transcript file.
pub fn images_dir(transcript: &Path) -> PathBuf {
    let stem = transcript
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "transcript".to_owned());
    transcript.with_file_name(format!("{stem}.images"))
}

/// Reads every exchange of a transcript.
pub fn read_transcript(path: &Path) -> Result<Vec<Exchange>, VlmError> {
    let io = |source| VlmError::Io {
        path: path.to_owned(),
        source,
    };
    let file = File::open(path).map_err(io)?;
    let mut out = Vec::new();
    for (i, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let ex: Exchange = serde_json::from_str(&line).map_err(|e| VlmError::Transcript {
            path: path.to_owned(),
            line: i + 1,
            reason: e.to_string(),
        })?;
        if ex.version > TRANSCRIPT_VERSION {
            return Err(VlmError::Transcript {
                path: path.to_owned(),
                line: i + 1,
                reason: format!(
                    "format version {} is newer than {TRANSCRIPT_VERSION}",
                    ex.version
                ),
            });
        }
        out.push(ex);
    }
    Ok(out)
}

/// Wraps a client and writes every exchange to a transcript (appending).
#[derive(Debug)]
pub struct Recorder<V> {
    inner: V,
    path: PathBuf,
    file: Mutex<File>,
}

impl<V: Vlm> Recorder<V> {
    /// Records the exchanges of `inner` into `path` (created or appended to).
    pub fn new(inner: V, path: impl Into<PathBuf>) -> Result<Self, VlmError> {
        let path = path.into();
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent).map_err(|source| VlmError::Io {
                path: parent.to_owned(),
                source,
            })?;
        }
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|source| VlmError::Io {
                path: path.clone(),
                source,
            })?;
        Ok(Recorder {
            inner,
            path,
            file: Mutex::new(file),
        })
    }

    /// The transcript file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The wrapped client.
    pub fn inner(&self) -> &V {
        &self.inner
    }

    fn write_images(&self, request: &Request) -> Result<(), VlmError> {
        let dir = images_dir(&self.path);
        for img in request.images() {
            let file = dir.join(format!("{}.{}", img.sha256(), img.media_type().extension()));
            if file.exists() {
                continue;
            }
            fs::create_dir_all(&dir).map_err(|source| VlmError::Io {
                path: dir.clone(),
                source,
            })?;
            fs::write(&file, img.bytes()).map_err(|source| VlmError::Io { path: file, source })?;
        }
        Ok(())
    }

    fn write(&self, ex: &Exchange) -> Result<(), VlmError> {
        let line = serde_json::to_string(ex).map_err(|e| VlmError::Transcript {
            path: self.path.clone(),
            line: 0,
            reason: e.to_string(),
        })?;
        let mut f = self.file.lock().map_err(|_| VlmError::Transcript {
            path: self.path.clone(),
            line: 0,
            reason: "a writer panicked".to_owned(),
        })?;
        writeln!(f, "{line}")
            .and_then(|()| f.flush())
            .map_err(|source| VlmError::Io {
                path: self.path.clone(),
                source,
            })
    }

    async fn run(&self, request: &Request) -> Result<Reply, VlmError> {
        self.write_images(request)?;
        let started = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs_f64())
            .unwrap_or(0.0);
        let result = self.inner.complete(request).await;
        let ex = Exchange {
            version: TRANSCRIPT_VERSION,
            key: request.key(),
            label: request.label.clone(),
            vlm: self.inner.describe(),
            started_unix_s: started,
            request: request.to_record(),
            reply: result.as_ref().ok().cloned(),
            error: result.as_ref().err().map(ToString::to_string),
        };
        self.write(&ex)?;
        result
    }
}

impl<V: Vlm> Vlm for Recorder<V> {
    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        Box::pin(self.run(request))
    }
}

/// Serves recorded replies by request key, offline and deterministic.
///
/// When a key was recorded several times, the n-th identical request gets the n-th recorded reply
/// (the last one once they are used up).
#[derive(Debug)]
pub struct Replay {
    path: PathBuf,
    by_key: HashMap<String, Vec<Reply>>,
    served: Mutex<HashMap<String, usize>>,
}

impl Replay {
    /// Loads a transcript; failed exchanges in it are skipped.
    pub fn open(path: impl Into<PathBuf>) -> Result<Self, VlmError> {
        let path = path.into();
        let mut by_key: HashMap<String, Vec<Reply>> = HashMap::new();
        for ex in read_transcript(&path)? {
            if let Some(reply) = ex.reply {
                by_key.entry(ex.key).or_default().push(reply);
            }
        }
        Ok(Replay {
            path,
            by_key,
            served: Mutex::new(HashMap::new()),
        })
    }

    /// The number of distinct recorded requests.
    pub fn len(&self) -> usize {
        self.by_key.len()
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.by_key.is_empty()
    }

    fn lookup(&self, request: &Request) -> Result<Reply, VlmError> {
        let key = request.key();
        let Some(replies) = self.by_key.get(&key) else {
            return Err(VlmError::NotRecorded {
                label: request.label.clone(),
                key,
                transcript: self.path.clone(),
                preview: request.preview(),
            });
        };
        let n = match self.served.lock() {
            Ok(mut served) => {
                let n = served.entry(key).or_insert(0);
                let i = *n;
                *n += 1;
                i
            }
            Err(_) => 0,
        };
        let mut reply = replies[n.min(replies.len() - 1)].clone();
        reply.retries.clear();
        Ok(reply)
    }
}

impl Vlm for Replay {
    fn describe(&self) -> String {
        format!("replay:{}", self.path.display())
    }

    fn complete<'a>(&'a self, request: &'a Request) -> VlmFuture<'a> {
        let r = self.lookup(request);
        Box::pin(async move { r })
    }
}

/// A summary of a transcript (what `copa vlm replay-info` prints).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TranscriptSummary {
    /// The file.
    pub path: PathBuf,
    /// Lines (exchanges).
    pub exchanges: usize,
    /// Exchanges with a reply.
    pub answered: usize,
    /// Exchanges that failed.
    pub failed: usize,
    /// Distinct request keys.
    pub distinct_requests: usize,
    /// Count per label, sorted by label.
    pub labels: Vec<(String, usize)>,
    /// Count per answering client, sorted.
    pub clients: Vec<(String, usize)>,
    /// Count per model named in the replies, sorted.
    pub models: Vec<(String, usize)>,
    /// Replies that were schema-constrained.
    pub structured: usize,
    /// Retries recorded in the replies.
    pub retries: usize,
    /// Median reply latency, seconds.
    pub median_latency_s: Option<f64>,
    /// Total reply latency, seconds.
    pub total_latency_s: f64,
    /// Distinct images referenced.
    pub images: usize,
    /// Referenced images missing from the image folder (sha256 values, sorted).
    pub missing_images: Vec<String>,
}

fn counts(items: impl Iterator<Item = String>) -> Vec<(String, usize)> {
    let mut m: HashMap<String, usize> = HashMap::new();
    for i in items {
        *m.entry(i).or_default() += 1;
    }
    let mut v: Vec<_> = m.into_iter().collect();
    v.sort();
    v
}

/// Summarises a transcript and checks that its images are present.
pub fn summarize(path: &Path) -> Result<TranscriptSummary, VlmError> {
    let exchanges = read_transcript(path)?;
    let dir = images_dir(path);
    let mut images: Vec<(String, String)> = Vec::new();
    for ex in &exchanges {
        for m in ex
            .request
            .get("messages")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            for p in m
                .get("parts")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
            {
                if let Some(img) = p.get("image") {
                    let sha = img
                        .get("sha256")
                        .and_then(Value::as_str)
                        .unwrap_or("")
                        .to_owned();
                    let ext = match img.get("media_type").and_then(Value::as_str) {
                        Some("image/jpeg") => "jpg",
                        _ => "png",
                    };
                    images.push((sha, ext.to_owned()));
                }
            }
        }
    }
    images.sort();
    images.dedup();
    let missing_images = images
        .iter()
        .filter(|(sha, ext)| sha.is_empty() || !dir.join(format!("{sha}.{ext}")).is_file())
        .map(|(sha, _)| sha.clone())
        .collect();
    let replies: Vec<&Reply> = exchanges.iter().filter_map(|e| e.reply.as_ref()).collect();
    let mut lat: Vec<f64> = replies.iter().map(|r| r.latency_s).collect();
    lat.sort_by(f64::total_cmp);
    let median_latency_s = (!lat.is_empty()).then(|| {
        let n = lat.len();
        if n % 2 == 1 {
            lat[n / 2]
        } else {
            0.5 * (lat[n / 2 - 1] + lat[n / 2])
        }
    });
    let mut keys: Vec<&str> = exchanges.iter().map(|e| e.key.as_str()).collect();
    keys.sort_unstable();
    keys.dedup();
    Ok(TranscriptSummary {
        path: path.to_owned(),
        exchanges: exchanges.len(),
        answered: replies.len(),
        failed: exchanges.len() - replies.len(),
        distinct_requests: keys.len(),
        labels: counts(exchanges.iter().map(|e| e.label.clone())),
        clients: counts(exchanges.iter().map(|e| e.vlm.clone())),
        models: counts(replies.iter().map(|r| r.model.clone())),
        structured: replies.iter().filter(|r| r.structured).count(),
        retries: replies.iter().map(|r| r.retries.len()).sum(),
        median_latency_s,
        total_latency_s: lat.iter().sum(),
        images: images.len(),
        missing_images,
    })
}
