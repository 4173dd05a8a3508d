//! Any text as a model answer or a provider response body: a value or an error, never a panic.
#![no_main]

use copa_vlm::AnswerParser;
use copa_vlm::answers::{
    ConstraintLinesParser, DirectPoseParser, MarkParser, StepsParser, extract_block, extract_json,
};
use copa_vlm::wire::{classify_error, error_message, parse_response};
use copa_vlm::{Provider, VlmSpec, parse_retry_after};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let marks = data.first().map_or(1, |b| u32::from(*b % 20));
    let _ = MarkParser::single("Object Label", marks).parse(text);
    let _ = MarkParser::multiple("Target Object Part", marks).parse(text);
    let _ = ConstraintLinesParser.parse(text);
    let _ = DirectPoseParser.parse(text);
    let _ = StepsParser.parse(text);
    let _ = extract_json(text);
    let _ = extract_block(text, "Constraint");
    for p in [Provider::OpenAi, Provider::Anthropic, Provider::Gemini] {
        let _ = parse_response(p, text);
    }
    let _ = error_message(text);
    let _ = classify_error(429, text, true);
    let _ = VlmSpec::parse(text);
    let _ = parse_retry_after(text, std::time::SystemTime::UNIX_EPOCH);
});
