//! Capture folders: round trip through the writer, the accepted layouts, and errors that name the file
//! and field.

use std::path::{Path, PathBuf};

use copa_capture::CaptureError;
use copa_capture::folder::{CameraFrame, CaptureFolder, write_frame};
use copa_capture::images::{RgbImage, read_depth};
use copa_geom::camera::{PinholeCamera, PlumbBob};
use nalgebra::{Isometry3, Vector3};

mod common;

use common::pose_gap;

struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("copa-capture-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).expect("temp dir");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

fn frame(name: &str) -> CameraFrame {
    let camera = PinholeCamera::new(8, 6, 10.0, 11.0, 3.5, 2.5)
        .expect("camera")
        .with_distortion(PlumbBob {
            k1: -0.1,
            k2: 0.01,
            p1: 0.001,
            p2: 0.0,
            k3: 0.0,
        });
    let depth: Vec<f32> = (0..48)
        .map(|i| {
            if i % 7 == 0 {
                f32::NAN
            } else {
                0.5 + 0.001 * i as f32
            }
        })
        .collect();
    CameraFrame {
        name: name.into(),
        rgb: RgbImage {
            width: 8,
            height: 6,
            data: (0..144).map(|i| i as u8).collect(),
        },
        depth,
        camera,
        world_from_camera: Isometry3::new(
            Vector3::new(0.2, -0.1, 0.9),
            Vector3::new(2.5, 0.3, -0.2),
        ),
    }
}

#[test]
fn written_frames_read_back() {
    let tmp = TempDir::new("round-trip");
    let f = frame("0");
    write_frame(&tmp.0, &f, &["0".into()]).expect("write");
    let capture = CaptureFolder::open(&tmp.0).expect("open");
    assert_eq!(capture.frames(), ["0"]);
    let g = capture.load("0").expect("load");
    assert_eq!(g.rgb, f.rgb);
    assert_eq!(g.camera, f.camera);
    assert!(pose_gap(&g.world_from_camera, &f.world_from_camera) < 1e-12);
    for (a, b) in f.depth.iter().zip(&g.depth) {
        assert_eq!(a.is_nan(), b.is_nan());
        if !a.is_nan() {
            assert!((a - b).abs() <= 0.0005, "{a} vs {b}");
        }
    }
    let err = capture.load("7").expect_err("no such frame");
    assert!(err.to_string().contains("no frame `7`") && err.to_string().contains("frames: 0"));
    // Colour and depth of a size other than the camera's: the file and both sizes are named.
    let small =
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(4, 3, vec![500u16; 12]).expect("4x3");
    small.save(tmp.0.join("depth_0.png")).expect("save");
    let err = capture.load("0").expect_err("small depth").to_string();
    assert!(
        err.contains("depth_0.png") && err.contains("image is 4x3, but the camera is 8x6"),
        "{err}"
    );
    image::RgbImage::new(8, 5)
        .save(tmp.0.join("color_0.png"))
        .expect("save");
    let err = capture.load("0").expect_err("short colour").to_string();
    assert!(
        err.contains("color_0.png") && err.contains("image is 8x5, but the camera is 8x6"),
        "{err}"
    );
}

fn write_npy(path: &Path, descr: &str, shape: &str, data: &[u8]) {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    bytes.extend_from_slice(data);
    std::fs::write(path, bytes).expect("write npy");
}

#[test]
fn npy_depth_in_metres_and_millimetres() {
    let tmp = TempDir::new("npy");
    let f32s: Vec<u8> = [0.0f32, 0.5, f32::NAN, 1.25, -1.0, 2.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let p = tmp.0.join("d.npy");
    write_npy(&p, "<f4", "(2, 3, 1)", &f32s);
    let (w, h, d) = read_depth(&p, 0.001).expect("read");
    assert_eq!((w, h), (3, 2));
    assert!(d[0].is_nan() && d[2].is_nan() && d[4].is_nan());
    assert_eq!((d[1], d[3], d[5]), (0.5, 1.25, 2.0));

    let u16s: Vec<u8> = [0u16, 500, 1250, 65535]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    write_npy(&p, "<u2", "(2, 2)", &u16s);
    let (_, _, d) = read_depth(&p, 0.001).expect("read");
    assert!(d[0].is_nan());
    assert!((d[1] - 0.5).abs() < 1e-6 && (d[2] - 1.25).abs() < 1e-6);

    write_npy(&p, "<i8", "(2, 2)", &[0u8; 32]);
    let err = read_depth(&p, 0.001).expect_err("int64");
    assert!(
        err.to_string().contains("unsupported dtype") && err.to_string().contains("d.npy"),
        "{err}"
    );

    write_npy(&p, "<f4", "(2, 2, 3)", &[0u8; 48]);
    let err = read_depth(&p, 0.001).expect_err("3 channels");
    assert!(err.to_string().contains("shape"), "{err}");

    // A version-2 header that claims 3 GB: an error, not an allocation (found by fuzzing).
    let mut huge = b"\x93NUMPY\x02\x00".to_vec();
    huge.extend_from_slice(&3_000_000_000u32.to_le_bytes());
    huge.extend_from_slice(b"{'descr': '<f4'");
    std::fs::write(&p, &huge).expect("write");
    let err = read_depth(&p, 0.001).expect_err("huge header");
    assert!(err.to_string().contains("truncated"), "{err}");

    // Deeply nested brackets in the header: refused at once (found by fuzzing: the header parser
    // backtracks exponentially on them).
    let mut nested = b"\x93NUMPY\x01\x00\x1f\x00{".to_vec();
    nested.extend_from_slice(&[b'['; 30]);
    std::fs::write(&p, &nested).expect("write");
    let err = read_depth(&p, 0.001).expect_err("nested header");
    assert!(err.to_string().contains("structured dtype"), "{err}");

    std::fs::write(&p, b"not numpy").expect("write");
    assert!(matches!(
        read_depth(&p, 0.001),
        Err(CaptureError::Npy { .. })
    ));
}

fn camera_json(tmp: &TempDir, text: &str) -> Result<CaptureFolder, CaptureError> {
    std::fs::write(tmp.0.join("camera.json"), text).expect("write");
    CaptureFolder::open(&tmp.0)
}

#[test]
fn camera_json_layouts_and_errors() {
    let tmp = TempDir::new("json");
    let intr =
        r#""intrinsics": {"width": 8, "height": 6, "fx": 10, "fy": 10, "cx": 3.5, "cy": 2.5}"#;
    // The gqcnn layout: R_row_major + t, descriptive file patterns, listed frames.
    let ok = camera_json(
        &tmp,
        &format!(
            r#"{{{intr}, "frames": ["3"], "files": {{"color": "color_{{i}}.png (8 bit)", "depth": "depth_{{i}}.npy (float32)"}},
               "world_from_camera": {{"R_row_major": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "t": [0.1, 0.2, 0.8]}}}}"#
        ),
    )
    .expect("gqcnn layout");
    assert_eq!(ok.frames(), ["3"]);
    assert!(
        (ok.world_from_camera().translation.vector - Vector3::new(0.1, 0.2, 0.8)).norm() < 1e-12
    );
    // A 4x4 matrix, frames discovered from the files.
    std::fs::write(tmp.0.join("color_2.png"), b"").expect("touch");
    std::fs::write(tmp.0.join("color_10.png"), b"").expect("touch");
    let ok = camera_json(
        &tmp,
        &format!(r#"{{{intr}, "world_from_camera": {{"matrix_row_major": [[1,0,0,0],[0,1,0,0],[0,0,1,0.5],[0,0,0,1]]}}}}"#),
    )
    .expect("matrix");
    assert_eq!(ok.frames(), ["2", "10"]);
    // A broken image file names the file.
    let err = ok.load("2").expect_err("empty png");
    assert!(err.to_string().contains("color_2.png"), "{err}");

    let cases: [(&str, String, &[&str]); 6] = [
        (
            "syntax",
            "{\"intrinsics\": ".into(),
            &["camera.json", "line 1"],
        ),
        (
            "missing fx",
            r#"{"intrinsics": {"width": 8, "height": 6}, "world_from_camera": {}}"#.into(),
            &["missing field `fx`"],
        ),
        (
            "not a rotation",
            format!(
                r#"{{{intr}, "world_from_camera": {{"R_row_major": [[1,0,0],[0,2,0],[0,0,1]], "t": [0,0,0]}}}}"#
            ),
            &["world_from_camera.R_row_major", "not a rotation"],
        ),
        (
            "quaternion norm",
            format!(
                r#"{{{intr}, "world_from_camera": {{"translation": [0,0,0], "rotation_xyzw": [0,0,0,2]}}}}"#
            ),
            &["rotation_xyzw", "norm"],
        ),
        (
            "no pose",
            format!(r#"{{{intr}, "world_from_camera": {{}}}}"#),
            &["world_from_camera"],
        ),
        (
            "negative focal length",
            r#"{"intrinsics": {"width": 8, "height": 6, "fx": -1, "fy": 10, "cx": 3.5, "cy": 2.5},
                "world_from_camera": {"translation": [0,0,0], "rotation_xyzw": [0,0,0,1]}}"#
                .into(),
            &["intrinsics", "fx"],
        ),
    ];
    for (what, text, needles) in cases {
        let err = camera_json(&tmp, &text).expect_err(what).to_string();
        for needle in needles {
            assert!(err.contains(needle), "{what}: {err:?} lacks {needle:?}");
        }
    }
}

#[test]
fn camera_json_gives_frames_their_own_poses() {
    let tmp = TempDir::new("per-frame");
    let intr =
        r#""intrinsics": {"width": 8, "height": 6, "fx": 10, "fy": 10, "cx": 3.5, "cy": 2.5}"#;
    let pose =
        |y: f64| format!(r#"{{"translation": [0.1, {y}, 0.8], "rotation_xyzw": [0, 1, 0, 0]}}"#);
    // Mixed: frame "a" takes the folder's pose, "b" its own, "c" the gqcnn-style matrix form.
    let ok = camera_json(
        &tmp,
        &format!(
            r#"{{{intr}, "world_from_camera": {}, "frames": ["a", {{"name": "b", "world_from_camera": {}}},
                {{"name": "c", "world_from_camera": {{"R_row_major": [[1, 0, 0], [0, -1, 0], [0, 0, -1]], "t": [0, 0, 2]}}}}]}}"#,
            pose(0.0),
            pose(0.5)
        ),
    )
    .expect("mixed frames");
    assert_eq!(ok.frames(), ["a", "b", "c"]);
    assert_eq!(ok.frame_pose("a"), ok.world_from_camera());
    assert!((ok.frame_pose("b").translation.vector - Vector3::new(0.1, 0.5, 0.8)).norm() < 1e-12);
    assert!((ok.frame_pose("c").translation.vector - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-12);
    // Every frame posed: the top-level pose may be left out and is the first frame's.
    let ok = camera_json(
        &tmp,
        &format!(
            r#"{{{intr}, "frames": [{{"name": "0", "world_from_camera": {}}}, {{"name": "1", "world_from_camera": {}}}]}}"#,
            pose(0.25),
            pose(0.75)
        ),
    )
    .expect("all posed");
    assert_eq!(ok.world_from_camera(), ok.frame_pose("0"));
    assert!((ok.frame_pose("1").translation.vector.y - 0.75).abs() < 1e-12);

    let cases: [(&str, String, &[&str]); 4] = [
        (
            "a frame without a pose and no default",
            format!(
                r#"{{{intr}, "frames": [{{"name": "0", "world_from_camera": {}}}, "1"]}}"#,
                pose(0.0)
            ),
            &[
                "field `world_from_camera`",
                "frame \"1\" has no world_from_camera",
            ],
        ),
        (
            "no pose anywhere",
            format!(r#"{{{intr}, "frames": ["0"]}}"#),
            &["field `world_from_camera`", "missing"],
        ),
        (
            "a bad per-frame pose",
            format!(
                r#"{{{intr}, "frames": [{{"name": "0", "world_from_camera": {{"translation": [0, 0, 0], "rotation_xyzw": [0, 0, 0, 3]}}}}]}}"#
            ),
            &["frames[0].world_from_camera.rotation_xyzw", "norm"],
        ),
        (
            "a frame listed twice",
            format!(
                r#"{{{intr}, "frames": [{{"name": "0", "world_from_camera": {p}}}, {{"name": "0", "world_from_camera": {p}}}]}}"#,
                p = pose(0.0)
            ),
            &["frames[1].name", "listed twice"],
        ),
    ];
    for (what, text, needles) in cases {
        let err = camera_json(&tmp, &text).expect_err(what).to_string();
        for needle in needles {
            assert!(err.contains(needle), "{what}: {err:?} lacks {needle:?}");
        }
    }
}
