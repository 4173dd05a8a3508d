//! `perception`: segmentation, Set-of-Mark rendering and grasp proposal on the five real PrimeSense
//! frames of the shared data, against Open3D (`segment_plane` + `cluster_dbscan`, PyPI `open3d`) on
//! the same world-frame clouds with matching parameters (7.5 mm plane threshold, 1000 iterations,
//! the same height band above the table, DBSCAN eps = our cluster tolerance), in the same run.
//!
//! Times are wall-clock medians over `--rounds R` (default 7) per frame, then the median over
//! frames; `--verbose` prints each rejected top-10 grasp. Grasp quality: of each frame's ten best grasps, the fraction that are collision-free
//! against every point of the cloud and hold at least 10 points of the frame's ground-truth object
//! mask (`segmask_N.png`) between the fingers.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use copa_capture::folder::CaptureFolder;
use copa_geom::mask::Mask;
use copa_perception::grasp::{AntipodalSampler, GraspInput, GraspProposer, PandaHand, check_grasp};
use copa_perception::segment::{ObjectSegmenter, ObjectSettings, SceneInput};
use copa_perception::som::{SomSettings, draw_marks, number_segments};
use nalgebra::{Point3, Vector3};

use crate::common;

const PINS: &[&str] = &["numpy==2.2.6", "open3d==0.20.0"];

fn flag(args: &[String], name: &str, default: usize) -> Result<usize> {
    match args.iter().position(|a| a == name) {
        Some(i) => args
            .get(i + 1)
            .with_context(|| format!("{name} needs a value"))?
            .parse()
            .with_context(|| format!("{name} takes a whole number")),
        None => Ok(default),
    }
}

fn write_npy(path: &Path, points: &[Point3<f64>]) -> Result<()> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, 3), }}",
        points.len()
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.as_bytes());
    for p in points {
        for x in [p.x, p.y, p.z] {
            out.extend((x as f32).to_le_bytes());
        }
    }
    std::fs::write(path, out).with_context(|| format!("writing {}", path.display()))
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

pub fn run(args: &[String]) -> Result<()> {
    let rounds = flag(args, "--rounds", 7)?.max(1);
    let verbose = args.iter().any(|a| a == "--verbose");
    let shared =
        common::shared_dir().context("the shared data folder is missing (COPA_SHARED_DIR)")?;
    let dir = shared.join("data/captures/gqcnn-primesense-clutter");
    let capture = CaptureFolder::open(&dir)?;
    let settings = ObjectSettings::default();
    let segmenter = ObjectSegmenter::new(settings)?;
    let sampler = AntipodalSampler::default();
    let hand = PandaHand::default();
    let work = common::workspace_root().join("target/bench-perception");
    std::fs::create_dir_all(&work)?;

    let (mut seg_t, mut som_t, mut grasp_t) = (Vec::new(), Vec::new(), Vec::new());
    let (mut valid, mut ranked) = (0usize, 0usize);
    let frames: Vec<String> = capture.frames().to_vec();
    for (k, name) in frames.iter().enumerate() {
        let frame = capture.load(name)?;
        let cloud = frame.cloud()?;
        let rgb = copa_perception::to_rgb_image(&frame.rgb).context("colour image size")?;
        let truth = copa_capture::images::read_mask(&dir.join(format!("segmask_{name}.png")))?;
        write_npy(&work.join(format!("cloud_{k}.npy")), &cloud.valid_points())?;
        let input = SceneInput {
            rgb: &rgb,
            cloud: &cloud,
            viewpoint: Point3::from(frame.world_from_camera.translation.vector),
            region: None,
        };
        let (mut s1, mut s2, mut s3) = (Vec::new(), Vec::new(), Vec::new());
        let mut last = None;
        for _ in 0..rounds {
            let t = Instant::now();
            let scene = segmenter.segment_scene(&input)?;
            s1.push(ms(t));
            let t = Instant::now();
            let marks = number_segments(&scene.objects);
            let img = draw_marks(&rgb, &marks, &SomSettings::default())?;
            s2.push(ms(t));
            std::hint::black_box(img);
            let t = Instant::now();
            let mut target = Mask::new(cloud.width(), cloud.height());
            for o in &scene.objects {
                target = target.or(&o.mask);
            }
            let up = scene.table.map_or(Vector3::z(), |tb| {
                let n = tb.plane.normal.into_inner();
                if n.z < 0.0 { -n } else { n }
            });
            let grasps = sampler.propose(&GraspInput {
                cloud: &cloud,
                camera: &frame.camera,
                world_from_camera: frame.world_from_camera,
                target: &target,
                up,
                others: &[],
            })?;
            s3.push(ms(t));
            last = Some((scene, grasps, up));
        }
        let Some((scene, grasps, up)) = last else {
            continue;
        };
        let check_input = GraspInput {
            cloud: &cloud,
            camera: &frame.camera,
            world_from_camera: frame.world_from_camera,
            target: &truth,
            up,
            others: &[],
        };
        let mut frame_valid = 0;
        for g in grasps.iter().take(10) {
            let c = check_grasp(g, &hand, &check_input)?;
            ranked += 1;
            if c.collisions == 0 && c.target_between >= 10 {
                valid += 1;
                frame_valid += 1;
            } else if verbose {
                println!(
                    "  frame {name}: rejected top-10 grasp, {} points in the gripper, {} ground-truth object points between the fingers (centre {:.3?})",
                    c.collisions,
                    c.target_between,
                    g.centre().coords.as_slice()
                );
            }
        }
        let iou = {
            let mut union = Mask::new(cloud.width(), cloud.height());
            for o in scene
                .objects
                .iter()
                .filter(|o| o.mask.and(&truth).count() * 2 > o.pixels)
            {
                union = union.or(&o.mask);
            }
            union.and(&truth).count() as f64 / union.or(&truth).count().max(1) as f64
        };
        println!(
            "frame {name}: {} objects, IoU of the on-board objects vs segmask {iou:.3}; segment {:.1} ms, \
             set-of-mark {:.1} ms, grasps {:.1} ms ({} grasps, {frame_valid}/{} of the top 10 valid)",
            scene.objects.len(),
            common::median(&s1),
            common::median(&s2),
            common::median(&s3),
            grasps.len(),
            grasps.len().min(10)
        );
        seg_t.push(common::median(&s1));
        som_t.push(common::median(&s2));
        grasp_t.push(common::median(&s3));
    }
    let segment_ms = common::median(&seg_t);
    let som_ms = common::median(&som_t);
    let grasps_ms = common::median(&grasp_t);
    let top10 = valid as f64 / ranked.max(1) as f64;

    let peer = common::python_env(PINS).and_then(|python| {
        let script = common::workspace_root().join("crates/copa-bench/peers/open3d_segment.py");
        let work_s = work.display().to_string();
        let r = rounds.to_string();
        let thr = settings.ransac.threshold.to_string();
        let eps = settings.cluster_tolerance.to_string();
        let lo = settings.min_height.to_string();
        let hi = settings.max_height.to_string();
        let out = common::run_python(&python, &script, &[&work_s, &r, &thr, &eps, &lo, &hi])?;
        let line = out.lines().last().context("the peer printed nothing")?;
        let v: serde_json::Value = serde_json::from_str(line)?;
        let times: Vec<f64> = v["segment_ms"]
            .as_array()
            .context("peer times")?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        println!(
            "open3d {}: per-frame segment ms {times:.1?}, clusters {}",
            v["open3d"], v["clusters"]
        );
        Ok(common::median(&times))
    });
    let json = match peer {
        Ok(peer_ms) => serde_json::json!({
            "bench": "perception", "frames": frames.len(), "segment_ms": round(segment_ms),
            "peer": "open3d", "peer_segment_ms": round(peer_ms),
            "segment_speedup": round(peer_ms / segment_ms.max(1e-9)),
            "som_ms": round(som_ms), "grasps_ms": round(grasps_ms), "grasp_top10_valid": round(top10),
        }),
        Err(e) => {
            eprintln!("peer unavailable: {e:#}");
            serde_json::json!({
                "bench": "perception", "frames": frames.len(), "segment_ms": round(segment_ms),
                "peer": "unavailable", "peer_segment_ms": null, "segment_speedup": null,
                "som_ms": round(som_ms), "grasps_ms": round(grasps_ms), "grasp_top10_valid": round(top10),
            })
        }
    };
    println!("{json}");
    Ok(())
}

fn round(x: f64) -> f64 {
    (x * 1000.0).round() / 1000.0
}
