//! `copa perceive` on the shipped example capture.

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

#[test]
fn perceive_writes_marks_parts_grasps_and_timings() {
    let out = std::env::temp_dir().join(format!("copa-perceive-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let capture = root().join("fixtures/captures/tabletop");
    let result = Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(["perceive", "--capture"])
        .arg(&capture)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run copa");
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        result.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let marks: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("marks.json")).expect("marks.json"))
            .expect("json");
    let marks = marks.as_array().expect("a list");
    // The example holds a block with a nail, a book and a hammer.
    assert!(marks.len() >= 3, "{stdout}");
    let areas: Vec<u64> = marks
        .iter()
        .map(|m| m["pixels"].as_u64().expect("pixels"))
        .collect();
    assert!(
        areas.windows(2).all(|w| w[0] >= w[1]),
        "marks sorted by area"
    );
    for m in marks {
        let img =
            image::open(out.join(m["part_image"].as_str().expect("name"))).expect("parts png");
        assert!(img.width() > 10 && img.height() > 10);
    }
    let objects = image::open(out.join("objects.png")).expect("objects.png");
    assert_eq!((objects.width(), objects.height()), (640, 480));
    let grasps: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("grasps.json")).expect("grasps.json"))
            .expect("json");
    let grasps = grasps.as_array().expect("a list");
    assert!(!grasps.is_empty());
    for g in grasps {
        let w = g["width"].as_f64().expect("width");
        assert!(w > 0.0 && w <= 0.08);
        // Approach from above: negative world z component.
        assert!(g["approach"][2].as_f64().expect("approach") < 0.0);
    }
    let timings: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("timings.json")).expect("timings.json"))
            .expect("json");
    assert!(timings["segment_ms"].as_f64().expect("segment_ms") > 0.0);
    assert!(out.join("grasps.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn perceive_on_a_missing_capture_is_bad_input() {
    let result = Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(["perceive", "--capture", "no-such-capture-folder"])
        .output()
        .expect("run copa");
    assert_eq!(result.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&result.stderr).contains("no-such-capture-folder"));
}

fn perceive(args: &[&std::ffi::OsStr], out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_copa"))
        .arg("perceive")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run copa")
}

#[test]
fn perceive_reads_an_mcap_recording_like_its_folder() {
    let tmp = std::env::temp_dir().join(format!("copa-perceive-mcap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let folder = root().join("fixtures/captures/tabletop");
    let mcap = tmp.join("tabletop.mcap");
    let convert = Command::new(env!("CARGO_BIN_EXE_copa"))
        .args(["capture", "convert"])
        .arg(&folder)
        .arg(&mcap)
        .output()
        .expect("run copa");
    assert!(
        convert.status.success(),
        "{}",
        String::from_utf8_lossy(&convert.stderr)
    );
    let marks = |capture: &std::path::Path, out: &str| -> serde_json::Value {
        let out = tmp.join(out);
        let r = perceive(&["--capture".as_ref(), capture.as_os_str()], &out);
        assert!(
            r.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
        serde_json::from_slice(&std::fs::read(out.join("marks.json")).expect("marks.json"))
            .expect("json")
    };
    let from_folder = marks(&folder, "folder");
    let from_mcap = marks(&mcap, "mcap");
    assert!(from_folder.as_array().is_some_and(|m| m.len() >= 3));
    // The same pixels in, the same marks out.
    assert_eq!(from_folder, from_mcap);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn perceive_masks_the_arm_at_the_recorded_joint_state() {
    let out = std::env::temp_dir().join(format!("copa-perceive-arm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let panda = root().join("fixtures/robots/panda");
    let urdf = panda.join("panda.urdf");
    let spheres = panda.join("collision_spheres.json");
    // A ROS 2 recording (written by the Python mcap tools) with a Panda joint state.
    let mcap = root().join("fixtures/captures/ros2_two_cameras_python.mcap");
    let r = perceive(
        &[
            "--capture".as_ref(),
            mcap.as_os_str(),
            "--robot".as_ref(),
            urdf.as_os_str(),
            "--spheres".as_ref(),
            spheres.as_os_str(),
        ],
        &out,
    );
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        r.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        stdout.contains("arm: panda at the capture's joint state")
            && stdout.contains("panda_finger_joint1"),
        "{stdout}"
    );
    assert!(out.join("arm.png").is_file());
    // A capture folder has no joint state: --joints is needed, and a wrong count is bad input.
    let folder = root().join("fixtures/captures/tabletop");
    let base = [
        "--capture".as_ref(),
        folder.as_os_str(),
        "--robot".as_ref(),
        urdf.as_os_str(),
        "--spheres".as_ref(),
        spheres.as_os_str(),
    ];
    let r = perceive(&base, &out);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("--joints"));
    let mut with_joints = base.to_vec();
    with_joints.push("--joints=0,-0.785,0,-2.356,0,1.571,0.785,0.04".as_ref());
    let r = perceive(&with_joints, &out);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{stdout}");
    assert!(stdout.contains("arm: panda at --joints"), "{stdout}");
    let mut short = base.to_vec();
    short.push("--joints=0,1".as_ref());
    assert_eq!(perceive(&short, &out).status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&out);
}
