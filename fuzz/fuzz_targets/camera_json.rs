//! Any bytes as `camera.json`: an error or a capture, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = copa_capture::folder::parse_camera_json(std::path::Path::new("camera.json"), text);
    }
});
