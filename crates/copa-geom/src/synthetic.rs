//! Synthetic RGB-D rendering of simple shapes by ray casting, for tests, examples and fixtures.
//!
//! A [`Scene`] holds labelled planes, boxes, capped cylinders and spheres in the world frame; [`render`]
//! casts one ray per pixel and returns the depth (`f32` metres along the optical axis, NaN where the
//! ray hits nothing), the label of the surface hit (0 = nothing) and a simple shaded colour.

use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::camera::PinholeCamera;
use crate::mask::Mask;

/// A shape in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// An infinite plane through `point` with unit `normal`.
    Plane {
        /// A point on the plane.
        point: Point3<f64>,
        /// The plane normal.
        normal: Unit<Vector3<f64>>,
    },
    /// A box centred at the pose origin with the given half extents along the pose's axes.
    Cuboid {
        /// World from box.
        pose: Isometry3<f64>,
        /// Half extents along the box's x, y, z.
        half_extents: Vector3<f64>,
    },
    /// A capped cylinder along the pose's z axis, centred at the pose origin.
    Cylinder {
        /// World from cylinder.
        pose: Isometry3<f64>,
        /// Radius, metres.
        radius: f64,
        /// Half of the length along z, metres.
        half_length: f64,
    },
    /// A sphere.
    Sphere {
        /// Centre.
        centre: Point3<f64>,
        /// Radius, metres.
        radius: f64,
    },
}

/// A labelled shape with a base colour.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// The geometry.
    pub shape: Shape,
    /// Label written into the label image (non-zero).
    pub label: u32,
    /// Base colour, 8-bit RGB.
    pub colour: [u8; 3],
}

/// A set of labelled shapes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// The objects, in any order.
    pub objects: Vec<Object>,
}

/// What [`render`] returns: row-major images of the camera's size.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendering {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Depth along the optical axis, metres; NaN where nothing was hit.
    pub depth: Vec<f32>,
    /// Label of the surface seen at each pixel, 0 for none.
    pub labels: Vec<u32>,
    /// Lambert-shaded colour, RGB.
    pub rgb: Vec<[u8; 3]>,
}

impl Rendering {
    /// The mask of the pixels that see `label`.
    pub fn mask(&self, label: u32) -> Mask {
        Mask::from_fn(self.width, self.height, |u, v| {
            self.labels[v * self.width + u] == label
        })
    }
}

/// Ray hit: distance along the unit ray and the outward unit normal.
fn intersect(
    shape: &Shape,
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
) -> Option<(f64, Vector3<f64>)> {
    const EPS: f64 = 1e-12;
    match shape {
        Shape::Plane { point, normal } => {
            let denom = normal.dot(dir);
            if denom.abs() < EPS {
                return None;
            }
            let t = normal.dot(&(point - origin)) / denom;
            (t > 0.0).then(|| {
                (
                    t,
                    if denom < 0.0 {
                        normal.into_inner()
                    } else {
                        -normal.into_inner()
                    },
                )
            })
        }
        Shape::Sphere { centre, radius } => {
            let oc = origin - centre;
            let b = oc.dot(dir);
            let c = oc.norm_squared() - radius * radius;
            let disc = b * b - c;
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            let t = if -b - s > 0.0 { -b - s } else { -b + s };
            (t > 0.0).then(|| (t, (origin + dir * t - centre).normalize()))
        }
        Shape::Cuboid { pose, half_extents } => {
            let o = pose.inverse_transform_point(origin);
            let d = pose.inverse_transform_vector(dir);
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut axis0 = 0;
            let mut sign0 = 1.0;
            for a in 0..3 {
                if d[a].abs() < EPS {
                    if o[a].abs() > half_extents[a] {
                        return None;
                    }
                    continue;
                }
                let ta = (-half_extents[a] - o[a]) / d[a];
                let tb = (half_extents[a] - o[a]) / d[a];
                let (near, far, s) = if ta < tb {
                    (ta, tb, -1.0)
                } else {
                    (tb, ta, 1.0)
                };
                if near > t0 {
                    t0 = near;
                    axis0 = a;
                    sign0 = s;
                }
                t1 = t1.min(far);
            }
            if t0 > t1 || t0 <= 0.0 {
                return None;
            }
            let mut n = Vector3::zeros();
            n[axis0] = sign0;
            Some((t0, pose.transform_vector(&n)))
        }
        Shape::Cylinder {
            pose,
            radius,
            half_length,
        } => {
            let o = pose.inverse_transform_point(origin);
            let d = pose.inverse_transform_vector(dir);
            let mut best: Option<(f64, Vector3<f64>)> = None;
            let mut consider = |t: f64, n: Vector3<f64>| {
                if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
                    best = Some((t, n));
                }
            };
            // Side.
            let a = d.x * d.x + d.y * d.y;
            if a > EPS {
                let b = o.x * d.x + o.y * d.y;
                let c = o.x * o.x + o.y * o.y - radius * radius;
                let disc = b * b - a * c;
                if disc >= 0.0 {
                    for t in [(-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a] {
                        let p = o + d * t;
                        if p.z.abs() <= *half_length {
                            consider(t, Vector3::new(p.x, p.y, 0.0).normalize());
                        }
                    }
                }
            }
            // Caps.
            if d.z.abs() > EPS {
                for (z, nz) in [(*half_length, 1.0), (-*half_length, -1.0)] {
                    let t = (z - o.z) / d.z;
                    let p = o + d * t;
                    if p.x * p.x + p.y * p.y <= radius * radius {
                        consider(t, Vector3::new(0.0, 0.0, nz));
                    }
                }
            }
            best.map(|(t, n)| (t, pose.transform_vector(&n)))
        }
    }
}

/// Renders `scene` from a camera at `world_from_camera`.
pub fn render(
    scene: &Scene,
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
) -> Rendering {
    let (width, height) = (camera.width as usize, camera.height as usize);
    let n = width * height;
    let mut depth = vec![f32::NAN; n];
    let mut labels = vec![0u32; n];
    let mut rgb = vec![[0u8; 3]; n];
    let origin = Point3::from(world_from_camera.translation.vector);
    let light = Vector3::new(0.3, -0.2, 1.0).normalize();
    for (i, ray_camera) in camera.ray_table().iter().enumerate() {
        let dir_world = world_from_camera.transform_vector(&ray_camera.normalize());
        let mut best: Option<(f64, Vector3<f64>, &Object)> = None;
        for object in &scene.objects {
            if let Some((t, normal)) = intersect(&object.shape, &origin, &dir_world)
                && best.is_none_or(|(bt, _, _)| t < bt)
            {
                best = Some((t, normal, object));
            }
        }
        if let Some((t, normal, object)) = best {
            // Distance along the unit ray -> depth along the optical axis.
            depth[i] = (t / ray_camera.norm()) as f32;
            labels[i] = object.label;
            let shade = 0.35 + 0.65 * normal.dot(&light).abs();
            rgb[i] = object
                .colour
                .map(|c| (f64::from(c) * shade).round().clamp(0.0, 255.0) as u8);
        }
    }
    Rendering {
        width,
        height,
        depth,
        labels,
        rgb,
    }
}

/// A camera pose looking from `eye` at `target`, with the image's "up" toward `up` (optical frame:
/// z forward, y down).
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let mut x = z.cross(up);
    if x.norm() < 1e-9 {
        x = z.cross(&Vector3::x()).cross(&z);
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let rotation =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        eye.coords.into(),
        nalgebra::UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_depth_matches_geometry() {
        let camera = PinholeCamera::new(64, 48, 50.0, 50.0, 31.5, 23.5).expect("camera");
        let pose = look_at(
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::origin(),
            &Vector3::y(),
        );
        let scene = Scene {
            objects: vec![Object {
                shape: Shape::Plane {
                    point: Point3::origin(),
                    normal: Vector3::z_axis(),
                },
                label: 1,
                colour: [200, 200, 200],
            }],
        };
        let r = render(&scene, &camera, &pose);
        assert!(r.depth.iter().all(|d| (d - 1.0).abs() < 1e-6));
        assert!(r.labels.iter().all(|&l| l == 1));
    }

    #[test]
    fn nearer_objects_occlude() {
        let camera = PinholeCamera::new(32, 32, 40.0, 40.0, 15.5, 15.5).expect("camera");
        let pose = look_at(
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::origin(),
            &Vector3::y(),
        );
        let scene = Scene {
            objects: vec![
                Object {
                    shape: Shape::Plane {
                        point: Point3::origin(),
                        normal: Vector3::z_axis(),
                    },
                    label: 1,
                    colour: [100, 100, 100],
                },
                Object {
                    shape: Shape::Cuboid {
                        pose: Isometry3::translation(0.0, 0.0, 0.1),
                        half_extents: Vector3::new(0.05, 0.05, 0.1),
                    },
                    label: 2,
                    colour: [200, 0, 0],
                },
                Object {
                    shape: Shape::Cylinder {
                        pose: Isometry3::translation(0.0, 0.0, 0.5),
                        radius: 0.01,
                        half_length: 0.01,
                    },
                    label: 3,
                    colour: [0, 200, 0],
                },
            ],
        };
        let r = render(&scene, &camera, &pose);
        let centre = 16 * 32 + 16;
        assert_eq!(r.labels[centre], 3);
        assert!((r.depth[centre] - 0.49).abs() < 1e-4);
        assert!(r.mask(2).count() > 0);
        assert_eq!(r.labels[0], 1);
    }
}
