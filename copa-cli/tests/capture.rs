//! `copa capture info` and `copa capture convert` on the shipped fixtures and on bad input.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn copa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("copa runs")
}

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
}
