//! Any bytes as a `.npy` or PNG depth file, or a mask: an error or an image, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = copa_capture::images::decode_depth_npy(std::path::Path::new("depth.npy"), data, 0.001);
    let _ = copa_capture::images::decode_depth_image(std::path::Path::new("depth.png"), data, 0.001);
    let _ = copa_capture::images::decode_mask(std::path::Path::new("mask.png"), data);
});
