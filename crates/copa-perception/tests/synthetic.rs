//! Segmentation, Set-of-Mark, grasps and imports on synthetic scenes with known geometry.

use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::mask::Mask;
use copa_geom::synthetic::{Object, Rendering, Scene, Shape, look_at, render};
use copa_perception::arm::{ArmModel, arm_mask, drop_arm_segments};
use copa_perception::grasp::{
    AntipodalSampler, FilterSettings, Grasp, GraspInput, GraspProposer, OtherView, PandaHand,
    check_grasp, decode_graspnet_npy, filter_by_mask,
};
use copa_perception::import::{
    counts_to_mask, decode_coco_rle, decode_label_image, decode_rle_string, encode_rle_string,
    mask_to_counts,
};
use copa_perception::segment::{
    ObjectSegmenter, PartSegmenter, PartSettings, SceneInput, Segment, Segmenter,
};
use copa_perception::som::{Crop, SomSettings, draw_marks, number_segments};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

const HANDLE: u32 = 4;
const HEAD: u32 = 5;

struct Fixture {
    camera: PinholeCamera,
    pose: Isometry3<f64>,
    r: Rendering,
    cloud: OrganizedCloud,
    rgb: image::RgbImage,
}

impl Fixture {
    /// Grasp proposal on `target`'s pixels, the table's normal up.
    fn grasp_input<'a>(&'a self, target: &'a Mask) -> GraspInput<'a> {
        GraspInput {
            cloud: &self.cloud,
            camera: &self.camera,
            world_from_camera: self.pose,
            target,
            up: Vector3::z(),
            others: &[],
        }
    }

    fn input(&self) -> SceneInput<'_> {
        SceneInput {
            rgb: &self.rgb,
            cloud: &self.cloud,
            viewpoint: Point3::from(self.pose.translation.vector),
            region: None,
        }
    }
}

fn table() -> Object {
    Object {
        shape: Shape::Plane {
            point: Point3::origin(),
            normal: Unit::new_normalize(Vector3::z()),
        },
        label: 1,
        colour: [110, 190, 60],
    }
}

fn cuboid(label: u32, c: [f64; 3], half: [f64; 3], yaw: f64, colour: [u8; 3]) -> Object {
    Object {
        shape: Shape::Cuboid {
            pose: Isometry3::new(Vector3::new(c[0], c[1], c[2]), Vector3::z() * yaw),
            half_extents: Vector3::new(half[0], half[1], half[2]),
        },
        label,
        colour,
    }
}

/// A box, an upright can, a ball and a hammer (round handle along x, taller box head).
fn scene() -> Scene {
    let handle_pose = Isometry3::from_parts(
        Translation3::new(0.0, -0.08, 0.012),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
    );
    Scene {
        objects: vec![
            table(),
            cuboid(
                2,
                [-0.13, 0.06, 0.03],
                [0.03, 0.025, 0.03],
                0.3,
                [210, 40, 40],
            ),
            Object {
                shape: Shape::Cylinder {
                    pose: Isometry3::translation(0.11, 0.08, 0.04),
                    radius: 0.025,
                    half_length: 0.04,
                },
                label: 3,
                colour: [40, 60, 210],
            },
            Object {
                shape: Shape::Cylinder {
                    pose: handle_pose,
                    radius: 0.012,
                    half_length: 0.08,
                },
                label: HANDLE,
                colour: [150, 100, 50],
            },
            cuboid(
                HEAD,
                [0.09, -0.08, 0.025],
                [0.015, 0.045, 0.025],
                0.0,
                [150, 100, 50],
            ),
            Object {
                shape: Shape::Sphere {
                    centre: Point3::new(-0.12, -0.1, 0.03),
                    radius: 0.03,
                },
                label: 6,
                colour: [230, 200, 40],
            },
        ],
    }
}

fn fixture(scene: &Scene) -> Fixture {
    let camera = PinholeCamera::new(320, 240, 300.0, 300.0, 159.5, 119.5).expect("camera");
    let pose = look_at(
        &Point3::new(0.0, -0.3, 0.6),
        &Point3::new(0.0, 0.0, 0.0),
        &Vector3::z(),
    );
    let r = render(scene, &camera, &pose);
    let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).expect("cloud");
    let rgb = image::RgbImage::from_fn(320, 240, |u, v| image::Rgb(r.rgb[(v * 320 + u) as usize]));
    Fixture {
        camera,
        pose,
        r,
        cloud,
        rgb,
    }
}

fn iou(a: &Mask, b: &Mask) -> f64 {
    let i = a.and(b).count() as f64;
    let u = a.or(b).count() as f64;
    if u == 0.0 { 0.0 } else { i / u }
}

fn best(segments: &[Segment], truth: &Mask) -> (usize, f64) {
    segments
        .iter()
        .enumerate()
        .map(|(k, s)| (k, iou(&s.mask, truth)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("at least one segment")
}

#[test]
fn every_object_is_found() {
    let f = fixture(&scene());
    let seg = ObjectSegmenter::default()
        .segment_scene(&f.input())
        .expect("segmentation");
    let table = seg.table.expect("table");
    assert!(
        table.plane.normal.z > 0.99,
        "table normal {:?}",
        table.plane.normal
    );
    assert_eq!(
        seg.objects.len(),
        4,
        "objects: {:?}",
        seg.objects.iter().map(|s| s.pixels).collect::<Vec<_>>()
    );
    let hammer = f.r.mask(HANDLE).or(&f.r.mask(HEAD));
    let mut matched = Vec::new();
    for (name, truth) in [
        ("box", f.r.mask(2)),
        ("can", f.r.mask(3)),
        ("hammer", hammer),
        ("ball", f.r.mask(6)),
    ] {
        let (k, score) = best(&seg.objects, &truth);
        println!("{name}: object {k} IoU {score:.3}");
        assert!(score > 0.85, "{name}: IoU {score}");
        matched.push(k);
    }
    matched.sort_unstable();
    matched.dedup();
    assert_eq!(matched.len(), 4, "each object has its own segment");
    // Largest first.
    assert!(seg.objects.windows(2).all(|w| w[0].pixels >= w[1].pixels));
}

#[test]
fn touching_objects_of_different_colour_are_split() {
    let scene = Scene {
        objects: vec![
            table(),
            cuboid(
                2,
                [-0.03, 0.0, 0.03],
                [0.03, 0.04, 0.03],
                0.0,
                [220, 40, 40],
            ),
            cuboid(3, [0.03, 0.0, 0.03], [0.03, 0.04, 0.03], 0.0, [40, 60, 220]),
        ],
    };
    let f = fixture(&scene);
    let objects = ObjectSegmenter::default()
        .segment(&f.input())
        .expect("segments");
    assert_eq!(objects.len(), 2);
    for label in [2, 3] {
        let (_, score) = best(&objects, &f.r.mask(label));
        assert!(score > 0.85, "box {label}: IoU {score}");
    }
    // Without the colour split, depth alone cannot tell them apart.
    let plain = ObjectSegmenter::new(copa_perception::segment::ObjectSettings {
        colour_split: false,
        ..Default::default()
    })
    .expect("settings");
    assert_eq!(plain.segment(&f.input()).expect("segments").len(), 1);
}

#[test]
fn hammer_handle_and_head_are_separate_parts() {
    let f = fixture(&scene());
    let hammer = f.r.mask(HANDLE).or(&f.r.mask(HEAD));
    let input = SceneInput {
        region: Some(&hammer),
        ..f.input()
    };
    let parts = PartSegmenter::default().segment(&input).expect("parts");
    println!(
        "parts: {:?}",
        parts.iter().map(|p| p.pixels).collect::<Vec<_>>()
    );
    assert!(
        parts.len() >= 2 && parts.len() <= 3,
        "{} parts",
        parts.len()
    );
    let (kh, handle) = best(&parts, &f.r.mask(HANDLE));
    let (kd, head) = best(&parts, &f.r.mask(HEAD));
    println!("handle IoU {handle:.3}, head IoU {head:.3}");
    assert_ne!(kh, kd, "handle and head fell into one part");
    assert!(handle > 0.75 && head > 0.75, "handle {handle}, head {head}");
    // A single convex object stays whole.
    let ball = f.r.mask(6);
    let parts = PartSegmenter::default()
        .segment(&SceneInput {
            region: Some(&ball),
            ..f.input()
        })
        .expect("parts");
    assert_eq!(parts.len(), 1);
}

#[test]
fn antipodal_grasps_are_collision_free_and_close_on_the_object() {
    let f = fixture(&scene());
    let hand = PandaHand::default();
    let sampler = AntipodalSampler::default();
    for label in [2, 3, 6, HANDLE] {
        let target = if label == HANDLE {
            f.r.mask(HANDLE).or(&f.r.mask(HEAD))
        } else {
            f.r.mask(label)
        };
        let input = f.grasp_input(&target);
        let grasps = sampler.propose(&input).expect("grasps");
        assert!(!grasps.is_empty(), "no grasp on object {label}");
        assert!(grasps.windows(2).all(|w| w[0].score >= w[1].score));
        for g in grasps.iter().take(10) {
            let check = check_grasp(g, &hand, &input).expect("check");
            assert_eq!(check.collisions, 0, "object {label}: {check:?}");
            assert!(check.target_between >= 10, "object {label}: {check:?}");
            assert!(g.width <= 0.08 + 1e-12 && g.width > 0.0);
            // Hand frame is right-handed and orthonormal.
            let r = g.world_from_hand.rotation.to_rotation_matrix();
            assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
            // Approach points down into the table, not up.
            assert!(g.approach().z < -0.5, "approach {:?}", g.approach());
        }
    }
    // Same seed, same grasps.
    let target = f.r.mask(3);
    let input = f.grasp_input(&target);
    assert_eq!(
        sampler.propose(&input).expect("a"),
        sampler.propose(&input).expect("b")
    );
}

/// The grasps proposed on a bar of half extents `half` standing on the table at `yaw`, and the
/// bar's long axis.
fn grasps_on_a_bar(half: [f64; 3], yaw: f64) -> (Vec<Grasp>, Vector3<f64>) {
    let scene = Scene {
        objects: vec![
            table(),
            cuboid(2, [0.0, 0.0, half[2]], half, yaw, [200, 160, 40]),
        ],
    };
    let f = fixture(&scene);
    let target = f.r.mask(2);
    let grasps = AntipodalSampler::default()
        .propose(&f.grasp_input(&target))
        .expect("grasps");
    (grasps, Vector3::new(yaw.cos(), yaw.sin(), 0.0))
}

#[test]
fn grasps_miss_what_only_another_camera_sees() {
    // A bar on the table, and behind its left half (+y, x < 0) a wall the first camera is not
    // given: the second camera's rendering holds only the wall, as a second camera sees the
    // posts behind a drawer's handle that the first one cannot.
    let bar = cuboid(
        2,
        [0.0, 0.0, 0.025],
        [0.06, 0.011, 0.025],
        0.0,
        [200, 160, 40],
    );
    let first = fixture(&Scene {
        objects: vec![table(), bar],
    });
    let wall = cuboid(
        3,
        [-0.04, 0.026, 0.03],
        [0.04, 0.006, 0.03],
        0.0,
        [60, 60, 200],
    );
    let camera = PinholeCamera::new(320, 240, 300.0, 300.0, 159.5, 119.5).expect("camera");
    let pose = look_at(
        &Point3::new(0.0, 0.35, 0.55),
        &Point3::new(0.0, 0.0, 0.0),
        &Vector3::z(),
    );
    let r = render(
        &Scene {
            objects: vec![wall],
        },
        &camera,
        &pose,
    );
    let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).expect("cloud");
    let other = [OtherView {
        cloud: &cloud,
        camera: &camera,
        world_from_camera: pose,
    }];
    let target = first.r.mask(2);
    let alone = first.grasp_input(&target);
    let both = GraspInput {
        others: &other,
        ..alone
    };
    let hand = PandaHand::default();
    let hits = |grasps: &[Grasp]| {
        grasps
            .iter()
            .filter(|g| check_grasp(g, &hand, &both).expect("check").collisions > 0)
            .count()
    };
    let sampler = AntipodalSampler::default();
    let blind = sampler.propose(&alone).expect("grasps");
    let seeing = sampler.propose(&both).expect("grasps");
    // Without the second camera, fingers closing across the bar go into the wall.
    assert!(
        hits(&blind) > 0,
        "no proposal reaches the wall: the scene tests nothing"
    );
    assert_eq!(
        hits(&seeing),
        0,
        "a proposal's gripper is in the wall the second camera sees"
    );
    // The right half, free behind, keeps its grasps.
    assert!(
        seeing.iter().any(|g| g.centre().x > 0.01),
        "no grasp is left on the bar's free half"
    );
    // A second camera of another size than its cloud is an error that names it.
    let small = PinholeCamera::new(160, 120, 150.0, 150.0, 79.5, 59.5).expect("camera");
    let bad = [OtherView {
        cloud: &cloud,
        camera: &small,
        world_from_camera: pose,
    }];
    let err = sampler
        .propose(&GraspInput {
            others: &bad,
            ..alone
        })
        .expect_err("mismatched camera");
    assert!(err.to_string().contains("other camera 0"), "{err}");
}

#[test]
fn the_best_grasps_on_a_stick_close_square_across_it() {
    // A flat stick at several yaws: the fingers should close across it, not askew (the fingers
    // would turn it in the hand by the difference).
    for yaw in [0.2f64, 0.9, -0.6] {
        let (grasps, along) = grasps_on_a_bar([0.11, 0.008, 0.02], yaw);
        assert!(grasps.len() >= 3, "yaw {yaw}: {} grasps", grasps.len());
        for g in grasps.iter().take(3) {
            let askew = g.closing().dot(&along).abs().asin().to_degrees();
            assert!(
                askew < 12.0,
                "yaw {yaw}: a top grasp closes {askew:.1} degrees askew"
            );
        }
    }
}

#[test]
fn the_best_grasps_on_a_short_tab_hold_it_with_the_whole_pads() {
    // A tab 3.2 cm long, a little longer than a finger is wide (2 cm): fingers that hang off
    // its end hold it by a corner with part of their pads. The best grasps sit on it, their
    // pads at least 80% on it (at most 1 cm off its middle); without the coverage term the
    // third best hangs 1.2 to 1.6 cm off.
    for yaw in [0.0f64, 0.7] {
        let (grasps, along) = grasps_on_a_bar([0.016, 0.008, 0.03], yaw);
        assert!(!grasps.is_empty(), "yaw {yaw}: no grasp");
        for g in grasps.iter().take(3) {
            let off = g.centre().coords.dot(&along).abs();
            assert!(
                off <= 0.010,
                "yaw {yaw}: a grasp {:.1} mm from the tab's middle (score {:.3})",
                off * 1e3,
                g.score
            );
        }
    }
}

#[test]
fn an_object_wider_than_the_hand_gets_no_grasp() {
    let scene = Scene {
        objects: vec![
            table(),
            cuboid(2, [0.0, 0.0, 0.05], [0.09, 0.09, 0.05], 0.0, [200, 50, 50]),
        ],
    };
    let f = fixture(&scene);
    let target = f.r.mask(2);
    let grasps = AntipodalSampler::default()
        .propose(&f.grasp_input(&target))
        .expect("grasps");
    assert!(grasps.is_empty(), "{} grasps on an 18 cm box", grasps.len());
}

#[test]
fn set_of_mark_numbers_by_area_at_the_deepest_point() {
    let f = fixture(&scene());
    let objects = ObjectSegmenter::default()
        .segment(&f.input())
        .expect("segments");
    let marks = number_segments(&objects);
    assert_eq!(marks.len(), objects.len());
    assert!(marks.windows(2).all(|w| w[0].pixels >= w[1].pixels));
    assert_eq!(marks[0].number, 1);
    let img = draw_marks(&f.rgb, &marks, &SomSettings::default()).expect("drawn");
    for m in &marks {
        assert!(
            m.mask.get(m.anchor.0, m.anchor.1),
            "anchor outside its mask"
        );
        // White digit pixels sit in a box near the anchor.
        let (u, v) = (m.anchor.0 as i64, m.anchor.1 as i64);
        let white = (-8..=8)
            .flat_map(|dv| (-8..=8).map(move |du| (u + du, v + dv)))
            .filter(|&(x, y)| x >= 0 && y >= 0 && x < 320 && y < 240)
            .filter(|&(x, y)| img.get_pixel(x as u32, y as u32).0 == [255, 255, 255])
            .count();
        assert!(white > 5, "mark {} has no number", m.number);
        // The tint changed a pixel deep inside the mask but kept it close to the original.
        let deep = m.mask.erode(9);
        if let Some((du, dv)) = deep
            .pixels()
            .find(|&(a, b)| (a as i64 - u).abs() > 12 || (b as i64 - v).abs() > 12)
        {
            let (a, b) = (
                f.rgb.get_pixel(du as u32, dv as u32).0,
                img.get_pixel(du as u32, dv as u32).0,
            );
            assert_ne!(a, b);
            assert!(
                a.iter()
                    .zip(b)
                    .all(|(x, y)| (i32::from(*x) - i32::from(y)).abs() < 90)
            );
        }
    }
}

#[test]
fn crop_with_margin_maps_back() {
    let mut m = Mask::new(100, 80);
    for v in 20..40 {
        for u in 30..80 {
            m.set(u, v, true);
        }
    }
    let crop = Crop::around(&m, 0.1).expect("crop");
    assert_eq!(
        (crop.u0, crop.v0, crop.width, crop.height),
        (25, 18, 60, 24)
    );
    let inner = crop.mask(&m);
    assert_eq!(inner.count(), m.count());
    assert_eq!(crop.uncrop(&inner, 100, 80), m);
    let p = nalgebra::Point2::new(3.0, 4.0);
    assert_eq!(crop.from_full(crop.to_full(p)), p);
    // Clamped at the image border.
    let corner = Mask::from_fn(100, 80, |u, v| u < 10 && v < 10);
    let c = Crop::around(&corner, 0.5).expect("crop");
    assert_eq!((c.u0, c.v0, c.width, c.height), (0, 0, 15, 15));
}

#[test]
fn coco_rle_round_trips_and_decodes_known_counts() {
    // 3 rows x 2 columns; column-major pixels: (0,0) (0,1) (0,2) (1,0) (1,1) (1,2) as (u, v).
    let m = counts_to_mask(2, 3, &[1, 2, 3]).expect("mask");
    let set: Vec<(usize, usize)> = m.pixels().collect();
    assert_eq!(set, vec![(0, 1), (0, 2)]);
    for seed in 0..20u64 {
        let mask = Mask::from_fn(37, 23, |u, v| {
            ((u as u64 * 31 + v as u64 * 17 + seed * 7) % 11) < 4 || (u + v) % 9 == 0
        });
        let counts = mask_to_counts(&mask);
        let text = encode_rle_string(&counts);
        assert_eq!(decode_rle_string(&text).expect("decoded"), counts);
        let json = format!(
            r#"[{{"segmentation": {{"size": [23, 37], "counts": "{}"}}, "area": 1, "predicted_iou": 0.9}}]"#,
            text.replace('\\', "\\\\")
        );
        let segs = decode_coco_rle(std::path::Path::new("masks.json"), &json).expect("coco");
        assert_eq!(segs.len(), 1);
        assert_eq!(segs[0].mask, mask);
    }
    // A string written by the COCO tools for a 4x4 mask with a 2x2 square in the middle.
    let square = Mask::from_fn(4, 4, |u, v| (1..3).contains(&u) && (1..3).contains(&v));
    assert_eq!(mask_to_counts(&square), vec![5, 2, 2, 2, 5]);
    assert_eq!(encode_rle_string(&[5, 2, 2, 2, 5]), "52203");
    // Errors name the annotation.
    let bad = r#"{"annotations": [{"segmentation": {"size": [2, 2], "counts": [1, 9]}}]}"#;
    let e = decode_coco_rle(std::path::Path::new("bad.json"), bad).expect_err("too many pixels");
    assert!(e.to_string().contains("annotation 0"), "{e}");
    let poly = r#"[{"segmentation": [[0, 0, 1, 0, 1, 1]]}]"#;
    assert!(decode_coco_rle(std::path::Path::new("p.json"), poly).is_err());
}

#[test]
fn label_png_gives_one_segment_per_label() {
    let img = image::GrayImage::from_fn(8, 6, |u, _| {
        image::Luma([if u < 3 {
            0
        } else if u < 5 {
            7
        } else {
            9
        }])
    });
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .expect("png");
    let segs = decode_label_image(std::path::Path::new("labels.png"), &bytes).expect("labels");
    assert_eq!(segs.len(), 2);
    assert_eq!((segs[0].name.as_str(), segs[0].pixels), ("label_7", 12));
    assert_eq!((segs[1].name.as_str(), segs[1].pixels), ("label_9", 18));
    assert!(decode_label_image(std::path::Path::new("x.png"), b"not a png").is_err());
}

fn npy_bytes(rows: &[[f32; 17]]) -> Vec<u8> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, 17), }}",
        rows.len()
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for r in rows {
        for x in r {
            out.extend(x.to_le_bytes());
        }
    }
    out
}

#[test]
fn graspnet_import_converts_to_the_hand_frame() {
    // GraspNet: approach = camera z (x column), closing = camera x (y column).
    let r = [[0.0f32, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]];
    let mut row = [0.0f32; 17];
    row[0] = 0.7;
    row[1] = 0.05;
    row[2] = 0.02;
    row[3] = 0.03;
    for i in 0..3 {
        for j in 0..3 {
            row[4 + 3 * i + j] = r[i][j];
        }
    }
    row[13..16].copy_from_slice(&[0.1, 0.0, 0.5]);
    row[16] = 3.0;
    let world_from_camera = Isometry3::new(
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(std::f64::consts::PI, 0.0, 0.0),
    );
    let grasps = decode_graspnet_npy(
        std::path::Path::new("g.npy"),
        &npy_bytes(&[row]),
        &world_from_camera,
    )
    .expect("grasps");
    assert_eq!(grasps.len(), 1);
    let g = &grasps[0];
    assert_eq!(g.object_id, Some(3));
    assert!((g.score - 0.7).abs() < 1e-6 && (g.width - 0.05).abs() < 1e-6);
    let approach_camera = Vector3::z();
    let closing_camera = Vector3::x();
    assert!((g.approach() - world_from_camera.rotation * approach_camera).norm() < 1e-6);
    assert!((g.closing() - world_from_camera.rotation * closing_camera).norm() < 1e-6);
    // TCP = grasp point + depth along the approach.
    let tcp_camera = Point3::new(0.1, 0.0, 0.53);
    assert!((g.centre() - world_from_camera * tcp_camera).norm() < 1e-6);
    // Malformed input is an error, not a panic.
    let mut bad = row;
    bad[4] = 2.0;
    assert!(
        decode_graspnet_npy(
            std::path::Path::new("g.npy"),
            &npy_bytes(&[bad]),
            &world_from_camera
        )
        .is_err()
    );
    let bytes = npy_bytes(&[row]);
    assert!(
        decode_graspnet_npy(
            std::path::Path::new("g.npy"),
            &bytes[..bytes.len() - 4],
            &world_from_camera
        )
        .is_err()
    );
}

fn grasp_at(x: f64, y: f64, score: f64) -> Grasp {
    Grasp {
        world_from_hand: Isometry3::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(
                &Vector3::x_axis(),
                std::f64::consts::PI,
            )),
        ),
        width: 0.04,
        score,
        object_id: None,
    }
}

#[test]
fn filtering_dilates_until_five_survive() {
    let camera = PinholeCamera::new(100, 100, 100.0, 100.0, 49.5, 49.5).expect("camera");
    // Looking straight down from 1 m: 1 pixel = 1 cm at the table.
    let world_from_camera = look_at(
        &Point3::new(0.0, 0.0, 1.0),
        &Point3::origin(),
        &Vector3::y(),
    );
    let mask = Mask::from_fn(100, 100, |u, v| {
        (48..=51).contains(&u) && (48..=51).contains(&v)
    });
    let grasps: Vec<Grasp> = (0..8)
        .map(|k| {
            grasp_at(
                -0.005 + 0.01 * (k as f64 - 1.0) * if k % 2 == 0 { 1.0 } else { -1.0 },
                0.0,
                k as f64 / 10.0,
            )
        })
        .collect();
    let sel = filter_by_mask(
        &grasps,
        &mask,
        &camera,
        &world_from_camera,
        &FilterSettings::default(),
    );
    assert!(sel.kept.len() >= 5, "{sel:?}");
    assert!(sel.dilations >= 1, "{sel:?}");
    let best = sel.best.expect("best");
    assert!(
        sel.kept
            .iter()
            .all(|&k| grasps[k].score <= grasps[best].score)
    );
    // With enough grasps inside, no dilation happens.
    let inside: Vec<Grasp> = (0..6).map(|k| grasp_at(-0.005, 0.0, k as f64)).collect();
    let sel = filter_by_mask(
        &inside,
        &mask,
        &camera,
        &world_from_camera,
        &FilterSettings::default(),
    );
    assert_eq!((sel.kept.len(), sel.dilations, sel.best), (6, 0, Some(5)));
}

#[test]
fn arm_spheres_mask_their_pixels_and_drop_arm_segments() {
    let camera = PinholeCamera::new(100, 100, 100.0, 100.0, 49.5, 49.5).expect("camera");
    let world_from_camera = look_at(
        &Point3::new(0.0, 0.0, 1.0),
        &Point3::origin(),
        &Vector3::y(),
    );
    let arm = arm_mask(
        &[(Point3::new(0.0, 0.0, 0.5), 0.05)],
        &camera,
        &world_from_camera,
        None,
        0.01,
    );
    // Radius 0.05 at 0.5 m: about 10 pixels.
    assert!(arm.get(50, 50) && arm.get(58, 50) && !arm.get(62, 50) && !arm.get(50, 65));
    // Hidden behind a nearer surface: no arm pixels.
    let depth = vec![0.2f32; 10_000];
    assert!(
        arm_mask(
            &[(Point3::new(0.0, 0.0, 0.5), 0.05)],
            &camera,
            &world_from_camera,
            Some(&depth),
            0.01
        )
        .is_empty()
    );
    let on_arm = Segment::new(
        "arm",
        Mask::from_fn(100, 100, |u, v| {
            (45..55).contains(&u) && (45..55).contains(&v)
        }),
    );
    let off_arm = Segment::new("cup", Mask::from_fn(100, 100, |u, v| u < 10 && v < 10));
    let kept = drop_arm_segments(vec![on_arm, off_arm], &arm, 0.5);
    assert_eq!(kept.len(), 1);
    assert_eq!(kept[0].name, "cup");
}

fn cylinder(label: u32, pose: Isometry3<f64>, radius: f64, half_length: f64) -> Object {
    Object {
        shape: Shape::Cylinder {
            pose,
            radius,
            half_length,
        },
        label,
        colour: [60, 60, 70],
    }
}

/// A cylinder lying on the table along the world direction at `yaw`, its axis through `centre`.
fn lying(centre: [f64; 2], yaw: f64, radius: f64, half_length: f64, label: u32) -> Object {
    let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let pose = Isometry3::from_parts(
        Translation3::new(centre[0], centre[1], radius),
        UnitQuaternion::rotation_between(&Vector3::z(), &along).expect("a rotation"),
    );
    cylinder(label, pose, radius, half_length)
}

/// A flashlight-like object: a thin body (radius 14 mm) with a wider head (radius 24 mm) along
/// one axis, lying on the table; the head is labelled `HEAD`, the body `HANDLE`.
fn flashlight_scene(yaw: f64) -> Scene {
    let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let body_centre = Vector3::new(-0.02, 0.0, 0.0);
    let head_centre = body_centre + along * (0.075 + 0.025);
    Scene {
        objects: vec![
            table(),
            lying([body_centre.x, body_centre.y], yaw, 0.014, 0.075, HANDLE),
            lying([head_centre.x, head_centre.y], yaw, 0.024, 0.025, HEAD),
        ],
    }
}

fn two_parts_match(parts: &[Segment], f: &Fixture, what: &str) {
    println!(
        "{what}: parts {:?}",
        parts.iter().map(|p| p.pixels).collect::<Vec<_>>()
    );
    assert_eq!(parts.len(), 2, "{what}: {} parts", parts.len());
    let (kb, body) = best(parts, &f.r.mask(HANDLE));
    let (kh, head) = best(parts, &f.r.mask(HEAD));
    println!("{what}: body IoU {body:.3}, head IoU {head:.3}");
    assert_ne!(kb, kh, "{what}: body and head fell into one part");
    assert!(body > 0.8 && head > 0.8, "{what}: body {body}, head {head}");
}

#[test]
fn a_flashlight_splits_into_body_and_head_along_its_axis() {
    for yaw in [0.0, 0.6, 2.0] {
        let f = fixture(&flashlight_scene(yaw));
        let whole = f.r.mask(HANDLE).or(&f.r.mask(HEAD));
        let input = SceneInput {
            region: Some(&whole),
            ..f.input()
        };
        let parts = PartSegmenter::default().segment(&input).expect("parts");
        two_parts_match(&parts, &f, &format!("flashlight at yaw {yaw}"));
        // With every edge counted as convex, the cut along the axis alone separates them ...
        let settings = PartSettings {
            concavity_tolerance: 3.1,
            ..PartSettings::default()
        };
        let parts = PartSegmenter::new(settings)
            .expect("settings")
            .segment(&input)
            .expect("parts");
        two_parts_match(&parts, &f, &format!("axis cut only, yaw {yaw}"));
        // ... and without it they stay one part.
        let settings = PartSettings {
            axis_split: false,
            ..settings
        };
        let parts = PartSegmenter::new(settings)
            .expect("settings")
            .segment(&input)
            .expect("parts");
        assert_eq!(parts.len(), 1, "yaw {yaw}");
    }
    // A plain cylinder (a pen, a lying can) of one radius stays whole.
    let scene = Scene {
        objects: vec![table(), lying([0.0, 0.0], 0.4, 0.02, 0.08, 2)],
    };
    let f = fixture(&scene);
    let can = f.r.mask(2);
    let parts = PartSegmenter::default()
        .segment(&SceneInput {
            region: Some(&can),
            ..f.input()
        })
        .expect("parts");
    assert_eq!(
        parts.len(),
        1,
        "{:?}",
        parts.iter().map(|p| p.pixels).collect::<Vec<_>>()
    );
}

#[test]
fn hovering_clusters_and_clusters_reaching_the_border_are_not_objects() {
    let mut objects = scene().objects;
    // A gripper-like box hovering 8 cm above the table, wholly in view; a box beyond the image
    // border reaching into view; a small box resting on top of the red box.
    objects.push(cuboid(
        7,
        [0.0, 0.0, 0.11],
        [0.03, 0.02, 0.03],
        0.0,
        [180, 180, 180],
    ));
    objects.push(cuboid(
        8,
        [0.0, 0.32, 0.03],
        [0.04, 0.12, 0.03],
        0.0,
        [200, 120, 200],
    ));
    objects.push(cuboid(
        9,
        [-0.13, 0.06, 0.07],
        [0.012, 0.012, 0.01],
        0.3,
        [250, 250, 250],
    ));
    let f = fixture(&Scene { objects });
    assert!(f.r.mask(7).count() > 500 && f.r.mask(8).count() > 500);
    assert!(
        (0..320).any(|u| f.r.labels[u] == 8),
        "the far box reaches the image border"
    );
    let seg = ObjectSegmenter::default()
        .segment_scene(&f.input())
        .expect("segmentation");
    for label in [7, 8] {
        let truth = f.r.mask(label);
        assert!(
            seg.objects
                .iter()
                .all(|o| o.mask.and(&truth).count() * 5 < truth.count()),
            "label {label} was kept as an object"
        );
    }
    // Every object on the table is still found; the small box on the red box is kept (as its
    // own object or as part of the red box's).
    for label in [2, 3, 6, 9] {
        let truth = f.r.mask(label);
        let covered = seg
            .objects
            .iter()
            .map(|o| o.mask.and(&truth).count())
            .sum::<usize>();
        assert!(
            covered as f64 > 0.8 * truth.count() as f64,
            "label {label}: {covered} of {} pixels",
            truth.count()
        );
    }
    // Without the enclosure test the box at the border comes back.
    let plain = ObjectSegmenter::new(copa_perception::segment::ObjectSettings {
        min_enclosed_fraction: 0.0,
        ..Default::default()
    })
    .expect("settings")
    .segment(&f.input())
    .expect("segments");
    let far = f.r.mask(8);
    assert!(
        plain
            .iter()
            .any(|o| o.mask.and(&far).count() * 2 > far.count())
    );
}

fn panda_dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/robots/panda")
}

#[test]
fn the_pandas_rendered_spheres_are_masked_and_its_segment_dropped() {
    let dir = panda_dir();
    let arm = ArmModel::from_files(&dir.join("panda.urdf"), &dir.join("collision_spheres.json"))
        .expect("the shipped Panda");
    // Arm reaching forward and down (hand about 0.25 m above the table), fingers half open.
    let names: Vec<String> = (1..=7)
        .map(|k| format!("panda_joint{k}"))
        .chain(["panda_finger_joint1".to_string()])
        .collect();
    let q = [0.0, 0.5, 0.0, -2.0, 0.0, 2.5, 0.785, 0.02];
    let state = arm.joint_values(&names, &q).expect("joint state");
    assert!(state.missing.is_empty(), "{:?}", state.missing);
    let spheres = arm.spheres(&state.values).expect("spheres");
    assert_eq!(spheres.len(), arm.sphere_count());
    // The arm's spheres as a scene object each (label 10), beside a box (label 2) on the table.
    let mut objects = vec![
        table(),
        cuboid(
            2,
            [0.55, -0.35, 0.04],
            [0.05, 0.04, 0.04],
            0.2,
            [210, 40, 40],
        ),
    ];
    objects.extend(spheres.iter().map(|(c, r)| Object {
        shape: Shape::Sphere {
            centre: *c,
            radius: *r,
        },
        label: 10,
        colour: [230, 230, 230],
    }));
    let camera = PinholeCamera::new(320, 240, 380.0, 380.0, 159.5, 119.5).expect("camera");
    // From the side, so that the whole arm down to its base is in view.
    let pose = look_at(
        &Point3::new(0.4, -1.5, 1.2),
        &Point3::new(0.35, 0.0, 0.15),
        &Vector3::z(),
    );
    let r = render(&Scene { objects }, &camera, &pose);
    let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).expect("cloud");
    let rgb = image::RgbImage::from_fn(320, 240, |u, v| image::Rgb(r.rgb[(v * 320 + u) as usize]));
    let arm_truth = r.mask(10);
    assert!(arm_truth.count() > 2000, "the arm is in view");
    let input = SceneInput {
        rgb: &rgb,
        cloud: &cloud,
        viewpoint: Point3::from(pose.translation.vector),
        region: None,
    };
    let objects = ObjectSegmenter::default()
        .segment(&input)
        .expect("segments");
    // The arm stands on the table, so the segmenter alone keeps it as an object.
    assert!(
        objects
            .iter()
            .any(|o| o.mask.and(&arm_truth).count() * 2 > o.pixels),
        "no segment on the arm"
    );
    let mask = arm
        .mask(&state.values, &camera, &pose, Some(&r.depth), 0.01)
        .expect("arm mask");
    // The rendered spheres are the arm: the mask covers its pixels and little else.
    let hit = mask.and(&arm_truth).count() as f64;
    assert!(
        hit > 0.98 * arm_truth.count() as f64,
        "{hit} of {}",
        arm_truth.count()
    );
    assert!(mask.count() as f64 <= 1.02 * arm_truth.count() as f64 + 50.0);
    let kept = drop_arm_segments(objects, &mask, 0.5);
    let cube = r.mask(2);
    assert!(
        kept.iter()
            .all(|o| o.mask.and(&arm_truth).count() * 2 <= o.pixels),
        "an arm segment survived"
    );
    assert_eq!(
        kept.len(),
        1,
        "{:?}",
        kept.iter().map(|k| k.pixels).collect::<Vec<_>>()
    );
    assert!(iou(&kept[0].mask, &cube) > 0.85);
    // Mismatched joint states are errors, not panics.
    assert!(arm.joint_values(&names, &q[..3]).is_err());
    assert!(arm.spheres(&q[..3]).is_err());
    let partial = arm
        .joint_values(&names[..7], &q[..7])
        .expect("fingers missing");
    assert_eq!(partial.missing, vec!["panda_finger_joint1".to_string()]);
}

#[test]
fn an_object_held_by_the_robot_is_kept_when_the_robot_pixels_are_given() {
    let mut objects = scene().objects;
    // An "arm" reaching in from beyond the image's top edge down to a "hand" above the table,
    // and a small box hanging in the hand, 10 cm off the table.
    objects.push(cuboid(
        7,
        [0.0, 0.2, 0.2],
        [0.02, 0.22, 0.02],
        0.0,
        [180, 180, 180],
    ));
    objects.push(cuboid(
        8,
        [0.0, 0.0, 0.14],
        [0.015, 0.015, 0.04],
        0.0,
        [230, 120, 30],
    ));
    let f = fixture(&Scene { objects });
    let (arm, held) = (f.r.mask(7), f.r.mask(8));
    assert!(arm.count() > 300 && held.count() > 100, "both in view");
    let segmenter = ObjectSegmenter::default();
    let kept = |seg: &copa_perception::segment::ObjectSegmentation, m: &Mask| {
        seg.objects
            .iter()
            .any(|o| o.mask.and(m).count() * 2 > m.count())
    };
    let plain = segmenter.segment_scene(&f.input()).expect("segmentation");
    assert!(
        !kept(&plain, &held),
        "without the robot mask the held box is dropped"
    );
    let with = segmenter
        .segment_scene_held(&f.input(), &arm)
        .expect("segmentation");
    assert!(kept(&with, &held), "the held box is an object");
    assert!(
        with.objects.iter().all(|o| o.mask.and(&arm).count() == 0),
        "no object takes robot pixels"
    );
    for label in [2, 3, 6] {
        assert!(kept(&with, &f.r.mask(label)), "label {label} still found");
    }
    let wrong = Mask::new(10, 10);
    assert!(segmenter.segment_scene_held(&f.input(), &wrong).is_err());
}
