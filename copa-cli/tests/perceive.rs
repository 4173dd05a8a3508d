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
