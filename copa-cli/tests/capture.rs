//! `copa capture info` and `copa capture convert` on the shipped fixtures and on bad input.

use std::path::PathBuf;

mod common;
use common::{copa, root};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn info_lists_topics_cameras_frames_and_the_first_observation() {
    let out = copa(&[
        "capture",
        "info",
        "fixtures/captures/ros2_two_cameras_python.mcap",
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for want in [
        "/camera/camera/color/image_raw  sensor_msgs/msg/Image [cdr]  3 messages  8x6 rgb8  frame camera_color_optical_frame",
        "/chatter  std_msgs/msg/String [cdr]  3 messages  (not used)",
        "camera: colour /camera/camera/color/image_raw  depth /camera/camera/aligned_depth_to_color/image_raw",
        "panda_link0 -> camera_link (static)",
        "joint states: /joint_states (3 messages",
        "world frame panda_link0",
        "camera at (0.500, 0.000, 1.000)",
    ] {
        assert!(stdout.contains(want), "missing {want:?} in\n{stdout}");
    }
}

#[test]
fn convert_folder_to_mcap_and_back_keeps_the_frames() {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("capture-cli");
    std::fs::create_dir_all(&tmp).expect("tmp");
    let mcap = tmp.join("tabletop.mcap");
    let out = copa(&[
        "capture",
        "convert",
        "fixtures/captures/tabletop",
        mcap.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("wrote 1 frames"));
    let back = tmp.join("back");
    let out = copa(&[
        "capture",
        "convert",
        mcap.to_str().expect("utf-8"),
        back.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let a = image::open(root().join("fixtures/captures/tabletop/color_0.png"))
        .expect("png")
        .to_rgb8();
    let b = image::open(back.join("color_0.png"))
        .expect("png")
        .to_rgb8();
    assert_eq!(a, b);
    let info = copa(&["capture", "info", back.to_str().expect("utf-8")]);
    assert!(
        text(&info.stdout).contains("640x480 fx 600.00"),
        "{}",
        text(&info.stdout)
    );
}

#[test]
fn bad_captures_exit_with_code_2_and_say_why() {
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("capture-cli");
    std::fs::create_dir_all(&tmp).expect("tmp");
    let junk = tmp.join("junk.mcap");
    std::fs::write(&junk, b"hello").expect("write");
    let out = copa(&["capture", "info", junk.to_str().expect("utf-8")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("no MCAP magic"),
        "{}",
        text(&out.stderr)
    );
    let out = copa(&[
        "capture",
        "convert",
        "fixtures/captures/ros2_two_cameras_python.mcap",
        tmp.join("x").to_str().expect("utf-8"),
        "--world-frame",
        "moon",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("to `moon`"),
        "{}",
        text(&out.stderr)
    );
    let out = copa(&[
        "capture",
        "info",
        "fixtures/captures/ros2_two_cameras_python.mcap",
        "--tf-tolerance=-1",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("--tf-tolerance must be a non-negative number of seconds"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_moving_camera_survives_convert_both_ways() {
    use copa_capture::mcap_out::{Ros2CaptureWriter, Ros2WriteOptions};
    use nalgebra::{Isometry3, Vector3};
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("capture-cli-moving");
    std::fs::remove_dir_all(&tmp).ok();
    std::fs::create_dir_all(&tmp).expect("tmp");
    let folder =
        copa_capture::folder::CaptureFolder::open(&root().join("fixtures/captures/tabletop"))
            .expect("fixture");
    let mut frame = folder.load(&folder.frames()[0]).expect("frame");
    let input = tmp.join("moving.mcap");
    let mut w = Ros2CaptureWriter::create(&input, Ros2WriteOptions::default()).expect("create");
    for i in 0..2u64 {
        frame.world_from_camera = Isometry3::new(
            Vector3::new(0.2, 0.1 * i as f64, 0.9),
            Vector3::new(3.1, 0.0, 0.0),
        );
        w.write_frame("camera", 1_000_000_000 + i * 100_000_000, &frame)
            .expect("write");
    }
    w.finish().expect("finish");
    let out_dir = tmp.join("folder");
    let out = copa(&[
        "capture",
        "convert",
        input.to_str().expect("utf-8"),
        out_dir.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let info = copa(&["capture", "info", out_dir.to_str().expect("utf-8")]);
    let stdout = text(&info.stdout);
    for want in [
        "the camera moves; per frame:",
        "0: at (0.200, 0.000, 0.900)",
        "1: at (0.200, 0.100, 0.900)",
    ] {
        assert!(stdout.contains(want), "missing {want:?} in\n{stdout}");
    }
    let back = tmp.join("back.mcap");
    let out = copa(&[
        "capture",
        "convert",
        out_dir.to_str().expect("utf-8"),
        back.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let capture = copa_capture::McapCapture::read(&back).expect("reads");
    let poses: Vec<f64> = (0..2)
        .map(|i| {
            capture
                .observation(&copa_capture::ObservationOptions {
                    frame: copa_capture::observation::FrameSelect::Index(i),
                    ..Default::default()
                })
                .expect("observation")
                .cameras[0]
                .frame
                .world_from_camera
                .translation
                .vector
                .y
        })
        .collect();
    assert!(
        (poses[0] - 0.0).abs() < 1e-12 && (poses[1] - 0.1).abs() < 1e-12,
        "{poses:?}"
    );
}
