//! Helpers shared by the test binaries of copa-capture.
#![allow(dead_code)] // each test binary uses its own subset

use std::path::PathBuf;

use nalgebra::Isometry3;

/// A file of the workspace's `fixtures/captures`.
pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/captures")
        .join(name)
}

/// A path in this crate's scratch folder for tests (`group/name`), its folder created.
pub fn tmp(group: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(group);
    std::fs::create_dir_all(&dir).expect("tmp dir");
    dir.join(name)
}

/// Whether two depth images are bit for bit the same (any NaN matches any NaN).
pub fn same_depth(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
}

/// The largest difference between two poses' 4x4 matrices.
pub fn pose_gap(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.to_homogeneous() - b.to_homogeneous()).abs().max()
}
