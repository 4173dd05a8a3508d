//! MCAP files of arbitrary bytes through the reader and observation builder: errors, not panics.
#![no_main]

use copa_capture::McapCapture;
use copa_capture::observation::ObservationOptions;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(capture) = McapCapture::from_bytes(std::path::Path::new("fuzz.mcap"), data, None) {
        let _ = capture.cameras();
        let _ = capture.observation(&ObservationOptions::default());
    }
});
