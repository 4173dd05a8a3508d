//! The real PrimeSense frames of the developers' shared data (skipped when it is absent).

use std::path::PathBuf;

use copa_capture::folder::CaptureFolder;
use copa_geom::mask::Mask;
use copa_perception::grasp::{AntipodalSampler, GraspInput, GraspProposer, PandaHand, check_grasp};
use copa_perception::segment::{ObjectSegmenter, SceneInput};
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
