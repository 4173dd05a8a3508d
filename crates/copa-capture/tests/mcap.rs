//! MCAP in and out: fixtures written by the Python `mcap` packages and by copa, round trips, plans,
//! annotated images, and bad input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use copa_capture::folder::CameraFrame;
use copa_capture::images::RgbImage;
use copa_capture::mcap_out::{
    FoxgloveWriteOptions, FoxgloveWriter, Ros2CaptureWriter, Ros2WriteOptions,
};
use copa_capture::messages::{CameraInfoMsg, ImageMsg};
use copa_capture::observation::{CameraTopics, FrameSelect, Registration};
use copa_capture::plan::{Plan, plan_json_schema};
use copa_capture::{CaptureError, McapCapture, ObservationOptions, cdr};
use copa_geom::camera::PinholeCamera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/captures")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("mcap-tests");
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

fn synthetic(w: usize, h: usize) -> CameraFrame {
    let mut data = Vec::new();
    let mut depth = Vec::new();
    for v in 0..h {
        for u in 0..w {
            data.extend([(u * 7) as u8, (v * 11) as u8, ((u * v) % 256) as u8]);
            depth.push(if (u + v) % 5 == 0 {
                f32::NAN
            } else {
                0.4 + 0.001 * (u * h + v) as f32
            });
        }
    }
    CameraFrame {
        name: "0".into(),
        rgb: RgbImage {
            width: w,
            height: h,
            data,
        },
        depth,
        camera: PinholeCamera::new(
            w as u32,
            h as u32,
            30.0,
            31.0,
            w as f64 / 2.0,
            h as f64 / 2.0,
        )
        .expect("camera"),
        world_from_camera: Isometry3::from_parts(
            Translation3::new(0.3, -0.1, 0.9),
            UnitQuaternion::from_euler_angles(3.0, 0.1, -0.4),
        ),
    }
}

fn same_depth(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

#[test]
fn python_ros2_bag_gives_two_cameras_with_poses_depth_and_joints() {
    let capture = McapCapture::read(&fixture("ros2_two_cameras_python.mcap")).expect("reads");
    let cams = capture.cameras();
    assert_eq!(cams.len(), 2, "{cams:?}");
    let cam = &cams[0];
    assert_eq!(cam.color, "/cam2/cam2/color/image_raw");
    assert_eq!(
        cam.depth.as_deref(),
        Some("/cam2/cam2/depth/image_rect_raw")
    );
    assert_eq!(
        cam.depth_info.as_deref(),
        Some("/cam2/cam2/depth/camera_info")
    );
    let rs = &cams[1];
    assert_eq!(rs.name, "camera");
    assert_eq!(
        rs.depth.as_deref(),
        Some("/camera/camera/aligned_depth_to_color/image_raw")
    );
    assert_eq!(
        rs.color_info.as_deref(),
        Some("/camera/camera/color/camera_info")
    );
    let other = capture
        .topics()
        .iter()
        .find(|t| t.topic == "/chatter")
        .expect("listed");
    assert_eq!(other.count, 3);

    let obs = capture
        .observation(&ObservationOptions {
            cameras: vec![rs.clone(), cam.clone()],
            frame: FrameSelect::Index(1),
            ..ObservationOptions::default()
        })
        .expect("observation");
    assert_eq!(obs.world_frame, "panda_link0");
    assert_eq!(obs.stamp_ns, 1_700_000_000_100_000_000);
    let a = &obs.cameras[0];
    assert_eq!(a.registration, Registration::Aligned);
    assert_eq!(a.depth_stamp_ns - a.color_stamp_ns, 10_000_000);
    let f = &a.frame;
    assert_eq!((f.camera.fx, f.camera.cx, f.camera.cy), (10.0, 3.5, 2.5));
    for v in 0..6 {
        for u in 0..8 {
            let i = v * 8 + u;
            assert_eq!(
                &f.rgb.data[i * 3..i * 3 + 3],
                &[10 * u as u8, 20 * v as u8, (100 + u + v) as u8]
            );
            let d = f.depth[i];
            if u == 0 && v == 0 {
                assert!(d.is_nan());
            } else {
                assert!(
                    (d - (500 + 10 * u + v) as f32 / 1000.0).abs() < 1e-6,
                    "{u},{v}: {d}"
                );
            }
        }
    }
    // camera_link 180 degrees about x at (0.5, 0, 1): the optical axis points down.
    let t = f.world_from_camera.translation.vector;
    assert!((t - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-12);
    assert!(
        (f.world_from_camera.rotation * Vector3::z() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12
    );
    // The second camera: bgr8 swapped to RGB, depth reprojected from a camera 2 cm to the side.
    let b = &obs.cameras[1];
    assert_eq!(&b.frame.rgb.data[3..6], &[10, 0, 101]);
    assert!(matches!(b.registration, Registration::Reprojected { .. }));
    let valid: Vec<f32> = b
        .frame
        .depth
        .iter()
        .copied()
        .filter(|d| d.is_finite())
        .collect();
    assert!(valid.len() >= 40, "{} reprojected pixels", valid.len());
    assert!(valid.iter().all(|d| (d - 0.8).abs() < 1e-5));
    let joints = obs.joint_state.expect("joint state");
    assert_eq!(joints.name.len(), 7);
    assert!((joints.position[0] - 0.1).abs() < 1e-12);
}

#[test]
fn python_foxglove_protobuf_capture_reads() {
    let capture = McapCapture::read(&fixture("foxglove_protobuf_python.mcap")).expect("reads");
    let obs = capture
        .observation(&ObservationOptions::default())
        .expect("observation");
    assert_eq!(obs.world_frame, "world");
    let f = &obs.cameras[0].frame;
    assert_eq!(obs.cameras[0].topics.color, "/cam/color");
    assert_eq!(
        obs.cameras[0].topics.color_info.as_deref(),
        Some("/cam/calibration")
    );
    assert_eq!(f.camera.fy, 10.0);
    assert_eq!(&f.rgb.data[..6], &[0, 0, 100, 10, 0, 101]);
    assert!((f.depth[3] - 0.53).abs() < 1e-6);
    assert!((f.world_from_camera.translation.vector - Vector3::new(0.1, -0.2, 0.7)).norm() < 1e-12);
}

#[test]
fn copa_ros2_writer_round_trips_exactly() {
    let frame = synthetic(20, 15);
    let path = tmp("roundtrip.mcap");
    let mut w = Ros2CaptureWriter::create(&path, Ros2WriteOptions::default()).expect("create");
    w.write_frame("camera", 5_000_000_000, &frame)
        .expect("write");
    w.finish().expect("finish");
    let capture = McapCapture::read(&path).expect("read");
    let obs = capture
        .observation(&ObservationOptions::default())
        .expect("observation");
    assert_eq!(obs.world_frame, "world");
    let back = &obs.cameras[0].frame;
    assert_eq!(back.rgb, frame.rgb);
    assert!(same_depth(&back.depth, &frame.depth));
    assert_eq!(back.camera, frame.camera);
    assert!(
        (back.world_from_camera.to_homogeneous() - frame.world_from_camera.to_homogeneous())
            .abs()
            .max()
            < 1e-12
    );
}

#[test]
fn committed_copa_fixtures_read_back() {
    let capture = McapCapture::read(&fixture("ros2_copa.mcap")).expect("reads");
    let obs = capture
        .observation(&ObservationOptions {
            frame: FrameSelect::Last,
            ..Default::default()
        })
        .expect("obs");
    let f = &obs.cameras[0].frame;
    assert_eq!((f.rgb.width, f.rgb.height), (16, 12));
    assert_eq!(&f.rgb.data[3..6], &[16, 0, 199]);
    assert!(f.depth[0].is_nan() && (f.depth[1] - 0.61).abs() < 1e-6);
    assert_eq!(obs.joint_state.expect("joints").position, vec![0.5, -0.5]);
    // The Foxglove plan scene is a capture too (its JSON images, calibration and /tf).
    let scene = McapCapture::read(&fixture("foxglove_plan_copa.mcap")).expect("reads");
    let obs = scene
        .observation(&ObservationOptions::default())
        .expect("obs");
    assert_eq!(obs.cameras[0].frame.rgb, f.rgb);
    assert!(same_depth(&obs.cameras[0].frame.depth, &f.depth));
    let kinds: BTreeMap<&str, &str> = scene
        .topics()
        .iter()
        .map(|t| (t.topic.as_str(), t.schema.as_str()))
        .collect();
    assert_eq!(kinds["/plan/scene"], "foxglove.SceneUpdate");
    assert_eq!(kinds["/camera/points"], "foxglove.PointCloud");
}

#[test]
fn foxglove_writer_scene_has_every_entity() {
    let path = tmp("scene.mcap");
    let mut w = FoxgloveWriter::create(&path, FoxgloveWriteOptions::default()).expect("create");
    w.write_camera("cam", 1, &synthetic(8, 6)).expect("camera");
    let mut plan = Plan::new("x", "world");
    plan.elements.push(copa_capture::plan::Element {
        name: "handle".into(),
        kind: copa_capture::plan::ElementKind::Vector,
        point: [0.0; 3],
        direction: [0.0, 0.0, -1.0],
        length: None,
    });
    w.write_plan(1, &plan).expect("plan");
    w.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    let mut ids = Vec::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        if m.channel.topic == "/plan/scene" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).expect("json");
            for e in v["entities"].as_array().expect("entities") {
                ids.push(e["id"].as_str().expect("id").to_string());
                let arrow = &e["arrows"][0]["pose"]["orientation"];
                // +x turned onto -z.
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    arrow["w"].as_f64().expect("w"),
                    arrow["x"].as_f64().expect("x"),
                    arrow["y"].as_f64().expect("y"),
                    arrow["z"].as_f64().expect("z"),
                ));
                assert!((q * Vector3::x() + Vector3::z()).norm() < 1e-9);
            }
        }
    }
    assert_eq!(ids, ["element/handle"]);
}

#[test]
fn plan_json_round_trips_and_schema_file_is_current() {
    let mut plan = Plan::new("open the drawer", "panda_link0");
    plan.timings.push(copa_capture::plan::Timing {
        stage: "grasp".into(),
        seconds: 0.25,
    });
    let text = plan.to_json();
    assert_eq!(
        Plan::from_json(Path::new("p.json"), &text).expect("parses"),
        plan
    );
    let bad = text.replace("copa.plan/1", "copa.plan/2");
    let err = Plan::from_json(Path::new("p.json"), &bad).expect_err("other major");
    assert!(err.to_string().contains("copa.plan/2"), "{err}");
    let schema_file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("schema/plan.schema.json");
    if std::env::var_os("COPA_UPDATE_PLAN_SCHEMA").is_some() {
        std::fs::write(&schema_file, plan_json_schema()).expect("writes the schema");
    }
    let committed = std::fs::read_to_string(&schema_file).expect("schema file");
    assert_eq!(
        committed,
        plan_json_schema(),
        "regenerate schema/plan.schema.json: COPA_UPDATE_PLAN_SCHEMA=1 cargo test -p copa-capture --test mcap"
    );
}

#[test]
fn annotated_png_draws_markers_and_masks() {
    use copa_capture::annotate::{Overlay, annotate};
    let img = RgbImage {
        width: 10,
        height: 10,
        data: vec![0; 300],
    };
    let mask = copa_geom::mask::Mask::from_fn(10, 10, |u, _| u >= 8);
    let out = annotate(
        &img,
        &[
            Overlay::Marker {
                at: (2.0, 2.0),
                radius: 1.0,
                color: [255, 0, 0],
            },
            Overlay::Mask {
                mask,
                color: [0, 0, 200],
                alpha: 0.5,
                outline: false,
            },
            Overlay::Line {
                from: (0.0, 9.0),
                to: (5.0, 9.0),
                width: 1.0,
                color: [0, 255, 0],
            },
        ],
    )
    .expect("annotates");
    let px = |u: usize, v: usize| &out.data[(v * 10 + u) * 3..(v * 10 + u) * 3 + 3];
    assert_eq!(px(2, 2), [255, 0, 0]);
    assert_eq!(px(9, 0), [0, 0, 100]);
    assert_eq!(px(3, 9), [0, 255, 0]);
    assert_eq!(px(5, 5), [0, 0, 0]);
    let path = tmp("annotated.png");
    copa_capture::annotate::write_annotated_png(&path, &img, &[]).expect("writes");
    assert_eq!(copa_capture::images::read_rgb(&path).expect("reads"), img);
}

/// Writes an MCAP of raw CDR messages: `(topic, schema, encoding, data)`.
fn raw_mcap(name: &str, messages: &[(&str, &str, &str, Vec<u8>)]) -> PathBuf {
    let path = tmp(name);
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).expect("file"),
    ))
    .expect("writer");
    for (i, (topic, schema, enc, data)) in messages.iter().enumerate() {
        let s = w.add_schema(schema, "ros2msg", b"").expect("schema");
        let c = w
            .add_channel(s, topic, enc, &BTreeMap::new())
            .expect("channel");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: i as u32,
                log_time: 1000 + i as u64,
                publish_time: 0,
            },
            data,
        )
        .expect("write");
    }
    w.finish().expect("finish");
    path
}

fn image(w: u32, h: u32, enc: &str, bpp: u32, frame: &str) -> Vec<u8> {
    cdr::encode_image(&ImageMsg {
        stamp_ns: 1000,
        frame_id: frame.into(),
        width: w,
        height: h,
        encoding: enc.into(),
        is_bigendian: false,
        step: w * bpp,
        data: vec![1; (w * h * bpp) as usize],
    })
}

fn info(w: u32, h: u32, frame: &str) -> Vec<u8> {
    cdr::encode_camera_info(&copa_capture::mcap_out::camera_info_msg(
        1000,
        frame,
        &PinholeCamera::new(w, h, 5.0, 5.0, 2.0, 2.0).expect("camera"),
    ))
}

fn err_of(path: &Path, options: &ObservationOptions) -> String {
    match McapCapture::read(path) {
        Err(e) => e.to_string(),
        Ok(c) => c.observation(options).expect_err("should fail").to_string(),
    }
}

#[test]
fn bad_input_gives_errors_that_say_what_was_found_and_expected() {
    let good = std::fs::read(fixture("ros2_copa.mcap")).expect("fixture");
    let cut = tmp("cut.mcap");
    std::fs::write(&cut, &good[..good.len() / 2]).expect("write");
    let e = McapCapture::read(&cut).expect_err("truncated");
    assert!(
        matches!(e, CaptureError::Mcap { .. }) && e.to_string().contains("truncated"),
        "{e}"
    );
    let junk = tmp("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").expect("write");
    assert!(
        McapCapture::read(&junk)
            .expect_err("junk")
            .to_string()
            .contains("no MCAP magic")
    );
    // Corrupt bytes in the middle: an error or a capture, never a panic.
    for i in (8..good.len() - 8).step_by(97) {
        let mut b = good.clone();
        b[i] ^= 0x5a;
        let _ = McapCapture::from_bytes(Path::new("x.mcap"), &b, None)
            .map(|c| c.observation(&ObservationOptions::default()));
    }

    let o = ObservationOptions::default();
    let e = err_of(&raw_mcap("empty.mcap", &[]), &o);
    assert!(
        e.contains("no colour image topic") && e.contains("no messages"),
        "{e}"
    );
    let e = err_of(
        &raw_mcap(
            "enc.mcap",
            &[("/c", "sensor_msgs/msg/Image", "json", vec![])],
        ),
        &o,
    );
    assert!(
        e.contains("message encoding `json`") && e.contains("expected cdr"),
        "{e}"
    );
    let e = err_of(
        &raw_mcap(
            "trunc_msg.mcap",
            &[(
                "/c/color/image_raw",
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "rgb8", 3, "f")[..30].to_vec(),
            )],
        ),
        &o,
    );
    assert!(
        e.contains("/c/color/image_raw") && e.contains("truncated"),
        "{e}"
    );
    let e = err_of(
        &raw_mcap(
            "noinfo.mcap",
            &[
                (
                    "/c/color/image_raw",
                    "sensor_msgs/msg/Image",
                    "cdr",
                    image(4, 4, "rgb8", 3, "f"),
                ),
                (
                    "/c/aligned_depth_to_color/image_raw",
                    "sensor_msgs/msg/Image",
                    "cdr",
                    image(4, 4, "16UC1", 2, "f"),
                ),
            ],
        ),
        &o,
    );
    assert!(
        e.contains("no usable camera info") && e.contains("/c/color/camera_info"),
        "{e}"
    );
    let e = err_of(
        &raw_mcap(
            "sizes.mcap",
            &[
                (
                    "/c/color/image_raw",
                    "sensor_msgs/msg/Image",
                    "cdr",
                    image(4, 4, "rgb8", 3, "f"),
                ),
                (
                    "/c/color/camera_info",
                    "sensor_msgs/msg/CameraInfo",
                    "cdr",
                    info(4, 4, "f"),
                ),
                (
                    "/c/aligned_depth_to_color/image_raw",
                    "sensor_msgs/msg/Image",
                    "cdr",
                    image(6, 4, "16UC1", 2, "f"),
                ),
            ],
        ),
        &o,
    );
    assert!(
        e.contains("is 4x4, but registered depth") && e.contains("6x4"),
        "{e}"
    );
    let e = err_of(
        &raw_mcap(
            "yuv.mcap",
            &[(
                "/c/color/image_raw",
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "yuv422", 2, "f"),
            )],
        ),
        &o,
    );
    assert!(e.contains("yuv422") && e.contains("rgb8"), "{e}");
    let no_tf = raw_mcap(
        "notf.mcap",
        &[
            (
                "/c/color/image_raw",
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "rgb8", 3, "f"),
            ),
            (
                "/c/color/camera_info",
                "sensor_msgs/msg/CameraInfo",
                "cdr",
                info(4, 4, "f"),
            ),
            (
                "/c/aligned_depth_to_color/image_raw",
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "16UC1", 2, "f"),
            ),
        ],
    );
    let e = err_of(
        &no_tf,
        &ObservationOptions {
            world_frame: Some("panda_link0".into()),
            ..Default::default()
        },
    );
    assert!(
        e.contains("no transform from `f` to `panda_link0`") && e.contains("no TF messages"),
        "{e}"
    );
    let e = err_of(
        &no_tf,
        &ObservationOptions {
            cameras: vec![CameraTopics {
                color: "/nope".into(),
                ..Default::default()
            }],
            ..Default::default()
        },
    );
    assert!(
        e.contains("`/nope` is absent")
            && e.contains("/c/color/image_raw (sensor_msgs/msg/Image, 1 messages)"),
        "{e}"
    );
    let _unused: Option<CameraInfoMsg> = None;
}

#[test]
fn image_sizes_are_checked_before_allocating() {
    // Found by the `cdr` fuzz target: a 32FC1 header claiming an enormous image with no data.
    let m = ImageMsg {
        stamp_ns: 0,
        frame_id: String::new(),
        width: 0x3000_0000,
        height: 0x10_0000,
        encoding: "32FC1".into(),
        is_bigendian: false,
        step: 0,
        data: vec![0; 16],
    };
    let data = cdr::encode_image(&m);
    let decoded = cdr::decode_image(&data).expect("decodes");
    let e = copa_capture::pixels::image_to_depth(&decoded, 0.001).expect_err("too large");
    assert!(e.contains("too large"), "{e}");
    let small = ImageMsg {
        width: 4,
        height: 4,
        step: 16,
        ..m
    };
    let e = copa_capture::pixels::image_to_depth(&small, 0.001).expect_err("short");
    assert!(e.contains("needs 64 bytes, the message has 16"), "{e}");
    assert!(
        copa_capture::pixels::image_to_rgb(&ImageMsg {
            encoding: "rgb8".into(),
            ..small
        })
        .is_err()
    );
}

#[test]
fn a_chunk_claiming_a_huge_size_is_refused_before_allocating() {
    // Found by the `mcap` fuzz target. The first record after the 8-byte magic and the header
    // record is a chunk in copa's files: opcode, length, start, end, then the uncompressed size.
    let mut bytes = std::fs::read(fixture("ros2_copa.mcap")).expect("fixture");
    let header_len = u64::from_le_bytes(bytes[9..17].try_into().expect("8 bytes")) as usize;
    let chunk = 8 + 9 + header_len;
    assert_eq!(bytes[chunk], 0x06, "a chunk record");
    bytes[chunk + 25..chunk + 33].copy_from_slice(&(1u64 << 50).to_le_bytes());
    let e = McapCapture::from_bytes(Path::new("big.mcap"), &bytes, None).expect_err("refused");
    assert!(
        e.to_string()
            .contains("claims 1125899906842624 uncompressed bytes"),
        "{e}"
    );
}
