//! `copa perceive`: object- and part-level Set-of-Mark images and grasp candidates for a capture frame
//! (a capture folder or an MCAP recording), with the robot's arm masked out when its model is given.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use copa_capture::folder::CaptureFolder;
use copa_capture::observation::FrameSelect;
use copa_capture::{Observation, ObservationOptions};
use copa_geom::mask::Mask;
use copa_perception::arm::{ArmModel, drop_arm_segments};
use copa_perception::grasp::{
    AntipodalSampler, AntipodalSettings, Grasp, GraspInput, GraspProposer,
};
use copa_perception::segment::{
    ObjectSegmenter, ObjectSettings, PartSegmenter, SceneInput, Segmenter,
};
use copa_perception::som::{self, Crop, SomSettings, draw_marks, number_segments};
use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::exit::bad;

/// Flags of `copa perceive`.
#[derive(Debug, Args)]
pub struct PerceiveArgs {
    /// The capture: a folder (camera.json, color_N.png, depth_N.npy|png) or an MCAP recording.
    #[arg(long, value_name = "PATH")]
    capture: PathBuf,
    /// Which frame: a capture folder's frame name, or an index from 0 (an MCAP file's colour
    /// frames in time order); the first by default.
    #[arg(long, value_name = "FRAME")]
    frame: Option<String>,
    /// Which camera of a recording with several (its name, as `copa capture info` lists it); the
    /// first by default.
    #[arg(long, value_name = "NAME")]
    camera: Option<String>,
    /// The robot's URDF: its arm is masked out of the view (with --spheres) at the capture's
    /// joint state or at --joints, and segments that are mostly arm are dropped.
    #[arg(long, value_name = "URDF", requires = "spheres")]
    robot: Option<PathBuf>,
    /// The robot's collision spheres (`copa robot fit-collision` output).
    #[arg(long, value_name = "JSON", requires = "robot")]
    spheres: Option<PathBuf>,
    /// Joint positions for the arm mask, one per active joint of the URDF in file order
    /// (radians or metres), e.g. `--joints=0,-0.785,0,-2.356,0,1.571,0.785,0.04`; overrides the
    /// capture's joint state.
    #[arg(
        long,
        value_name = "Q",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    joints: Vec<f64>,
    /// Output folder for the images and JSON (created if missing).
    #[arg(long, value_name = "DIR", default_value = "perceive-out")]
    out: PathBuf,
    /// Seed of the RANSAC fit and the grasp sampler.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Do not split clusters by colour.
    #[arg(long)]
    no_colour_split: bool,
}

#[derive(Debug, Serialize)]
struct MarkReport {
    number: usize,
    name: String,
    pixels: usize,
    anchor: (usize, usize),
    parts: usize,
    part_image: String,
}

#[derive(Debug, Serialize)]
struct GraspReport {
    object: usize,
    score: f64,
    width: f64,
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
    approach: [f64; 3],
    closing: [f64; 3],
}

#[derive(Debug, Serialize)]
struct Timings {
    segment_ms: f64,
    som_ms: f64,
    parts_ms: f64,
    grasps_ms: f64,
}

fn write_png(img: &image::RgbImage, path: &Path) -> Result<()> {
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Which frame `--frame` names: a folder frame's name, else an index.
fn frame_select(args: &PerceiveArgs) -> Result<FrameSelect> {
    let Some(f) = &args.frame else {
        return Ok(FrameSelect::First);
    };
    if args.capture.is_dir() {
        let folder = CaptureFolder::open(&args.capture).map_err(bad)?;
        if let Some(i) = folder.frames().iter().position(|n| n == f) {
            return Ok(FrameSelect::Index(i));
        }
    }
    f.parse().map(FrameSelect::Index).map_err(|_| {
        bad(anyhow::anyhow!(
            "--frame {f:?}: not a frame of {} nor an index from 0",
            args.capture.display()
        ))
    })
}

/// The arm's pixels in the chosen camera, when a robot model was given.
fn arm_mask(
    args: &PerceiveArgs,
    observation: &Observation,
    frame: &copa_capture::folder::CameraFrame,
) -> Result<Option<Mask>> {
    let (Some(urdf), Some(spheres)) = (&args.robot, &args.spheres) else {
        return Ok(None);
    };
    let arm = ArmModel::from_files(urdf, spheres).map_err(bad)?;
    let values = if !args.joints.is_empty() {
        println!("arm: {} at --joints", arm.robot().name());
        args.joints.clone()
    } else if let Some(state) = &observation.joint_state {
        let matched = arm
            .joint_values(&state.name, &state.position)
            .map_err(bad)?;
        if matched.missing.is_empty() {
            println!("arm: {} at the capture's joint state", arm.robot().name());
        } else {
            println!(
                "arm: {} at the capture's joint state; not in it (so at 0 within limits): {}",
                arm.robot().name(),
                matched.missing.join(", ")
            );
        }
        matched.values
    } else {
        return Err(bad(anyhow::anyhow!(
            "{}: the capture holds no joint state for the arm mask; pass --joints",
            args.capture.display()
        )));
    };
    let mask = arm
        .mask(
            &values,
            &frame.camera,
            &frame.world_from_camera,
            Some(&frame.depth),
            0.02,
        )
        .map_err(bad)?;
    Ok(Some(mask))
}

pub fn run(args: &PerceiveArgs) -> Result<()> {
    let options = ObservationOptions {
        frame: frame_select(args)?,
        ..ObservationOptions::default()
    };
    let observation = copa_capture::open(&args.capture, &options).map_err(bad)?;
    let camera = match &args.camera {
        Some(name) => observation
            .cameras
            .iter()
            .find(|c| c.topics.name == *name)
            .ok_or_else(|| {
                bad(anyhow::anyhow!(
                    "{}: no camera {name:?}; it has {}",
                    args.capture.display(),
                    observation
                        .cameras
                        .iter()
                        .map(|c| c.topics.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })?,
        None => observation.cameras.first().ok_or_else(|| {
            bad(anyhow::anyhow!(
                "{}: the capture has no camera",
                args.capture.display()
            ))
        })?,
    };
    let frame = &camera.frame;
    let frame_name = match &args.frame {
        Some(f) => f.clone(),
        None => frame.name.clone(),
    };
    let cloud = frame.cloud().map_err(bad)?;
    let rgb = copa_perception::to_rgb_image(&frame.rgb).ok_or_else(|| {
        bad(anyhow::anyhow!(
            "colour image of frame {frame_name} has the wrong size"
        ))
    })?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let viewpoint = Point3::from(frame.world_from_camera.translation.vector);
    let input = SceneInput {
        rgb: &rgb,
        cloud: &cloud,
        viewpoint,
        region: None,
    };

    let t = Instant::now();
    let segmenter = ObjectSegmenter::new(ObjectSettings {
        colour_split: !args.no_colour_split,
        ransac: copa_geom::fit::RansacSettings {
            seed: args.seed,
            ..copa_geom::fit::RansacSettings::table()
        },
        ..ObjectSettings::default()
    })
    .map_err(bad)?;
    let mut scene = segmenter.segment_scene(&input).map_err(bad)?;
    let segment_ms = ms(t);
    if let Some(arm) = arm_mask(args, &observation, frame)? {
        let before = scene.objects.len();
        scene.objects = drop_arm_segments(std::mem::take(&mut scene.objects), &arm, 0.5);
        println!(
            "arm: {} pixels in view, {} of {before} segments dropped as mostly arm",
            arm.count(),
            before - scene.objects.len()
        );
        write_png(&arm_overlay(&rgb, &arm), &args.out.join("arm.png"))?;
    }

    let t = Instant::now();
    let marks = number_segments(&scene.objects);
    let objects_png = draw_marks(&rgb, &marks, &SomSettings::default())?;
    let som_ms = ms(t);
    write_png(&objects_png, &args.out.join("objects.png"))?;

    let t = Instant::now();
    let mut reports = Vec::new();
    let parts = PartSegmenter::default();
    for m in &marks {
        let region = SceneInput {
            region: Some(&m.mask),
            ..input
        };
        let found = parts.segment(&region).map_err(bad)?;
        let crop = Crop::around(&m.mask, 0.1).context("a mark with an empty mask")?;
        let part_marks: Vec<som::Mark> = number_segments(
            &found
                .iter()
                .map(|p| copa_perception::segment::Segment::new(p.name.clone(), crop.mask(&p.mask)))
                .collect::<Vec<_>>(),
        );
        let cropped = crop.image(&rgb);
        let img = draw_marks(&cropped, &part_marks, &SomSettings::default())?;
        let name = format!("parts_{}.png", m.number);
        write_png(&img, &args.out.join(&name))?;
        reports.push(MarkReport {
            number: m.number,
            name: m.name.clone(),
            pixels: m.pixels,
            anchor: m.anchor,
            parts: part_marks.len(),
            part_image: name,
        });
    }
    let parts_ms = ms(t);

    let t = Instant::now();
    let up = scene
        .table
        .map(|tb| {
            let n = tb.plane.normal.into_inner();
            if n.z < 0.0 { -n } else { n }
        })
        .unwrap_or_else(Vector3::z);
    let sampler = AntipodalSampler::new(AntipodalSettings {
        seed: args.seed,
        ..AntipodalSettings::default()
    })
    .map_err(bad)?;
    let mut grasps: Vec<(usize, Grasp)> = Vec::new();
    for m in &marks {
        let found = sampler
            .propose(&GraspInput {
                cloud: &cloud,
                camera: &frame.camera,
                world_from_camera: frame.world_from_camera,
                target: &m.mask,
                up,
                others: &[],
            })
            .map_err(bad)?;
        grasps.extend(found.into_iter().take(10).map(|g| (m.number, g)));
    }
    let grasps_ms = ms(t);
    grasps.sort_by(|a, b| b.1.score.total_cmp(&a.1.score));
    let overlay = draw_grasps(
        &objects_png,
        &grasps,
        &frame.camera,
        &frame.world_from_camera,
    );
    write_png(&overlay, &args.out.join("grasps.png"))?;

    let grasp_json: Vec<GraspReport> = grasps
        .iter()
        .map(|(object, g)| {
            let q = g.world_from_hand.rotation;
            let t = g.world_from_hand.translation.vector;
            GraspReport {
                object: *object,
                score: g.score,
                width: g.width,
                translation: [t.x, t.y, t.z],
                rotation_xyzw: [q.i, q.j, q.k, q.w],
                approach: g.approach().into(),
                closing: g.closing().into(),
            }
        })
        .collect();
    let timings = Timings {
        segment_ms,
        som_ms,
        parts_ms,
        grasps_ms,
    };
    let write_json = |name: &str, value: &dyn erased::Json| -> Result<()> {
        let path = args.out.join(name);
        std::fs::write(&path, value.to_json()?)
            .with_context(|| format!("writing {}", path.display()))
    };
    write_json("grasps.json", &grasp_json)?;
    write_json("timings.json", &timings)?;
    write_json("marks.json", &reports)?;

    println!(
        "frame {frame_name}: {} objects, {} grasps -> {}",
        marks.len(),
        grasps.len(),
        args.out.display()
    );
    if let Some(tb) = &scene.table {
        println!(
            "table: {:.0}% of points, rms {:.1} mm",
            tb.inlier_fraction * 100.0,
            tb.rms * 1e3
        );
    }
    for r in &reports {
        println!(
            "mark {:2}  {:6} px  at ({}, {})  {} parts",
            r.number, r.pixels, r.anchor.0, r.anchor.1, r.parts
        );
    }
    println!(
        "timings: segment {segment_ms:.1} ms, set-of-mark {som_ms:.1} ms, parts {parts_ms:.1} ms, grasps {grasps_ms:.1} ms"
    );
    Ok(())
}

mod erased {
    /// Serialises any of the report values.
    pub trait Json {
        fn to_json(&self) -> anyhow::Result<String>;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_json(&self) -> anyhow::Result<String> {
            Ok(serde_json::to_string_pretty(self)? + "\n")
        }
    }
}

/// The colour image with the arm's pixels tinted magenta.
fn arm_overlay(rgb: &image::RgbImage, arm: &Mask) -> image::RgbImage {
    let mut img = rgb.clone();
    for (u, v) in arm.pixels() {
        let p = img.get_pixel_mut(u as u32, v as u32);
        p.0 = [
            ((u16::from(p.0[0]) + 255) / 2) as u8,
            p.0[1] / 2,
            ((u16::from(p.0[2]) + 255) / 2) as u8,
        ];
    }
    img
}

/// Each grasp as its two finger positions joined by a line, with the approach point as a dot.
fn draw_grasps(
    base: &image::RgbImage,
    grasps: &[(usize, Grasp)],
    camera: &copa_geom::camera::PinholeCamera,
    world_from_camera: &nalgebra::Isometry3<f64>,
) -> image::RgbImage {
    let mut img = base.clone();
    let camera_from_world = world_from_camera.inverse();
    let project = |p: Point3<f64>| camera.project(&(camera_from_world * p));
    for (k, (_, g)) in grasps.iter().enumerate().rev() {
        let c = g.centre();
        let y = g.closing() * (g.width / 2.0);
        let (Some(a), Some(b), Some(m)) = (project(c - y), project(c + y), project(c)) else {
            continue;
        };
        // The best grasp in white, the rest in yellow.
        let colour = if k == 0 {
            [255, 255, 255]
        } else {
            [255, 220, 0]
        };
        som::draw_line(&mut img, a, b, colour, 1);
        som::draw_disc(&mut img, a, 2.5, colour);
        som::draw_disc(&mut img, b, 2.5, colour);
        som::draw_disc(&mut img, m, 1.5, [255, 0, 0]);
    }
    let _ = Mask::new(0, 0);
    img
}
