//! The real gqcnn PrimeSense frames of the developers' shared data: folder -> MCAP -> folder keeps
//! every pixel, every depth value and the intrinsics. Skips with a printed reason without the data.

use std::path::PathBuf;

use copa_capture::McapCapture;
use copa_capture::convert::{folder_to_mcap, mcap_to_folder};
use copa_capture::folder::CaptureFolder;
use copa_capture::mcap_out::Ros2WriteOptions;
use copa_capture::observation::{FrameSelect, ObservationOptions};

mod common;

use common::{pose_gap, same_depth as same};

fn shared(test: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("COPA_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let capture = dir.join("data/captures/gqcnn-primesense-clutter");
    if capture.is_dir() {
        Some(capture)
    } else {
        println!("SKIP {test}: {} is absent", capture.display());
        None
    }
}

#[test]
fn gqcnn_frames_survive_mcap_and_back() {
    let Some(dir) = shared("gqcnn_frames_survive_mcap_and_back") else {
        return;
    };
    let folder = CaptureFolder::open(&dir).expect("opens");
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gqcnn");
    std::fs::create_dir_all(&tmp).expect("tmp");
    let mcap_path = tmp.join("gqcnn.mcap");
    let n = folder_to_mcap(&folder, &mcap_path, Ros2WriteOptions::default(), None).expect("writes");
    assert_eq!(n, 5);
    let capture = McapCapture::read(&mcap_path).expect("reads");
    let back_dir = tmp.join("back");
    let written = mcap_to_folder(&capture, &back_dir, &ObservationOptions::default(), None)
        .expect("converts back");
    assert_eq!(written, vec![(back_dir.clone(), 5)]);
    let back = CaptureFolder::open(&back_dir).expect("opens");
    assert_eq!(back.camera(), folder.camera());
    let pose_error = pose_gap(back.world_from_camera(), folder.world_from_camera());
    assert!(pose_error < 1e-12, "pose moved by {pose_error}");
    for (i, name) in folder.frames().iter().enumerate() {
        let original = folder.load(name).expect("original");
        let obs = capture
            .observation(&ObservationOptions {
                frame: FrameSelect::Index(i),
                ..ObservationOptions::default()
            })
            .expect("observation");
        let mid = &obs.cameras[0].frame;
        assert_eq!(mid.rgb, original.rgb, "frame {name}: colour in the MCAP");
        assert!(
            same(&mid.depth, &original.depth),
            "frame {name}: depth in the MCAP"
        );
        assert_eq!(mid.camera, original.camera);
        let again = back.load(&i.to_string()).expect("converted frame");
        assert_eq!(
            again.rgb, original.rgb,
            "frame {name}: colour after the round trip"
        );
        assert!(
            same(&again.depth, &original.depth),
            "frame {name}: depth after the round trip"
        );
        let valid = original.depth.iter().filter(|d| d.is_finite()).count();
        println!("frame {name}: 640x480 colour and {valid} depth readings identical");
    }
}
