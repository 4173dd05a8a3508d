//! The real PrimeSense frames of the developers' shared data (skipped when it is absent).

use std::path::PathBuf;

use copa_capture::folder::CaptureFolder;
use copa_geom::mask::Mask;
use copa_perception::grasp::{AntipodalSampler, GraspInput, GraspProposer, PandaHand, check_grasp};
use copa_perception::segment::{ObjectSegmenter, PartSegmenter, SceneInput, Segmenter};
use nalgebra::{Point3, Vector3};

fn capture_dir(test: &str) -> Option<PathBuf> {
    let shared = std::env::var_os("COPA_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let dir = shared.join("data/captures/gqcnn-primesense-clutter");
    if dir.join("camera.json").is_file() {
        Some(dir)
    } else {
        println!("SKIP {test}: no shared data at {}", dir.display());
        None
    }
}

#[test]
fn objects_match_the_ground_truth_and_grasps_are_collision_free() {
    let Some(dir) = capture_dir("objects_match_the_ground_truth_and_grasps_are_collision_free")
    else {
        return;
    };
    let capture = CaptureFolder::open(&dir).expect("capture");
    let segmenter = ObjectSegmenter::default();
    for name in capture.frames().to_vec() {
        let frame = capture.load(&name).expect("frame");
        let cloud = frame.cloud().expect("cloud");
        let rgb = copa_perception::to_rgb_image(&frame.rgb).expect("rgb");
        let truth = copa_capture::images::read_mask(&dir.join(format!("segmask_{name}.png")))
            .expect("segmask");
        let scene = segmenter
            .segment_scene(&SceneInput {
                rgb: &rgb,
                cloud: &cloud,
                viewpoint: Point3::from(frame.world_from_camera.translation.vector),
                region: None,
            })
            .expect("segmentation");
        let table = scene.table.expect("table");
        assert!(table.inlier_fraction > 0.5, "frame {name}: table {table:?}");
        // Every object of the ground truth is covered by our segments that lie on the board.
        let mut ours = Mask::new(cloud.width(), cloud.height());
        for o in scene
            .objects
            .iter()
            .filter(|o| o.mask.and(&truth).count() * 2 > o.pixels)
        {
            ours = ours.or(&o.mask);
        }
        let iou = ours.and(&truth).count() as f64 / ours.or(&truth).count() as f64;
        println!(
            "frame {name}: {} objects, IoU vs segmask {iou:.3}",
            scene.objects.len()
        );
        assert!(iou > 0.7, "frame {name}: IoU {iou}");
        // The robot's grippers in view and the clutter beyond the board are not objects.
        for o in &scene.objects {
            assert!(
                o.mask.and(&truth).count() * 2 > o.pixels,
                "frame {name}: {} ({} pixels) lies off the board",
                o.name,
                o.pixels
            );
        }
        if name != "0" {
            continue;
        }
        // Frame 0: the flashlight's body passes through pixel (300, 150), the clamp through (378, 254).
        let hand = PandaHand::default();
        for (what, (u, v)) in [("flashlight", (300, 150)), ("clamp", (378, 254))] {
            let object = scene
                .objects
                .iter()
                .find(|o| o.mask.get(u, v))
                .unwrap_or_else(|| panic!("no object at the {what}"));
            let input = GraspInput {
                cloud: &cloud,
                camera: &frame.camera,
                world_from_camera: frame.world_from_camera,
                target: &object.mask,
                up: Vector3::z(),
                others: &[],
            };
            let grasps = AntipodalSampler::default().propose(&input).expect("grasps");
            assert!(!grasps.is_empty(), "no grasp on the {what}");
            for g in grasps.iter().take(5) {
                let check = check_grasp(g, &hand, &input).expect("check");
                println!(
                    "{what}: score {:.3} width {:.3} {check:?}",
                    g.score, g.width
                );
                assert_eq!(check.collisions, 0, "{what}: {check:?}");
                assert!(check.target_between >= 20, "{what}: {check:?}");
            }
        }
    }
}

#[test]
fn the_flashlights_body_and_head_are_separate_parts() {
    let Some(dir) = capture_dir("the_flashlights_body_and_head_are_separate_parts") else {
        return;
    };
    let capture = CaptureFolder::open(&dir).expect("capture");
    let frame = capture.load("0").expect("frame 0");
    let cloud = frame.cloud().expect("cloud");
    let rgb = copa_perception::to_rgb_image(&frame.rgb).expect("rgb");
    let input = SceneInput {
        rgb: &rgb,
        cloud: &cloud,
        viewpoint: Point3::from(frame.world_from_camera.translation.vector),
        region: None,
    };
    let scene = ObjectSegmenter::default()
        .segment_scene(&input)
        .expect("segmentation");
    // Frame 0: the flashlight's body passes through pixel (330, 135), its head through (252, 187).
    let (body, head) = ((330, 135), (252, 187));
    let flashlight = scene
        .objects
        .iter()
        .find(|o| o.mask.get(body.0, body.1))
        .expect("an object on the flashlight's body");
    assert!(
        flashlight.mask.get(head.0, head.1),
        "body and head are one object"
    );
    let parts = PartSegmenter::default()
        .segment(&SceneInput {
            region: Some(&flashlight.mask),
            ..input
        })
        .expect("parts");
    println!(
        "flashlight: {} pixels, parts {:?}",
        flashlight.pixels,
        parts.iter().map(|p| p.pixels).collect::<Vec<_>>()
    );
    let part_at = |(u, v): (usize, usize)| parts.iter().position(|p| p.mask.get(u, v));
    let (b, h) = (part_at(body), part_at(head));
    assert!(
        b.is_some() && h.is_some() && b != h,
        "body part {b:?}, head part {h:?}"
    );
    // Each of the two is a real piece of the flashlight, not a sliver.
    for k in [b, h].into_iter().flatten() {
        assert!(
            parts[k].pixels * 6 > flashlight.pixels,
            "part {k}: {} pixels",
            parts[k].pixels
        );
    }
}
