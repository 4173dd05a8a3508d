//! `copa perceive`: object- and part-level Set-of-Mark images and grasp candidates for a capture frame.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use copa_capture::folder::CaptureFolder;
use copa_geom::mask::Mask;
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
use crate::parts::CaptureArgs;

/// Flags of `copa perceive`.
#[derive(Debug, Args)]
pub struct PerceiveArgs {
    #[command(flatten)]
    capture: CaptureArgs,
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

pub fn run(args: &PerceiveArgs) -> Result<()> {
    let capture = CaptureFolder::open(&args.capture.capture).map_err(bad)?;
    let frame_name = match &args.capture.frame {
        Some(f) => f.clone(),
        None => capture
            .frames()
            .first()
            .cloned()
            .ok_or_else(|| bad(anyhow::anyhow!("the capture lists no frames")))?,
    };
    let frame = capture.load(&frame_name).map_err(bad)?;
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
    let scene = segmenter.segment_scene(&input).map_err(bad)?;
    let segment_ms = ms(t);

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
