//! Any bytes as imported masks: COCO RLE JSON, a bare RLE counts string, or a label image. An error
//! or masks, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("masks");
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = copa_perception::import::decode_coco_rle(path, text);
        if let Ok(counts) = copa_perception::import::decode_rle_string(text) {
            let _ = copa_perception::import::counts_to_mask(64, 48, &counts);
        }
    }
    let _ = copa_perception::import::decode_label_image(path, data);
});
