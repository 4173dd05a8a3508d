//! MCAP in and out: fixtures written by the Python `mcap` packages and by copa, round trips, plans,
//! annotated images, and bad input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use copa_capture::convert::{FIRST_STAMP_NS, folder_to_mcap, mcap_to_folder};
use copa_capture::folder::CameraFrame;
use copa_capture::folder::CaptureFolder;
use copa_capture::images::RgbImage;
use copa_capture::mcap_out::{
    FoxgloveWriteOptions, FoxgloveWriter, Ros2CaptureWriter, Ros2WriteOptions,
};
use copa_capture::messages::{CompressedImageMsg, ImageMsg, TransformMsg};
use copa_capture::observation::{CameraTopics, FrameSelect, Registration, TfError, TfTree};
use copa_capture::plan::{Plan, plan_json_schema};
use copa_capture::{CaptureError, McapCapture, ObservationOptions, cdr};
use copa_geom::camera::PinholeCamera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

mod common;

use common::{fixture, pose_gap, same_depth};

fn tmp(name: &str) -> PathBuf {
    common::tmp("mcap-tests", name)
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
    assert!(pose_gap(&back.world_from_camera, &frame.world_from_camera) < 1e-12);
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

/// One message for [`raw_mcap`]: topic, schema, message encoding, data.
type Raw = (&'static str, &'static str, &'static str, Vec<u8>);

/// Writes an MCAP of raw messages, one channel each, logged 1 ns apart from 1000 ns.
fn raw_mcap(name: &str, messages: &[Raw]) -> PathBuf {
    raw_mcap_with_silent(name, messages, &[])
}

/// [`raw_mcap`], plus channels `(topic, schema)` that carry no message.
fn raw_mcap_with_silent(name: &str, messages: &[Raw], silent: &[(&str, &str)]) -> PathBuf {
    let path = tmp(name);
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(&path).expect("file"),
    ))
    .expect("writer");
    for (topic, schema) in silent {
        let s = w.add_schema(schema, "ros2msg", b"").expect("schema");
        w.add_channel(s, topic, "cdr", &BTreeMap::new())
            .expect("channel");
    }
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

const COLOR: &str = "/c/color/image_raw";

/// A CDR image of constant bytes, stamped 1000 ns, in optical frame `f`.
fn image(w: u32, h: u32, enc: &str, bpp: u32) -> Vec<u8> {
    cdr::encode_image(&ImageMsg {
        stamp_ns: 1000,
        frame_id: "f".into(),
        width: w,
        height: h,
        encoding: enc.into(),
        is_bigendian: false,
        step: w * bpp,
        data: vec![1; (w * h * bpp) as usize],
    })
}

/// A colour image on `/c/color/image_raw`.
fn color(w: u32, h: u32, enc: &str, bpp: u32) -> Raw {
    (COLOR, "sensor_msgs/msg/Image", "cdr", image(w, h, enc, bpp))
}

/// A 16-bit depth image registered to the colour camera.
fn aligned_depth(w: u32, h: u32) -> Raw {
    (
        "/c/aligned_depth_to_color/image_raw",
        "sensor_msgs/msg/Image",
        "cdr",
        image(w, h, "16UC1", 2),
    )
}

/// The colour camera's calibration.
fn color_info(w: u32, h: u32) -> Raw {
    (
        "/c/color/camera_info",
        "sensor_msgs/msg/CameraInfo",
        "cdr",
        cdr::encode_camera_info(&copa_capture::mcap_out::camera_info_msg(
            1000,
            "f",
            &PinholeCamera::new(w, h, 5.0, 5.0, 2.0, 2.0).expect("camera"),
        )),
    )
}

/// `/tf` with `parent -> f` at `stamp_ns`, translated by `x` along x.
fn tf(parent: &str, stamp_ns: u64, x: f64) -> Raw {
    (
        "/tf",
        "tf2_msgs/msg/TFMessage",
        "cdr",
        cdr::encode_tf_message(&[TransformMsg::from_isometry(
            stamp_ns,
            parent,
            "f",
            &Isometry3::translation(x, 0.0, 0.0),
        )]),
    )
}

/// The error of reading a file, or of building its observation.
fn err_of(path: &Path, options: &ObservationOptions) -> String {
    match McapCapture::read(path) {
        Err(e) => e.to_string(),
        Ok(c) => c.observation(options).expect_err("should fail").to_string(),
    }
}

fn assert_has(text: &str, needles: &[&str]) {
    for n in needles {
        assert!(text.contains(n), "{n:?} missing in: {text}");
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
    assert_has(
        &McapCapture::read(&junk).expect_err("junk").to_string(),
        &["no MCAP magic"],
    );
    // Corrupt bytes in the middle: an error or a capture, never a panic.
    for i in (8..good.len() - 8).step_by(97) {
        let mut b = good.clone();
        b[i] ^= 0x5a;
        let _ = McapCapture::from_bytes(Path::new("x.mcap"), &b, None)
            .map(|c| c.observation(&ObservationOptions::default()));
    }

    let o = ObservationOptions::default();
    let webp = CompressedImageMsg {
        stamp_ns: 1000,
        frame_id: "f".into(),
        format: "webp".into(),
        data: b"RIFF....WEBP".to_vec(),
    };
    let fisheye = {
        let mut m = copa_capture::mcap_out::camera_info_msg(
            1000,
            "f",
            &PinholeCamera::new(4, 4, 5.0, 5.0, 2.0, 2.0).expect("camera"),
        );
        m.distortion_model = "equidistant".into();
        m.d = vec![0.1, 0.01, 0.0, 0.0];
        cdr::encode_camera_info(&m)
    };
    let cases: [(&str, Vec<Raw>, &[&str]); 9] = [
        ("empty", vec![], &["no colour image topic", "no messages"]),
        (
            "an image topic with only other messages",
            vec![("/c/color/image_raw", "std_msgs/msg/String", "cdr", vec![])],
            &[
                "no colour image topic",
                "/c/color/image_raw (std_msgs/msg/String, 1 messages)",
            ],
        ),
        (
            "unknown encoding",
            vec![(COLOR, "sensor_msgs/msg/Image", "json", vec![])],
            &["message encoding `json`", "expected cdr"],
        ),
        (
            "truncated message",
            vec![(
                COLOR,
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "rgb8", 3)[..30].to_vec(),
            )],
            &[COLOR, "truncated"],
        ),
        (
            "no camera info",
            vec![color(4, 4, "rgb8", 3), aligned_depth(4, 4)],
            &["no usable camera info", "/c/color/camera_info"],
        ),
        (
            "colour/depth sizes",
            vec![
                color(4, 4, "rgb8", 3),
                color_info(4, 4),
                aligned_depth(6, 4),
            ],
            &["is 4x4, but registered depth", "6x4"],
        ),
        (
            "pixel format",
            vec![color(4, 4, "yuv422", 2)],
            &["yuv422", "rgb8"],
        ),
        (
            "compression format",
            vec![(
                "/c/color/image_raw/compressed",
                "sensor_msgs/msg/CompressedImage",
                "cdr",
                cdr::encode_compressed_image(&webp),
            )],
            &["cannot decode `webp` image", "copa reads JPEG and PNG"],
        ),
        (
            "distortion model",
            vec![
                color(4, 4, "rgb8", 3),
                (
                    "/c/color/camera_info",
                    "sensor_msgs/msg/CameraInfo",
                    "cdr",
                    fisheye,
                ),
                aligned_depth(4, 4),
            ],
            &["distortion model `equidistant`", "copa reads plumb_bob"],
        ),
    ];
    for (i, (what, messages, needles)) in cases.into_iter().enumerate() {
        let e = err_of(&raw_mcap(&format!("bad{i}.mcap"), &messages), &o);
        for n in needles {
            assert!(e.contains(n), "{what}: {n:?} missing in: {e}");
        }
    }
    let camera = || {
        vec![
            color(4, 4, "rgb8", 3),
            color_info(4, 4),
            aligned_depth(4, 4),
        ]
    };
    let no_tf = raw_mcap("notf.mcap", &camera());
    let in_base = ObservationOptions {
        world_frame: Some("panda_link0".into()),
        ..Default::default()
    };
    assert_has(
        &err_of(&no_tf, &in_base),
        &["no transform from `f` to `panda_link0`", "no TF messages"],
    );
    // Without a world frame named, and no TF at all: what was looked for is listed.
    assert_has(
        &err_of(&no_tf, &o),
        &[
            "no transform from `f` to `a world frame (panda_link0, base_link",
            "no TF messages",
        ],
    );
    // TF that never reaches the world frame named.
    let elsewhere = raw_mcap(
        "elsewhere.mcap",
        &[camera(), vec![tf("map", 1000, 0.0)]].concat(),
    );
    assert_has(
        &err_of(&elsewhere, &in_base),
        &["no transform from `f` to `panda_link0`", "map -> f"],
    );
    // A dynamic TF edge sampled 2 s after the image only.
    let late = raw_mcap(
        "late.mcap",
        &[camera(), vec![tf("world", 2_000_001_000, 0.0)]].concat(),
    );
    assert_has(
        &err_of(&late, &o),
        &[
            "no transform from `f` to `world` at 1000 ns",
            "the edge `world` -> `f` is sampled from 2000001000 to 2000001000 ns, 2.000 s away",
            "tolerance of 0.1 s",
        ],
    );
    assert_has(
        &err_of(
            &no_tf,
            &ObservationOptions {
                cameras: vec![CameraTopics {
                    color: "/nope".into(),
                    ..Default::default()
                }],
                ..Default::default()
            },
        ),
        &[
            "`/nope` is absent",
            "/c/color/image_raw (sensor_msgs/msg/Image, 1 messages)",
        ],
    );
    // Channels without messages: listed with a count of 0, and named as what is missing.
    let silent = raw_mcap_with_silent(
        "silent.mcap",
        &[],
        &[
            (COLOR, "sensor_msgs/msg/Image"),
            ("/c/color/camera_info", "sensor_msgs/msg/CameraInfo"),
        ],
    );
    let capture = McapCapture::read(&silent).expect("reads");
    assert_eq!(capture.topics().len(), 2);
    assert_eq!(capture.time_span(), None);
    assert_has(
        &err_of(&silent, &o),
        &[
            "no colour image topic",
            "/c/color/image_raw (sensor_msgs/msg/Image, 0 messages)",
        ],
    );
    let named = ObservationOptions {
        cameras: vec![CameraTopics {
            color: COLOR.into(),
            ..Default::default()
        }],
        ..Default::default()
    };
    assert_has(
        &err_of(&silent, &named),
        &["`/c/color/image_raw` is absent or has no image messages"],
    );
    // An empty depth topic: found, but nothing near the colour frame.
    let empty_depth = raw_mcap(
        "empty_depth.mcap",
        &[
            color(4, 4, "rgb8", 3),
            color_info(4, 4),
            (
                "/c/aligned_depth_to_color/image_raw",
                "sensor_msgs/msg/Image",
                "cdr",
                image(4, 4, "16UC1", 2),
            ),
        ],
    );
    let e = err_of(
        &empty_depth,
        &ObservationOptions {
            cameras: vec![CameraTopics {
                color: COLOR.into(),
                depth: Some("/c/depth/none".into()),
                ..Default::default()
            }],
            ..Default::default()
        },
    );
    assert_has(
        &e,
        &[
            "topic `/c/depth/none`: no message within 0.05 s",
            "inf s away",
        ],
    );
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

fn tree(samples: &[(u64, Isometry3<f64>)]) -> TfTree {
    let mut tree = TfTree::default();
    // world -> base is static; base -> cam moves.
    tree.insert(
        TransformMsg::from_isometry(0, "world", "base", &Isometry3::translation(0.0, 0.0, 1.0)),
        true,
    );
    for (t, pose) in samples {
        tree.insert(TransformMsg::from_isometry(*t, "base", "cam", pose), false);
    }
    tree.finish();
    tree
}

#[test]
fn tf_lookups_interpolate_between_samples_and_clamp_within_the_tolerance() {
    let s = 1_000_000_000u64;
    let a = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), UnitQuaternion::identity());
    let b = Isometry3::from_parts(
        Translation3::new(1.0, 2.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
    );
    // Samples out of order: finish() sorts them.
    let tf = tree(&[(3 * s, b), (2 * s, a)]);
    let at = |t: u64| tf.lookup("world", "cam", t, 0.1);
    // A quarter of the way: translation linear, rotation a quarter of 90 degrees about z.
    let q = at(2 * s + s / 4).expect("inside the span");
    assert!((q.translation.vector - Vector3::new(0.25, 0.5, 1.0)).norm() < 1e-12);
    let angle = q.rotation.angle_to(&UnitQuaternion::identity());
    assert!(
        (angle - std::f64::consts::FRAC_PI_8).abs() < 1e-12,
        "{angle}"
    );
    assert!((q.rotation.axis().expect("axis").into_inner() - Vector3::z()).norm() < 1e-12);
    // On the samples exactly.
    assert!(
        pose_gap(
            &at(3 * s).expect("last"),
            &(Isometry3::translation(0.0, 0.0, 1.0) * b)
        ) < 1e-12
    );
    // Within 0.1 s outside the span: the nearest sample.
    let early = at(2 * s - 50_000_000).expect("50 ms early");
    assert!(pose_gap(&early, &Isometry3::translation(0.0, 0.0, 1.0)) < 1e-12);
    let late = at(3 * s + 100_000_000).expect("100 ms late");
    assert!(pose_gap(&late, &(Isometry3::translation(0.0, 0.0, 1.0) * b)) < 1e-12);
    // Farther: an error naming the edge, its span and the gap.
    match at(3 * s + 500_000_000) {
        Err(TfError::OutOfRange(gap)) => {
            assert_eq!((gap.parent.as_str(), gap.child.as_str()), ("base", "cam"));
            assert_eq!((gap.first_ns, gap.last_ns), (2 * s, 3 * s));
            assert!((gap.gap_s - 0.5).abs() < 1e-9, "{}", gap.gap_s);
            assert_eq!(gap.tolerance_s, 0.1);
        }
        other => panic!("expected OutOfRange, got {other:?}"),
    }
    // The static edge alone holds at any time; the inverse direction works too.
    let base = tf.lookup("base", "world", 99 * s, 0.0).expect("static");
    assert!(pose_gap(&base, &Isometry3::translation(0.0, 0.0, -1.0)) < 1e-12);
    assert_eq!(
        tf.lookup("world", "moon", 0, 1.0),
        Err(TfError::NotConnected)
    );
    // Slerp takes the short way even when the stored quaternions have opposite signs.
    let flipped = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::new_unchecked(
            -UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2).into_inner(),
        ),
    );
    let tf = tree(&[(0, a), (s, flipped)]);
    let mid = tf.lookup("base", "cam", s / 2, 0.0).expect("mid");
    assert!(
        (mid.rotation.angle() - 0.1).abs() < 1e-12,
        "{}",
        mid.rotation.angle()
    );
}

/// Three frames of one camera that moves along y and turns about z.
fn moving_frames() -> Vec<CameraFrame> {
    (0..3)
        .map(|i| {
            let mut f = synthetic(12, 9);
            f.name = i.to_string();
            f.rgb
                .data
                .iter_mut()
                .for_each(|b| *b = b.wrapping_add(40 * i as u8));
            f.world_from_camera = Isometry3::from_parts(
                Translation3::new(0.3, -0.1 + 0.05 * i as f64, 0.9),
                UnitQuaternion::from_euler_angles(3.0, 0.1, -0.4 + 0.2 * i as f64),
            );
            f
        })
        .collect()
}

#[test]
fn a_moving_camera_keeps_every_pose_from_mcap_to_folder_and_back() {
    let frames = moving_frames();
    let first = tmp("moving.mcap");
    let mut w = Ros2CaptureWriter::create(&first, Ros2WriteOptions::default()).expect("create");
    for (i, f) in frames.iter().enumerate() {
        w.write_frame("camera", FIRST_STAMP_NS + i as u64 * 100_000_000, f)
            .expect("write");
    }
    w.finish().expect("finish");
    let dir = tmp("moving-folder");
    std::fs::remove_dir_all(&dir).ok();
    let capture = McapCapture::read(&first).expect("read");
    let written =
        mcap_to_folder(&capture, &dir, &ObservationOptions::default(), None).expect("to folder");
    assert_eq!(written, vec![(dir.clone(), 3)]);
    // camera.json lists each frame with its own pose.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("camera.json")).expect("json"))
            .expect("parses");
    assert_eq!(json["frames"][2]["name"], "2");
    assert!(json["frames"][2]["world_from_camera"]["rotation_xyzw"].is_array());
    let folder = CaptureFolder::open(&dir).expect("opens");
    assert_eq!(folder.frames(), ["0", "1", "2"]);
    for (i, f) in frames.iter().enumerate() {
        let name = i.to_string();
        assert!(
            pose_gap(folder.frame_pose(&name), &f.world_from_camera) < 1e-12,
            "frame {i}"
        );
        let loaded = folder.load(&name).expect("load");
        assert_eq!(loaded.rgb, f.rgb);
        assert!(pose_gap(&loaded.world_from_camera, &f.world_from_camera) < 1e-12);
    }
    // And back to an MCAP: each frame's TF carries its own pose.
    let second = tmp("moving-again.mcap");
    assert_eq!(
        folder_to_mcap(&folder, &second, Ros2WriteOptions::default(), None).expect("to mcap"),
        3
    );
    let again = McapCapture::read(&second).expect("read");
    for (i, f) in frames.iter().enumerate() {
        let obs = again
            .observation(&ObservationOptions {
                frame: FrameSelect::Index(i),
                ..Default::default()
            })
            .expect("observation");
        let cam = &obs.cameras[0].frame;
        assert_eq!(cam.rgb, f.rgb, "frame {i}");
        assert!(same_depth(&cam.depth, &mcap_depth(&dir, i)), "frame {i}");
        assert!(
            pose_gap(&cam.world_from_camera, &f.world_from_camera) < 1e-12,
            "frame {i}"
        );
    }
    // A folder whose frames share one pose still writes the single-pose form.
    let still = tmp("still.mcap");
    let mut w = Ros2CaptureWriter::create(&still, Ros2WriteOptions::default()).expect("create");
    for i in 0..2u64 {
        w.write_frame("camera", FIRST_STAMP_NS + i, &frames[0])
            .expect("write");
    }
    w.finish().expect("finish");
    let still_dir = tmp("still-folder");
    std::fs::remove_dir_all(&still_dir).ok();
    mcap_to_folder(
        &McapCapture::read(&still).expect("read"),
        &still_dir,
        &ObservationOptions::default(),
        None,
    )
    .expect("to folder");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(still_dir.join("camera.json")).expect("json"),
    )
    .expect("parses");
    assert_eq!(json["frames"], serde_json::json!(["0", "1"]));
}

/// The depth a converted folder holds for a frame.
fn mcap_depth(dir: &Path, i: usize) -> Vec<f32> {
    copa_capture::images::read_depth(&dir.join(format!("depth_{i}.npy")), 0.001)
        .expect("depth")
        .2
}

#[test]
fn open_takes_a_folder_or_an_mcap_file() {
    let options = ObservationOptions::default();
    let from_folder = copa_capture::open(&fixture("tabletop"), &options).expect("folder");
    assert_eq!(from_folder.cameras.len(), 1);
    assert_eq!(from_folder.world_frame, "world");
    assert_eq!(from_folder.cameras[0].topics.name, "tabletop");
    let direct = CaptureFolder::open(&fixture("tabletop")).expect("folder");
    let frame = direct.load(&direct.frames()[0]).expect("frame");
    assert_eq!(from_folder.cameras[0].frame.rgb, frame.rgb);
    assert!(same_depth(
        &from_folder.cameras[0].frame.depth,
        &frame.depth
    ));
    let via_json =
        copa_capture::open(&fixture("tabletop/camera.json"), &options).expect("camera.json");
    assert_eq!(via_json.cameras[0].frame.rgb, frame.rgb);
    // An MCAP file goes through the MCAP reader with the same options.
    let from_mcap = copa_capture::open(
        &fixture("ros2_copa.mcap"),
        &ObservationOptions {
            frame: FrameSelect::Last,
            ..Default::default()
        },
    )
    .expect("mcap");
    assert_eq!(&from_mcap.cameras[0].frame.rgb.data[3..6], &[16, 0, 199]);
    // Folder frames by index; no times.
    let e = copa_capture::open(
        &fixture("tabletop"),
        &ObservationOptions {
            frame: FrameSelect::Index(5),
            ..Default::default()
        },
    )
    .expect_err("no frame 5");
    assert_has(
        &e.to_string(),
        &["no frame `number 5 (counting from 0)`", "frames: 0"],
    );
    let e = copa_capture::open(
        &fixture("tabletop"),
        &ObservationOptions {
            frame: FrameSelect::NearestNs(7),
            ..Default::default()
        },
    )
    .expect_err("no times");
    assert_has(&e.to_string(), &["has no times"]);
    let e = copa_capture::open(&fixture("nothing-here.mcap"), &options).expect_err("absent");
    assert!(matches!(e, CaptureError::Io { .. }), "{e}");
}
