//! The one place where f64 math of the workspace meets the f32 math of parry and of the fast
//! sphere tests. parry3d 0.25 is built on nalgebra 0.34 (the workspace's version), so every
//! conversion here is a cast between `f64` and `f32` of the same nalgebra types.

use nalgebra::{Isometry3, IsometryMatrix3, Point3};
use parry3d::math::Isometry as PIso;

/// A rigid transform in f32 as a row-major rotation and a translation (the layout the hot loop
/// reads).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose32 {
    pub r: [[f32; 3]; 3],
    pub t: [f32; 3],
}

impl Pose32 {
    pub const IDENTITY: Self = Self {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    #[inline(always)]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }

    /// `self * other`: `other`'s frame expressed through `self`.
    #[inline(always)]
    pub fn compose(&self, other: &Self) -> Self {
        let a = &self.r;
        let b = &other.r;
        let mut r = [[0.0f32; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
            }
        }
        Self {
            r,
            t: self.apply(other.t),
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Self {
        let r = &self.r;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = self.t;
        let nt = [
            -(rt[0][0] * t[0] + rt[0][1] * t[1] + rt[0][2] * t[2]),
            -(rt[1][0] * t[0] + rt[1][1] * t[1] + rt[1][2] * t[2]),
            -(rt[2][0] * t[0] + rt[2][1] * t[1] + rt[2][2] * t[2]),
        ];
        Self { r: rt, t: nt }
    }
}

/// f64 isometry (rotation matrix) to [`Pose32`].
#[inline(always)]
pub(crate) fn pose32_from_matrix(m: &IsometryMatrix3<f64>) -> Pose32 {
    let r = m.rotation.matrix();
    let t = &m.translation.vector;
    Pose32 {
        r: [
            [r[(0, 0)] as f32, r[(0, 1)] as f32, r[(0, 2)] as f32],
            [r[(1, 0)] as f32, r[(1, 1)] as f32, r[(1, 2)] as f32],
            [r[(2, 0)] as f32, r[(2, 1)] as f32, r[(2, 2)] as f32],
        ],
        t: [t.x as f32, t.y as f32, t.z as f32],
    }
}

/// f64 isometry (quaternion) to [`Pose32`].
pub(crate) fn pose32_from_iso(iso: &Isometry3<f64>) -> Pose32 {
    pose32_from_matrix(&IsometryMatrix3::from_parts(
        iso.translation,
        iso.rotation.to_rotation_matrix(),
    ))
}

/// [`Pose32`] to parry's isometry.
pub(crate) fn parry_from_pose32(p: &Pose32) -> PIso<f32> {
    let m = nalgebra::Matrix3::new(
        p.r[0][0], p.r[0][1], p.r[0][2], p.r[1][0], p.r[1][1], p.r[1][2], p.r[2][0], p.r[2][1],
        p.r[2][2],
    );
    let rot = nalgebra::Rotation3::from_matrix_unchecked(m);
    PIso::from_parts(
        nalgebra::Translation3::new(p.t[0], p.t[1], p.t[2]),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// f64 isometry to parry's f32 isometry.
pub(crate) fn parry_from_iso(iso: &Isometry3<f64>) -> PIso<f32> {
    iso.cast::<f32>()
}

/// f64 point to f32 array.
#[inline(always)]
pub(crate) fn p32(p: &Point3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// parry's f32 AABB corners to arrays.
pub(crate) fn aabb_arrays(a: &parry3d::bounding_volume::Aabb) -> ([f32; 3], [f32; 3]) {
    (
        [a.mins.x, a.mins.y, a.mins.z],
        [a.maxs.x, a.maxs.y, a.maxs.z],
    )
}
