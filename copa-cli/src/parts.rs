//! `copa model-parts`: CoPa part modelling on a capture frame.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use copa_capture::folder::CaptureFolder;
use copa_capture::images::read_mask;
use copa_geom::fit::{RansacSettings, ransac_plane};
use copa_geom::mask::Mask;
use copa_geom::part::{PartElement, PartModel, PartSettings, PartView, model_part};
use nalgebra::{Point3, Vector3};
use serde::Serialize;

use crate::exit::{BadInput, bad};

/// Which capture and frame to read.
#[derive(Debug, Args)]
pub struct CaptureArgs {
    /// Capture folder (with camera.json, color_N.png, depth_N.npy|png).
    #[arg(long, value_name = "DIR")]
    pub capture: PathBuf,
    /// Frame name; the first frame by default.
    #[arg(long, value_name = "NAME")]
    pub frame: Option<String>,
}

/// Flags of `copa model-parts`.
#[derive(Debug, Args)]
pub struct ModelPartsArgs {
    #[command(flatten)]
    capture: CaptureArgs,
    /// Part mask images (non-zero = part); the file stem names the part.
    #[arg(long = "mask", value_name = "PNG")]
    masks: Vec<PathBuf>,
    /// A folder of part mask images (every .png in it, sorted by name).
    #[arg(long = "masks", value_name = "DIR")]
    mask_dir: Option<PathBuf>,
    /// A part whose minimum-area rectangle is longer than this times its width is a vector.
    #[arg(long, default_value_t = 3.0)]
    aspect_threshold: f64,
    /// Seed of the RANSAC fits.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct TableReport {
    point: Point3<f64>,
    normal: Vector3<f64>,
    inlier_fraction: f64,
    rms: f64,
}

#[derive(Debug, Serialize)]
struct ModelPartsReport {
    capture: String,
    frame: String,
    width: u32,
    height: u32,
    valid_points: usize,
    table: Option<TableReport>,
    parts: Vec<PartModel>,
}

fn collect_masks(args: &ModelPartsArgs) -> Result<Vec<(String, PathBuf)>> {
    let mut paths = args.masks.clone();
    if let Some(dir) = &args.mask_dir {
        let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading mask folder {}", dir.display()))
            .map_err(bad)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
            .collect();
        found.sort();
        if found.is_empty() {
            return Err(bad(anyhow::anyhow!(
                "mask folder {} holds no .png files",
                dir.display()
            )));
        }
        paths.extend(found);
    }
    if paths.is_empty() {
        return Err(bad(anyhow::anyhow!(
            "no part masks given: pass --mask FILE or --masks DIR"
        )));
    }
    Ok(paths
        .into_iter()
        .map(|p| {
            let name = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            (name, p)
        })
        .collect())
}

fn load_mask(path: &Path, width: u32, height: u32) -> Result<Mask> {
    let mask = read_mask(path).map_err(bad)?;
    if (mask.width(), mask.height()) != (width as usize, height as usize) {
        bail!(BadInput(anyhow::anyhow!(
            "{}: mask is {}x{}, but the capture is {width}x{height}",
            path.display(),
            mask.width(),
            mask.height()
        )));
    }
    Ok(mask)
}

pub fn run(args: &ModelPartsArgs) -> Result<()> {
    let capture = CaptureFolder::open(&args.capture.capture).map_err(bad)?;
    let frame_name = args
        .capture
        .frame
        .clone()
        .unwrap_or_else(|| capture.frames()[0].clone());
    let frame = capture.load(&frame_name).map_err(bad)?;
    let cloud = frame.cloud().map_err(bad)?;
    let settings = PartSettings {
        aspect_threshold: args.aspect_threshold,
        ransac: RansacSettings {
            seed: args.seed,
            ..PartSettings::default().ransac
        },
        ..PartSettings::default()
    };
    settings
        .validate()
        .map_err(|e| bad(anyhow::Error::new(e).context("--aspect-threshold")))?;
    let masks = collect_masks(args)?;

    let points = cloud.valid_points();
    let table = ransac_plane(
        &points,
        &RansacSettings {
            seed: args.seed,
            ..RansacSettings::table()
        },
    )
    .ok()
    .map(|fit| {
        let mut normal = fit.plane.normal.into_inner();
        if normal.z < 0.0 {
            normal = -normal;
        }
        let centroid = fit
            .inliers
            .iter()
            .map(|&i| points[i].coords)
            .sum::<Vector3<f64>>()
            / fit.inliers.len().max(1) as f64;
        TableReport {
            point: fit.plane.project(&Point3::from(centroid)),
            normal,
            inlier_fraction: fit.inliers.len() as f64 / points.len().max(1) as f64,
            rms: fit.rms,
        }
    });

    let view = PartView {
        camera: &frame.camera,
        world_from_camera: frame.world_from_camera,
        robot_base: Point3::origin(),
    };
    let mut parts = Vec::new();
    for (name, path) in &masks {
        let mask = load_mask(path, frame.camera.width, frame.camera.height)?;
        let part = model_part(name, &mask, &cloud, &view, &settings)
            .with_context(|| format!("modelling {}", path.display()))
            .map_err(bad)?;
        parts.push(part);
    }
    let report = ModelPartsReport {
        capture: args.capture.capture.display().to_string(),
        frame: frame_name,
        width: frame.camera.width,
        height: frame.camera.height,
        valid_points: points.len(),
        table,
        parts,
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        print_report(&mut out, &report)?;
    }
    Ok(())
}

fn fmt_point(p: &Point3<f64>) -> String {
    format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z)
}

fn fmt_vec(v: &Vector3<f64>) -> String {
    format!("({:+.3}, {:+.3}, {:+.3})", v.x, v.y, v.z)
}

fn print_report(out: &mut impl Write, r: &ModelPartsReport) -> std::io::Result<()> {
    writeln!(
        out,
        "capture {} frame {}: {}x{}, {} points with depth",
        r.capture, r.frame, r.width, r.height, r.valid_points
    )?;
    match &r.table {
        Some(t) => writeln!(
            out,
            "table    plane through {} normal {}  ({:.0}% of points, rms {:.1} mm)",
            fmt_point(&t.point),
            fmt_vec(&t.normal),
            100.0 * t.inlier_fraction,
            1000.0 * t.rms
        )?,
        None => writeln!(out, "table    no plane found")?,
    }
    writeln!(
        out,
        "all coordinates in the world (robot base) frame, metres"
    )?;
    let width = r
        .parts
        .iter()
        .map(|p| p.name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    for p in &r.parts {
        match &p.element {
            PartElement::Vector {
                tail,
                tip,
                direction,
                ..
            } => writeln!(
                out,
                "{:width$}  vector   tail {} -> tip {}  direction {}  length {:.3} m  aspect {:.1}",
                p.name,
                fmt_point(tail),
                fmt_point(tip),
                fmt_vec(direction),
                (tip - tail).norm(),
                p.aspect_ratio
            )?,
            PartElement::Surface {
                centre,
                normal,
                inlier_fraction,
                ..
            } => writeln!(
                out,
                "{:width$}  surface  centre {}  normal {}  ({:.0}% on the plane)  aspect {:.1}",
                p.name,
                fmt_point(centre),
                fmt_vec(normal),
                100.0 * inlier_fraction,
                p.aspect_ratio
            )?,
        }
    }
    Ok(())
}
