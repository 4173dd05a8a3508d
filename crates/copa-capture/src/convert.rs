//! Conversions between capture folders and MCAP files.
//!
//! - [`folder_to_mcap`]: every frame of a folder becomes one message set of a ROS 2 MCAP
//!   ([`Ros2CaptureWriter`]), 0.1 s apart, camera `camera`, depth `32FC1` so nothing is lost.
//! - [`mcap_to_folder`]: every colour frame of every camera (with its nearest depth) becomes a frame
//!   of a capture folder: `color_<i>.png`, `depth_<i>.npy` (float32 metres, 0 = no reading) and a
//!   `camera.json`. One camera writes into the folder, several write one sub-folder each, named by
//!   camera. Each frame keeps its own `world_from_camera` (a moving camera writes per-frame poses
//!   into `camera.json`'s `frames`, see [`crate::folder`]).

use std::path::{Path, PathBuf};

use crate::CaptureError;
use crate::folder::{CameraFrame, CameraJsonFiles, CaptureFolder, write_camera_json};
use crate::mcap_in::{McapCapture, Progress};
use crate::mcap_out::{Ros2CaptureWriter, Ros2WriteOptions};
use crate::observation::{FrameSelect, ObservationOptions};

/// Time of the first frame written by [`folder_to_mcap`]: 2023-11-14T22:13:20Z, nanoseconds.
pub const FIRST_STAMP_NS: u64 = 1_700_000_000_000_000_000;

/// Writes every frame of a capture folder into a ROS 2 MCAP; returns the number of frames.
pub fn folder_to_mcap(
    folder: &CaptureFolder,
    out: &Path,
    options: Ros2WriteOptions,
    mut progress: Option<Progress<'_>>,
) -> Result<usize, CaptureError> {
    let mut writer = Ros2CaptureWriter::create(out, options)?;
    let total = folder.frames().len() as u64;
    for (i, name) in folder.frames().iter().enumerate() {
        if let Some(p) = progress.as_mut() {
            p(i as u64, Some(total));
        }
        let frame = folder.load(name)?;
        writer.write_frame("camera", FIRST_STAMP_NS + i as u64 * 100_000_000, &frame)?;
    }
    writer.finish()?;
    Ok(folder.frames().len())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CaptureError + '_ {
    move |source| CaptureError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `.npy` float32 `(H, W)` depth, 0 for no reading.
pub fn write_depth_npy(
    path: &Path,
    width: usize,
    height: usize,
    depth: &[f32],
) -> Result<(), CaptureError> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}");
    // Magic (6) + version (2) + length (2) + header + newline is a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + depth.len() * 4);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for &d in depth {
        let v = if d.is_finite() && d > 0.0 { d } else { 0.0 };
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).map_err(io(path))
}

fn write_folder_frame(dir: &Path, index: usize, frame: &CameraFrame) -> Result<(), CaptureError> {
    let color = dir.join(format!("color_{index}.png"));
    crate::annotate::write_png(&color, &frame.rgb)?;
    write_depth_npy(
        &dir.join(format!("depth_{index}.npy")),
        frame.camera.width as usize,
        frame.camera.height as usize,
        &frame.depth,
    )
}

/// Writes every colour frame of every camera of an MCAP capture into capture folders; returns the
/// folders written with their frame counts. `options` give the world frame, tolerances and explicit
/// topics (its `frame` is ignored).
pub fn mcap_to_folder(
    capture: &McapCapture,
    out: &Path,
    options: &ObservationOptions,
    mut progress: Option<Progress<'_>>,
) -> Result<Vec<(PathBuf, usize)>, CaptureError> {
    let cameras = capture.cameras_for(options);
    if cameras.is_empty() {
        // Let the observation builder say what is missing.
        capture.observation(options)?;
    }
    let total: u64 = cameras
        .iter()
        .map(|c| capture.color_stamps(c).len() as u64)
        .sum();
    let mut done = 0;
    let mut written = Vec::new();
    for cam in &cameras {
        let dir = if cameras.len() == 1 {
            out.to_path_buf()
        } else {
            out.join(&cam.name)
        };
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let n = capture.color_stamps(cam).len();
        let mut camera = None;
        let mut poses = Vec::with_capacity(n);
        for i in 0..n {
            if let Some(p) = progress.as_mut() {
                p(done, Some(total));
            }
            done += 1;
            let obs = capture.observation(&ObservationOptions {
                cameras: vec![cam.clone()],
                frame: FrameSelect::Index(i),
                ..options.clone()
            })?;
            let frame = &obs.cameras[0].frame;
            write_folder_frame(&dir, i, frame)?;
            camera.get_or_insert(frame.camera);
            poses.push((i.to_string(), frame.world_from_camera));
        }
        if let Some(camera) = &camera {
            write_camera_json(
                &dir,
                camera,
                &poses,
                &CameraJsonFiles {
                    color: "color_{i}.png",
                    depth: "depth_{i}.npy",
                    depth_scale: None,
                },
            )?;
        }
        written.push((dir, n));
    }
    Ok(written)
}
