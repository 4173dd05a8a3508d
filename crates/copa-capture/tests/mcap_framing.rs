//! MCAP record framing: hand-built files whose length prefixes lie are refused with the record's
//! kind and byte offset, before the `mcap` crate could reserve what they claim.

use std::path::Path;

use copa_capture::{CaptureError, McapCapture};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn string(s: &str) -> Vec<u8> {
    let mut out = (s.len() as u32).to_le_bytes().to_vec();
    out.extend_from_slice(s.as_bytes());
    out
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut out = vec![opcode];
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
    out
}

fn header() -> Vec<u8> {
    record(0x01, &[string("ros2"), string("hand")].concat())
}

fn schema(id: u16, name: &str) -> Vec<u8> {
    let body = [
        id.to_le_bytes().to_vec(),
        string(name),
        string("ros2msg"),
        string(""),
    ]
    .concat();
    record(0x03, &body)
}

fn channel(id: u16, schema: u16, topic: &str) -> Vec<u8> {
    let body = [
        id.to_le_bytes().to_vec(),
        schema.to_le_bytes().to_vec(),
        string(topic),
        string("cdr"),
        0u32.to_le_bytes().to_vec(),
    ]
    .concat();
    record(0x04, &body)
}

fn message(channel: u16, log_time: u64, data: &[u8]) -> Vec<u8> {
    let body = [
        channel.to_le_bytes().to_vec(),
        0u32.to_le_bytes().to_vec(),
        log_time.to_le_bytes().to_vec(),
        log_time.to_le_bytes().to_vec(),
        data.to_vec(),
    ]
    .concat();
    record(0x05, &body)
}

fn chunk(compression: &str, records: &[u8], uncompressed_size: u64) -> Vec<u8> {
    let data = match compression {
        "zstd" => zstd::encode_all(records, 1).expect("zstd"),
        _ => records.to_vec(),
    };
    let body = [
        0u64.to_le_bytes().to_vec(),
        0u64.to_le_bytes().to_vec(),
        uncompressed_size.to_le_bytes().to_vec(),
        0u32.to_le_bytes().to_vec(),
        string(compression),
        (data.len() as u64).to_le_bytes().to_vec(),
        data,
    ]
    .concat();
    record(0x06, &body)
}

/// A whole file around `records`: magic, header, the records, data end, footer, magic.
fn file(records: &[Vec<u8>]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend(header());
    for r in records {
        out.extend_from_slice(r);
    }
    out.extend(record(0x0F, &0u32.to_le_bytes()));
    out.extend(record(0x02, &[0u8; 20]));
    out.extend_from_slice(MAGIC);
    out
}

/// The file offset of the record after the magic and the header.
fn after_header() -> u64 {
    (MAGIC.len() + header().len()) as u64
}

fn refused(bytes: &[u8]) -> (u64, Option<u64>, &'static str, String, String) {
    match McapCapture::from_bytes(Path::new("hand.mcap"), bytes, None) {
        Err(
            e @ CaptureError::McapRecord {
                offset,
                chunk_offset,
                kind,
                ..
            },
        ) => {
            let text = e.to_string();
            let why = match e {
                CaptureError::McapRecord { why, .. } => why,
                _ => unreachable!("matched above"),
            };
            (offset, chunk_offset, kind, why, text)
        }
        Err(other) => panic!("expected a corrupt-record error, got {other}"),
        Ok(_) => panic!("a corrupt file was accepted"),
    }
}

/// A string whose length prefix says `claimed` bytes, followed by `actual` bytes.
fn lying_string(claimed: u32, actual: &str) -> Vec<u8> {
    let mut out = claimed.to_le_bytes().to_vec();
    out.extend_from_slice(actual.as_bytes());
    out
}

#[test]
fn hand_built_files_with_good_framing_read() {
    let records = [schema(1, "std_msgs/msg/String"), channel(3, 1, "/chatter")].concat();
    let inner = [records.clone(), message(3, 42, b"hi")].concat();
    for chunked in [
        chunk("", &inner, inner.len() as u64),
        chunk("zstd", &inner, inner.len() as u64),
    ] {
        let bytes = file(&[chunked]);
        let capture =
            McapCapture::from_bytes(Path::new("hand.mcap"), &bytes, None).expect("a good file");
        let t = &capture.topics()[0];
        assert_eq!(
            (t.topic.as_str(), t.schema.as_str(), t.count, t.first_ns),
            ("/chatter", "std_msgs/msg/String", 1, 42)
        );
    }
}

#[test]
fn a_string_length_past_its_record_is_refused_with_kind_and_offset() {
    // Found by the `mcap` fuzz target: the crate reserved a corrupt 3 GB string length.
    let body = [
        1u16.to_le_bytes().to_vec(),
        lying_string(3_000_000_000, "std_msgs"),
        string("ros2msg"),
        string(""),
    ]
    .concat();
    let bytes = file(&[record(0x03, &body)]);
    let (offset, in_chunk, kind, why, text) = refused(&bytes);
    assert_eq!((offset, in_chunk, kind), (after_header(), None, "schema"));
    assert!(
        why.contains("the schema name at byte 2 of the record body claims 3000000000 bytes"),
        "{why}"
    );
    assert!(
        text.contains(&format!(
            "hand.mcap: corrupt MCAP schema record at byte {}",
            after_header()
        )),
        "{text}"
    );
}

#[test]
fn a_metadata_map_entry_past_its_map_is_refused() {
    // The map holds 12 bytes, but its first key claims 100.
    let map = [12u32.to_le_bytes().to_vec(), lying_string(100, "keyvalue")].concat();
    let body = [
        1u16.to_le_bytes().to_vec(),
        0u16.to_le_bytes().to_vec(),
        string("/t"),
        string("cdr"),
        map,
    ]
    .concat();
    let (offset, _, kind, why, _) = refused(&file(&[record(0x04, &body)]));
    assert_eq!((offset, kind), (after_header(), "channel"));
    assert!(
        why.contains("a key of the metadata map") && why.contains("claims 100 bytes"),
        "{why}"
    );
}

#[test]
fn a_record_length_past_the_file_is_refused() {
    let mut bytes = file(&[schema(1, "x")]);
    let at = after_header() as usize;
    bytes[at + 1..at + 9].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let (offset, _, kind, why, _) = refused(&bytes);
    assert_eq!((offset, kind), (after_header(), "schema"));
    assert!(
        why.contains("claims 1099511627776 bytes") && why.contains("remain in the file"),
        "{why}"
    );
}

#[test]
fn records_inside_chunks_are_checked_with_their_place_in_the_chunk() {
    let bad_channel = {
        let body = [
            1u16.to_le_bytes().to_vec(),
            0u16.to_le_bytes().to_vec(),
            lying_string(2_000_000_000, "/t"),
        ]
        .concat();
        record(0x04, &body)
    };
    let good = schema(1, "x");
    let inner = [good.clone(), bad_channel].concat();
    for compression in ["", "zstd"] {
        let bytes = file(&[chunk(compression, &inner, inner.len() as u64)]);
        let (offset, in_chunk, kind, why, text) = refused(&bytes);
        assert_eq!(
            (offset, in_chunk, kind),
            (after_header(), Some(good.len() as u64), "channel"),
            "{compression:?}: {text}"
        );
        assert!(
            why.contains("the topic") && why.contains("claims 2000000000 bytes"),
            "{why}"
        );
        assert!(
            text.contains(&format!(
                "at byte {} of the records of the chunk at byte {}",
                good.len(),
                after_header()
            )),
            "{text}"
        );
    }
}

#[test]
fn chunks_with_unknown_compression_or_absurd_sizes_are_refused() {
    let inner = schema(1, "x");
    let (_, _, kind, why, _) = refused(&file(&[chunk("brotli", &inner, 10)]));
    assert_eq!(kind, "chunk");
    assert!(why.contains("compression `brotli`"), "{why}");
    let (_, _, _, why, _) = refused(&file(&[chunk("zstd", &inner, 1 << 40)]));
    assert!(
        why.contains("claims 1099511627776 uncompressed bytes"),
        "{why}"
    );
    let (_, _, _, why, _) = refused(&file(&[chunk("", &inner, 1 << 20)]));
    assert!(why.contains("an uncompressed chunk"), "{why}");
    // A compressed chunk whose records run past its real uncompressed size.
    let (_, _, kind, why, _) = refused(&file(&[chunk("zstd", &inner, (inner.len() - 3) as u64)]));
    assert_eq!(kind, "chunk");
    assert!(why.contains("zstd chunk"), "{why}");
}

#[test]
fn short_attachments_messages_and_dangling_ids_are_refused() {
    // An attachment whose data length leaves no room for its CRC (the crate would slice past it).
    let body = [
        [0u8; 16].to_vec(),
        string("a"),
        string("text/plain"),
        4u64.to_le_bytes().to_vec(),
        b"abcd".to_vec(),
    ]
    .concat();
    let (_, _, kind, why, _) = refused(&file(&[record(0x09, &body)]));
    assert_eq!(kind, "attachment");
    assert!(why.contains("the CRC needs 4 bytes"), "{why}");
    let (_, _, kind, _, _) = refused(&file(&[record(0x05, &[0u8; 21])]));
    assert_eq!(kind, "message");
    let (_, _, kind, why, _) = refused(&file(&[message(9, 1, b"")]));
    assert_eq!(kind, "message");
    assert!(why.contains("channel 9"), "{why}");
    let (_, _, kind, why, _) = refused(&file(&[channel(1, 4, "/t")]));
    assert_eq!(kind, "channel");
    assert!(why.contains("schema 4"), "{why}");
}

#[test]
fn a_file_without_its_footer_is_refused() {
    let mut bytes = MAGIC.to_vec();
    bytes.extend(header());
    bytes.extend(schema(1, "x"));
    bytes.extend_from_slice(MAGIC);
    let e = McapCapture::from_bytes(Path::new("hand.mcap"), &bytes, None).expect_err("no footer");
    assert!(e.to_string().contains("without a footer record"), "{e}");
}
