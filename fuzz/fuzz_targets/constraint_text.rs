//! Any text as a VLM constraint answer: an error or a constraint set, never a panic; a set that
//! parses prints to canonical text that parses back and prints the same again. The numeric-pose block
//! reader gets the same input.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = copa_constraints::parse_poses(text);
        if let Ok(set) = copa_constraints::parse_text(text) {
            let canonical = set.to_text();
            let back = copa_constraints::parse_text(&canonical).expect("canonical text parses");
            assert_eq!(back.to_text(), canonical, "printing is not stable");
        }
    }
});
