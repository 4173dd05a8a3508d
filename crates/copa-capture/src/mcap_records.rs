//! MCAP record framing, checked by copa before any record reaches the `mcap` crate's parser.
//!
//! The `mcap` crate reads a string, map or array by reserving the length its prefix claims, before
//! it compares that length with the bytes its record holds; a corrupt prefix can make it ask for
//! gigabytes. So copa walks the file itself: every record's opcode and `u64` length must fit in the
//! file (or in its chunk), and every length prefix inside a record (strings, maps, arrays, data)
//! must fit in the bytes left in that record. Chunks must hold their claimed compressed size, use a
//! known compression, and claim an uncompressed size of at most [`MAX_COMPRESSION_RATIO`] times
//! their compressed size (plus 1 MiB) and at most [`MAX_CHUNK_UNCOMPRESSED`]. Records inside
//! compressed chunks are checked the same way as they are decompressed, before they are parsed.
//!
//! Layout (MCAP 0x30): magic, then records `opcode: u8, length: u64 LE, body`, the last being the
//! footer, then the magic again. All integers are little-endian; strings are `u32` length + UTF-8;
//! maps and arrays are a `u32` byte length + entries.

use std::collections::HashMap;
use std::path::Path;

use crate::CaptureError;

/// The largest uncompressed/compressed size ratio of a chunk that copa accepts.
pub const MAX_COMPRESSION_RATIO: u64 = 1024;

/// The largest uncompressed size of one chunk that copa accepts, bytes (4 GiB).
pub const MAX_CHUNK_UNCOMPRESSED: u64 = 1 << 32;

const MAGIC_LEN: usize = 8;
/// Opcode and record length.
const RECORD_HEAD: usize = 9;

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// The name of a record kind, for messages.
pub(crate) fn kind_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

/// Where a record sits: its file offset, or the file offset of its chunk and its offset in the
/// chunk's uncompressed records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct At {
    pub file: u64,
    pub in_chunk: Option<u64>,
}

impl At {
    fn error(self, path: &Path, opcode: u8, why: String) -> CaptureError {
        CaptureError::McapRecord {
            path: path.to_path_buf(),
            offset: self.file,
            chunk_offset: self.in_chunk,
            kind: kind_name(opcode),
            why,
        }
    }
}

/// Reads the fields of one record body, checking each length against the bytes left. Offsets in
/// messages count from the start of the record body.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
    end: usize,
}

impl<'a> Fields<'a> {
    fn new(body: &'a [u8]) -> Fields<'a> {
        Fields {
            body,
            pos: 0,
            end: body.len(),
        }
    }

    fn left(&self) -> usize {
        self.end - self.pos
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if n > self.left() {
            return Err(format!(
                "{what} needs {n} bytes at byte {} of the record body, but only {} of its {} bytes remain",
                self.pos,
                self.left(),
                self.body.len()
            ));
        }
        let out = &self.body[self.pos..self.pos + n];
        self.pos += n;
        Ok(out)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    /// A run of bytes after a length prefix of 4 bytes, or of 8 when `wide`.
    fn prefixed(&mut self, wide: bool, what: &str) -> Result<&'a [u8], String> {
        let at = self.pos;
        let claimed = if wide {
            self.u64(what)?
        } else {
            u64::from(self.u32(what)?)
        };
        if claimed > self.left() as u64 {
            return Err(format!(
                "{what} at byte {at} of the record body claims {claimed} bytes, but only {} of its {} bytes remain",
                self.left(),
                self.body.len()
            ));
        }
        self.take(claimed as usize, what)
    }

    fn string(&mut self, what: &str) -> Result<&'a [u8], String> {
        self.prefixed(false, what)
    }

    /// A map of strings to strings: a byte length, then key and value strings filling it exactly.
    fn string_map(&mut self, what: &str) -> Result<(), String> {
        let inner = self.prefixed(false, what)?;
        let start = self.pos - inner.len();
        let mut map = Fields {
            body: self.body,
            pos: start,
            end: self.pos,
        };
        while map.left() > 0 {
            map.string(&format!("a key of {what}"))?;
            map.string(&format!("a value of {what}"))?;
        }
        Ok(())
    }

    /// A map or array of fixed-size entries: a byte length that is a multiple of `entry`.
    fn fixed_entries(&mut self, entry: usize, what: &str) -> Result<(), String> {
        let inner = self.prefixed(false, what)?;
        if inner.len() % entry != 0 {
            return Err(format!(
                "{what} holds {} bytes, not a whole number of {entry}-byte entries",
                inner.len()
            ));
        }
        Ok(())
    }
}

/// What a chunk record holds, once its framing is checked.
pub(crate) struct ChunkFrame<'a> {
    pub compression: String,
    pub uncompressed_size: u64,
    pub data: &'a [u8],
}

/// Checks one record body's length prefixes; returns the chunk's parts for a chunk record.
pub(crate) fn check_body(opcode: u8, body: &[u8]) -> Result<Option<ChunkFrame<'_>>, String> {
    let mut f = Fields::new(body);
    match opcode {
        op::HEADER => {
            f.string("the profile string")?;
            f.string("the library string")?;
        }
        op::FOOTER => {
            f.take(20, "the summary offsets and CRC")?;
        }
        op::SCHEMA => {
            f.take(2, "the schema id")?;
            f.string("the schema name")?;
            f.string("the schema encoding")?;
            f.string("the schema data")?;
        }
        op::CHANNEL => {
            f.take(4, "the channel and schema ids")?;
            f.string("the topic")?;
            f.string("the message encoding")?;
            f.string_map("the metadata map")?;
        }
        op::MESSAGE => {
            f.take(22, "the channel id, sequence and times")?;
        }
        op::CHUNK => {
            f.take(16, "the start and end times")?;
            let uncompressed_size = f.u64("the uncompressed size")?;
            f.take(4, "the uncompressed CRC")?;
            let compression = f.string("the compression string")?;
            let compression = String::from_utf8_lossy(compression).into_owned();
            let data = f.prefixed(true, "the compressed records")?;
            check_chunk_sizes(&compression, data.len() as u64, uncompressed_size)?;
            return Ok(Some(ChunkFrame {
                compression,
                uncompressed_size,
                data,
            }));
        }
        op::MESSAGE_INDEX => {
            f.take(2, "the channel id")?;
            f.fixed_entries(16, "the (time, offset) array")?;
        }
        op::CHUNK_INDEX => {
            f.take(32, "the times, chunk offset and chunk length")?;
            f.fixed_entries(10, "the message index offsets map")?;
            f.take(8, "the message index length")?;
            f.string("the compression string")?;
            f.take(16, "the compressed and uncompressed sizes")?;
        }
        op::ATTACHMENT => {
            f.take(16, "the log and create times")?;
            f.string("the name")?;
            f.string("the media type")?;
            f.prefixed(true, "the attachment data")?;
            f.take(4, "the CRC")?;
        }
        op::ATTACHMENT_INDEX => {
            f.take(40, "the offset, length, times and data size")?;
            f.string("the name")?;
            f.string("the media type")?;
        }
        op::STATISTICS => {
            f.take(42, "the counts and times")?;
            f.fixed_entries(10, "the channel message counts map")?;
        }
        op::METADATA => {
            f.string("the name")?;
            f.string_map("the metadata map")?;
        }
        op::METADATA_INDEX => {
            f.take(16, "the offset and length")?;
            f.string("the name")?;
        }
        op::SUMMARY_OFFSET => {
            f.take(17, "the group opcode, start and length")?;
        }
        op::DATA_END => {
            f.take(4, "the data section CRC")?;
        }
        _ => {}
    }
    Ok(None)
}

fn check_chunk_sizes(compression: &str, compressed: u64, uncompressed: u64) -> Result<(), String> {
    match compression {
        "" => {
            if uncompressed > compressed {
                return Err(format!(
                    "an uncompressed chunk of {compressed} bytes claims {uncompressed} uncompressed bytes"
                ));
            }
        }
        "zstd" | "lz4" => {
            let limit = compressed
                .saturating_mul(MAX_COMPRESSION_RATIO)
                .saturating_add(1 << 20)
                .min(MAX_CHUNK_UNCOMPRESSED);
            if uncompressed > limit {
                return Err(format!(
                    "a chunk of {compressed} compressed bytes claims {uncompressed} uncompressed bytes (copa accepts up to {MAX_COMPRESSION_RATIO} times the compressed size plus 1 MiB, and at most {MAX_CHUNK_UNCOMPRESSED} bytes)"
                ));
            }
        }
        other => {
            return Err(format!(
                "compression `{other}` is not one copa reads (expected zstd, lz4 or none)"
            ));
        }
    }
    Ok(())
}

/// One record of a checked sequence: opcode, where it starts (its opcode byte) and its body.
pub(crate) struct RawRecord<'a> {
    pub opcode: u8,
    pub start: usize,
    pub body: &'a [u8],
}

/// Splits `bytes` into records, checking each one's framing and body. `base` is the file offset
/// of `bytes[0]` (top level) and `chunk` the chunk's file offset when `bytes` are a chunk's
/// records.
fn split<'a>(
    path: &Path,
    bytes: &'a [u8],
    base: usize,
    chunk: Option<u64>,
    stop_at_footer: bool,
) -> Result<(Vec<RawRecord<'a>>, usize), CaptureError> {
    let mut out = Vec::new();
    let mut pos = 0;
    let at = |pos: usize| match chunk {
        None => At {
            file: (base + pos) as u64,
            in_chunk: None,
        },
        Some(c) => At {
            file: c,
            in_chunk: Some(pos as u64),
        },
    };
    while pos < bytes.len() {
        let opcode = bytes[pos];
        if bytes.len() - pos < RECORD_HEAD {
            return Err(at(pos).error(
                path,
                opcode,
                format!(
                    "only {} bytes remain, too few for an opcode and a record length",
                    bytes.len() - pos
                ),
            ));
        }
        let mut len = [0u8; 8];
        len.copy_from_slice(&bytes[pos + 1..pos + RECORD_HEAD]);
        let len = u64::from_le_bytes(len);
        let left = (bytes.len() - pos - RECORD_HEAD) as u64;
        if len > left {
            return Err(at(pos).error(
                path,
                opcode,
                format!(
                    "the record claims {len} bytes, but only {left} remain in the {}",
                    if chunk.is_some() { "chunk" } else { "file" }
                ),
            ));
        }
        let body = &bytes[pos + RECORD_HEAD..pos + RECORD_HEAD + len as usize];
        check_body(opcode, body).map_err(|why| at(pos).error(path, opcode, why))?;
        out.push(RawRecord {
            opcode,
            start: base + pos,
            body,
        });
        pos += RECORD_HEAD + len as usize;
        if stop_at_footer && opcode == op::FOOTER {
            break;
        }
    }
    Ok((out, pos))
}

/// The checked top-level records of a whole file (magic included in `bytes`).
pub(crate) fn top_level<'a>(
    path: &Path,
    bytes: &'a [u8],
) -> Result<Vec<RawRecord<'a>>, CaptureError> {
    let end = bytes.len().saturating_sub(MAGIC_LEN).max(MAGIC_LEN);
    let (records, used) = split(path, &bytes[MAGIC_LEN..end], MAGIC_LEN, None, true)?;
    let footer_ok = records.last().is_some_and(|r| r.opcode == op::FOOTER);
    if !footer_ok || MAGIC_LEN + used != end {
        return Err(CaptureError::Mcap {
            path: path.to_path_buf(),
            message: if footer_ok {
                format!(
                    "{} bytes follow the footer record before the closing magic",
                    end - MAGIC_LEN - used
                )
            } else {
                "the records end without a footer record (the file is truncated or corrupt)".into()
            },
        });
    }
    Ok(records)
}

/// A channel as copa needs it.
#[derive(Debug, Clone)]
pub(crate) struct ChannelInfo {
    pub topic: String,
    pub schema: String,
    pub message_encoding: String,
}

/// A message with its channel.
pub(crate) struct Message<'c, 'd> {
    pub channel: &'c ChannelInfo,
    pub log_time: u64,
    pub data: &'d [u8],
}

/// The fixed part of a message record: channel id, sequence, log time, publish time.
const MESSAGE_HEAD: usize = 22;

/// Schemas and channels seen so far, by id.
#[derive(Default)]
struct Channels {
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, ChannelInfo>,
}

impl Channels {
    /// Takes in one checked record; returns the message when it is one.
    fn record<'c, 'd>(
        &'c mut self,
        path: &Path,
        at: At,
        opcode: u8,
        body: &'d [u8],
    ) -> Result<Option<Message<'c, 'd>>, CaptureError> {
        use mcap::records::Record;
        match opcode {
            op::MESSAGE => {
                // Checked: at least MESSAGE_HEAD bytes.
                let channel_id = u16::from_le_bytes([body[0], body[1]]);
                let mut t = [0u8; 8];
                t.copy_from_slice(&body[6..14]);
                let channel = self.channels.get(&channel_id).ok_or_else(|| {
                    at.error(
                        path,
                        opcode,
                        format!(
                            "the message names channel {channel_id}, which no earlier channel record defines"
                        ),
                    )
                })?;
                Ok(Some(Message {
                    channel,
                    log_time: u64::from_le_bytes(t),
                    data: &body[MESSAGE_HEAD..],
                }))
            }
            op::SCHEMA | op::CHANNEL => {
                let record = mcap::parse_record(opcode, body)
                    .map_err(|e| at.error(path, opcode, e.to_string()))?;
                match record {
                    Record::Schema { header, .. } => {
                        if header.id == 0 {
                            return Err(at.error(path, opcode, "schema id 0 is reserved".into()));
                        }
                        self.schemas.insert(header.id, header.name);
                    }
                    Record::Channel(c) => {
                        let schema = if c.schema_id == 0 {
                            String::new()
                        } else {
                            self.schemas.get(&c.schema_id).cloned().ok_or_else(|| {
                                at.error(
                                    path,
                                    opcode,
                                    format!(
                                        "channel {} (`{}`) names schema {}, which no earlier schema record defines",
                                        c.id, c.topic, c.schema_id
                                    ),
                                )
                            })?
                        };
                        self.channels.insert(
                            c.id,
                            ChannelInfo {
                                topic: c.topic,
                                schema,
                                message_encoding: c.message_encoding,
                            },
                        );
                    }
                    _ => {}
                }
                Ok(None)
            }
            _ => Ok(None),
        }
    }
}

/// The `message_count` of the file's statistics record, when it has one.
pub(crate) fn message_count(records: &[RawRecord<'_>]) -> Option<u64> {
    records
        .iter()
        .find(|r| r.opcode == op::STATISTICS)
        .and_then(|r| r.body.get(..8))
        .map(|b| {
            let mut a = [0u8; 8];
            a.copy_from_slice(b);
            u64::from_le_bytes(a)
        })
}

/// Calls `each` for every message of a checked file, in file order, decompressing chunks; returns
/// every channel the file defines (with or without messages).
pub(crate) fn for_each_message(
    path: &Path,
    records: &[RawRecord<'_>],
    mut each: impl FnMut(Message<'_, '_>) -> Result<(), CaptureError>,
) -> Result<Vec<ChannelInfo>, CaptureError> {
    let mut channels = Channels::default();
    for r in records {
        let at = At {
            file: r.start as u64,
            in_chunk: None,
        };
        if r.opcode != op::CHUNK {
            if let Some(m) = channels.record(path, at, r.opcode, r.body)? {
                each(m)?;
            }
            continue;
        }
        let chunk = check_body(r.opcode, r.body)
            .map_err(|why| at.error(path, r.opcode, why))?
            .ok_or_else(|| at.error(path, r.opcode, "not a chunk".into()))?;
        if chunk.compression.is_empty() {
            let (inner, _) = split(path, chunk.data, 0, Some(at.file), false)?;
            for i in inner {
                let at = At {
                    file: at.file,
                    in_chunk: Some(i.start as u64),
                };
                if let Some(m) = channels.record(path, at, i.opcode, i.body)? {
                    each(m)?;
                }
            }
        } else {
            decompressed_records(path, at, r.body, &chunk, |at, opcode, body| {
                if let Some(m) = channels.record(path, at, opcode, body)? {
                    each(m)?;
                }
                Ok(())
            })?;
        }
    }
    Ok(channels.channels.into_values().collect())
}

/// Decompresses a chunk with the `mcap` crate's streaming reader and passes each record inside
/// it, checked, to `each`. The reader holds at most the chunk's (checked) uncompressed size or
/// its record's size, whichever is larger.
fn decompressed_records(
    path: &Path,
    at: At,
    body: &[u8],
    chunk: &ChunkFrame<'_>,
    mut each: impl FnMut(At, u8, &[u8]) -> Result<(), CaptureError>,
) -> Result<(), CaptureError> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut head = [0u8; RECORD_HEAD];
    head[0] = op::CHUNK;
    head[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let limit = usize::try_from(chunk.uncompressed_size)
        .unwrap_or(usize::MAX)
        .max(RECORD_HEAD + body.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_emit_chunks(false)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    // The chunk record as it stands in the file: its opcode and length, then its body.
    let mut parts: [&[u8]; 2] = [&head, body];
    let mut inner_offset: u64 = 0;
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| {
            at.error(
                path,
                op::CHUNK,
                format!(
                    "{} chunk: {e} (after {inner_offset} of its {} uncompressed bytes)",
                    chunk.compression, chunk.uncompressed_size
                ),
            )
        })?;
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let part = if parts[0].is_empty() { 1 } else { 0 };
                let n = need.min(parts[part].len());
                reader.insert(n).copy_from_slice(&parts[part][..n]);
                reader.notify_read(n);
                parts[part] = &parts[part][n..];
            }
            LinearReadEvent::Record { data, opcode } => {
                let here = At {
                    file: at.file,
                    in_chunk: Some(inner_offset),
                };
                check_body(opcode, data).map_err(|why| here.error(path, opcode, why))?;
                inner_offset += (RECORD_HEAD + data.len()) as u64;
                each(here, opcode, data)?;
            }
        }
    }
    Ok(())
}
