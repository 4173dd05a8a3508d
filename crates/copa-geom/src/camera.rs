//! Pinhole cameras with optional plumb-bob distortion.
//!
//! Camera-frame points are in the optical frame (x right, y down, z forward), in metres. Pixels are
//! `(u, v)` = (column, row) with the origin at the top-left corner and the centre of pixel `(u, v)` at
//! integer coordinates, as in ROS `CameraInfo` and OpenCV.

use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::GeomError;

/// Plumb-bob (Brown-Conrady) distortion coefficients, in ROS / OpenCV order `k1 k2 p1 p2 k3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlumbBob {
    /// First radial coefficient.
    pub k1: f64,
    /// Second radial coefficient.
    pub k2: f64,
    /// First tangential coefficient.
    pub p1: f64,
    /// Second tangential coefficient.
    pub p2: f64,
    /// Third radial coefficient.
    pub k3: f64,
}

impl PlumbBob {
    /// From the five coefficients in ROS `D` order; `None` when all are zero (no distortion).
    pub fn from_coefficients(d: [f64; 5]) -> Option<PlumbBob> {
        if d.iter().all(|c| *c == 0.0) {
            return None;
        }
        Some(PlumbBob {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        })
    }

    /// The coefficients in ROS `D` order.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Distorts normalised image coordinates `(x, y) = (X/Z, Y/Z)`.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`PlumbBob::distort`] by fixed-point iteration (converges for the moderate distortion
    /// of depth cameras; 20 iterations bring the residual well below a thousandth of a pixel).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        (x, y)
    }
}

/// A pinhole camera: focal lengths and principal point in pixels, image size, optional distortion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// Lens distortion, `None` for a rectified image.
    pub distortion: Option<PlumbBob>,
}

impl PinholeCamera {
    /// A camera without distortion, validated.
    pub fn new(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
    ) -> Result<PinholeCamera, GeomError> {
        let camera = PinholeCamera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            distortion: None,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// The same camera with plumb-bob distortion.
    pub fn with_distortion(self, distortion: PlumbBob) -> PinholeCamera {
        PinholeCamera {
            distortion: Some(distortion),
            ..self
        }
    }

    /// Checks that the size is non-zero, the focal lengths positive and every number finite.
    pub fn validate(&self) -> Result<(), GeomError> {
        for (what, value) in [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
        ] {
            if !value.is_finite() {
                return Err(GeomError::NonFinite {
                    what: format!("camera {what}"),
                    value,
                });
            }
        }
        for (what, value) in [("fx", self.fx), ("fy", self.fy)] {
            if value <= 0.0 {
                return Err(GeomError::InvalidParameter {
                    what: format!("camera {what}"),
                    value,
                    why: "focal lengths must be positive".into(),
                });
            }
        }
        for (what, value) in [("width", self.width), ("height", self.height)] {
            if value == 0 {
                return Err(GeomError::InvalidParameter {
                    what: format!("camera {what}"),
                    value: 0.0,
                    why: "image size must be non-zero".into(),
                });
            }
        }
        if let Some(d) = &self.distortion {
            for (i, value) in d.coefficients().into_iter().enumerate() {
                if !value.is_finite() {
                    return Err(GeomError::NonFinite {
                        what: format!("camera distortion coefficient {i}"),
                        value,
                    });
                }
            }
        }
        Ok(())
    }

    /// Number of pixels, `width * height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The camera centre seen as a camera-frame point (the origin).
    pub fn centre() -> Point3<f64> {
        Point3::origin()
    }

    /// Projects a camera-frame point to a pixel; `None` when the point is not in front of the camera.
    /// The pixel may lie outside the image: see [`PinholeCamera::contains`].
    pub fn project(&self, p_camera: &Point3<f64>) -> Option<Point2<f64>> {
        if p_camera.z.is_nan() || p_camera.z <= 0.0 {
            return None;
        }
        let (mut x, mut y) = (p_camera.x / p_camera.z, p_camera.y / p_camera.z);
        if let Some(d) = &self.distortion {
            (x, y) = d.distort(x, y);
        }
        Some(Point2::new(self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// The ray through a pixel, scaled so that its z component is 1 (so `ray * depth` is the point).
    pub fn ray(&self, pixel: &Point2<f64>) -> Vector3<f64> {
        let (mut x, mut y) = ((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy);
        if let Some(d) = &self.distortion {
            (x, y) = d.undistort(x, y);
        }
        Vector3::new(x, y, 1.0)
    }

    /// Lifts a pixel with its depth (the z coordinate, metres) to a camera-frame point.
    pub fn back_project(&self, pixel: &Point2<f64>, depth: f64) -> Point3<f64> {
        Point3::from(self.ray(pixel) * depth)
    }

    /// Whether a pixel position lies on the image (within half a pixel of the outer pixel centres).
    pub fn contains(&self, pixel: &Point2<f64>) -> bool {
        pixel.x >= -0.5
            && pixel.y >= -0.5
            && pixel.x < self.width as f64 - 0.5
            && pixel.y < self.height as f64 - 0.5
    }

    /// The rays of every pixel in row-major order (z = 1), computed once for fast back-projection.
    pub fn ray_table(&self) -> Vec<Vector3<f64>> {
        let mut rays = Vec::with_capacity(self.pixel_count());
        for v in 0..self.height {
            for u in 0..self.width {
                rays.push(self.ray(&Point2::new(u as f64, v as f64)));
            }
        }
        rays
    }

    /// The camera for an image scaled by `factor` (0.5 halves the resolution).
    pub fn scaled(&self, factor: f64) -> Result<PinholeCamera, GeomError> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(GeomError::InvalidParameter {
                what: "camera scale factor".into(),
                value: factor,
                why: "must be positive and finite".into(),
            });
        }
        let camera = PinholeCamera {
            width: ((self.width as f64 * factor).round() as u32).max(1),
            height: ((self.height as f64 * factor).round() as u32).max(1),
            fx: self.fx * factor,
            fy: self.fy * factor,
            cx: (self.cx + 0.5) * factor - 0.5,
            cy: (self.cy + 0.5) * factor - 0.5,
            distortion: self.distortion,
        };
        camera.validate()?;
        Ok(camera)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        PinholeCamera::new(640, 480, 525.0, 520.0, 319.5, 239.5).expect("valid camera")
    }

    #[test]
    fn project_back_project_round_trip() {
        let c = camera();
        let p = Point3::new(0.12, -0.07, 0.9);
        let px = c.project(&p).expect("in front");
        let q = c.back_project(&px, p.z);
        assert!((p - q).norm() < 1e-12, "{p} vs {q}");
    }

    #[test]
    fn distortion_round_trip() {
        let d = PlumbBob {
            k1: -0.12,
            k2: 0.05,
            p1: 0.001,
            p2: -0.0008,
            k3: -0.01,
        };
        let c = camera().with_distortion(d);
        for p in [
            Point3::new(0.3, 0.2, 1.0),
            Point3::new(-0.25, 0.18, 0.8),
            Point3::new(0.0, 0.0, 2.0),
        ] {
            let px = c.project(&p).expect("in front");
            let q = c.back_project(&px, p.z);
            assert!((p - q).norm() < 1e-9, "{p} vs {q}");
        }
        // Distortion moves off-axis points.
        let undistorted = camera()
            .project(&Point3::new(0.3, 0.2, 1.0))
            .expect("in front");
        let distorted = c.project(&Point3::new(0.3, 0.2, 1.0)).expect("in front");
        assert!((undistorted - distorted).norm() > 1.0);
    }

    #[test]
    fn behind_the_camera_does_not_project() {
        assert!(camera().project(&Point3::new(0.0, 0.0, -1.0)).is_none());
        assert!(camera().project(&Point3::new(0.0, 0.0, 0.0)).is_none());
        assert!(camera().project(&Point3::new(0.0, 0.0, f64::NAN)).is_none());
    }

    #[test]
    fn invalid_cameras_are_errors() {
        assert!(PinholeCamera::new(640, 480, 0.0, 1.0, 0.0, 0.0).is_err());
        assert!(PinholeCamera::new(640, 480, f64::NAN, 1.0, 0.0, 0.0).is_err());
        assert!(PinholeCamera::new(0, 480, 1.0, 1.0, 0.0, 0.0).is_err());
        assert!(camera().scaled(0.0).is_err());
    }

    #[test]
    fn scaling_keeps_rays() {
        let c = camera();
        let half = c.scaled(0.5).expect("valid");
        assert_eq!((half.width, half.height), (320, 240));
        // The top-left corner of the image maps to the same ray.
        let a = c.ray(&Point2::new(-0.5, -0.5));
        let b = half.ray(&Point2::new(-0.5, -0.5));
        assert!((a - b).norm() < 1e-12);
    }
}
