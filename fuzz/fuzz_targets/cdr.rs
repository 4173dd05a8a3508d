//! Every CDR decoder of copa-capture on arbitrary bytes: errors are fine, panics are not.
#![no_main]

use copa_capture::cdr;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = cdr::decode_image(data);
    let _ = cdr::decode_compressed_image(data);
    let _ = cdr::decode_camera_info(data);
    let _ = cdr::decode_tf_message(data);
    let _ = cdr::decode_joint_state(data);
    // Decoded images go on to the pixel converters.
    if let Ok(m) = cdr::decode_image(data) {
        let _ = copa_capture::pixels::image_to_rgb(&m);
        let _ = copa_capture::pixels::image_to_depth(&m, 0.001);
    }
    use copa_capture::foxglove::{self, Encoding};
    for e in [Encoding::Protobuf, Encoding::Json] {
        let _ = foxglove::decode_raw_image(e, data);
        let _ = foxglove::decode_compressed_image(e, data);
        let _ = foxglove::decode_camera_calibration(e, data);
        let _ = foxglove::decode_frame_transforms(e, data);
    }
});
