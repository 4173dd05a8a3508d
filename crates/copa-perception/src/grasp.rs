//! Grasp proposals: the [`GraspProposer`] trait, the geometric [`AntipodalSampler`] for the Franka
//! Panda hand, GraspNet `GraspGroup` import, and the reference's filtering by part mask.
//!
//! ## Hand frame
//! Origin at the TCP, the point between the fingertips; z = approach direction (from the palm toward
//! the fingertips), y = closing direction (the line the fingers move along), x = y cross z.
//!
//! ## Panda hand geometry ([`PandaHand::default`])
//! From Franka's published hand dimensions: maximum opening 0.080 m (stroke 2 x 0.040 m), flange to
//! TCP 0.1034 m, flange to finger base 0.0584 m (so the palm face is 0.045 m behind the TCP), hand
//! body about 0.204 m across the closing axis and 0.063 m deep; fingers 0.020 m wide and 0.012 m
//! thick, reaching 0.005 m beyond the TCP. All boxes here are those numbers, rounded outward.

use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::mask::Mask;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::Serialize;

use crate::PerceptionError;
use crate::error::positive;
use crate::segment::pca_normal;

/// The Franka Panda hand as boxes in the hand frame (metres); see the module docs for the sources.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PandaHand {
    /// Largest distance between the finger pads.
    pub max_opening: f64,
    /// Finger extent along the hand's x axis.
    pub finger_width: f64,
    /// Finger extent along y, outward from the pad.
    pub finger_thickness: f64,
    /// How far the fingertips reach beyond the TCP along z.
    pub tip_beyond_tcp: f64,
    /// Distance from the TCP back to the palm face (finger base) along -z.
    pub palm_offset: f64,
    /// Palm (hand body) height along z, behind the palm face.
    pub palm_height: f64,
    /// Palm extent along y.
    pub palm_span: f64,
    /// Palm extent along x.
    pub palm_depth: f64,
}

impl Default for PandaHand {
    fn default() -> Self {
        PandaHand {
            max_opening: 0.080,
            finger_width: 0.020,
            finger_thickness: 0.012,
            tip_beyond_tcp: 0.005,
            palm_offset: 0.045,
            palm_height: 0.0584,
            palm_span: 0.204,
            palm_depth: 0.063,
        }
    }
}

/// An axis-aligned box in the hand frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HandBox {
    /// Lower corner.
    pub min: Vector3<f64>,
    /// Upper corner.
    pub max: Vector3<f64>,
}

impl HandBox {
    fn contains(&self, q: &Vector3<f64>) -> bool {
        (0..3).all(|k| q[k] >= self.min[k] && q[k] <= self.max[k])
    }
}

impl PandaHand {
    /// The two finger boxes and the palm box for an opening `width`.
    pub fn collision_boxes(&self, width: f64) -> [HandBox; 3] {
        let (hw, fw) = (width / 2.0, self.finger_width / 2.0);
        let (z0, z1) = (-self.palm_offset, self.tip_beyond_tcp);
        [
            HandBox {
                min: Vector3::new(-fw, -hw - self.finger_thickness, z0),
                max: Vector3::new(fw, -hw, z1),
            },
            HandBox {
                min: Vector3::new(-fw, hw, z0),
                max: Vector3::new(fw, hw + self.finger_thickness, z1),
            },
            HandBox {
                min: Vector3::new(
                    -self.palm_depth / 2.0,
                    -self.palm_span / 2.0,
                    z0 - self.palm_height,
                ),
                max: Vector3::new(self.palm_depth / 2.0, self.palm_span / 2.0, z0),
            },
        ]
    }

    /// The closing region between the finger pads for an opening `width`.
    pub fn closing_box(&self, width: f64) -> HandBox {
        let fw = self.finger_width / 2.0;
        HandBox {
            min: Vector3::new(-fw, -width / 2.0, -self.palm_offset),
            max: Vector3::new(fw, width / 2.0, self.tip_beyond_tcp),
        }
    }
}

/// A 6-DoF grasp in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Grasp {
    /// The hand frame (TCP) in the world: z = approach, y = closing.
    pub world_from_hand: Isometry3<f64>,
    /// Opening between the finger pads, metres.
    pub width: f64,
    /// Quality in [0, 1] for the sampler; GraspNet's score for imported grasps.
    pub score: f64,
    /// Object id from the source (GraspNet's object id), if any.
    pub object_id: Option<i64>,
}

impl Grasp {
    /// The TCP in the world.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(self.world_from_hand.translation.vector)
    }

    /// Unit approach direction (hand z) in the world.
    pub fn approach(&self) -> Vector3<f64> {
        self.world_from_hand.rotation * Vector3::z()
    }

    /// Unit closing direction (hand y) in the world.
    pub fn closing(&self) -> Vector3<f64> {
        self.world_from_hand.rotation * Vector3::y()
    }
}

/// What a grasp proposer looks at.
#[derive(Debug, Clone, Copy)]
pub struct GraspInput<'a> {
    /// The organised world-frame cloud of the view.
    pub cloud: &'a OrganizedCloud,
    /// The camera of the view.
    pub camera: &'a PinholeCamera,
    /// The camera's pose in the world.
    pub world_from_camera: Isometry3<f64>,
    /// The pixels of what to grasp (one object, or all objects).
    pub target: &'a Mask,
    /// Unit "up" of the table (the world z axis, or the table plane's normal).
    pub up: Vector3<f64>,
    /// Further calibrated cameras of the same moment. The gripper's boxes must be free of their
    /// points too: what one camera cannot see behind an object (the posts behind a drawer's
    /// handle, the far side of a box), another may. The target is the first view's only.
    pub others: &'a [OtherView<'a>],
}

/// Another camera of the scene a grasp is checked against (see [`GraspInput::others`]).
#[derive(Debug, Clone, Copy)]
pub struct OtherView<'a> {
    /// The organised world-frame cloud of the view.
    pub cloud: &'a OrganizedCloud,
    /// The camera of the view.
    pub camera: &'a PinholeCamera,
    /// The camera's pose in the world.
    pub world_from_camera: Isometry3<f64>,
}

/// Anything that proposes grasps: the antipodal sampler, imported GraspNet results, a learned model.
pub trait GraspProposer {
    /// Grasps on the target, best first.
    ///
    /// # Errors
    /// Invalid settings or inputs of mismatched sizes; finding no grasp is an empty list.
    fn propose(&self, input: &GraspInput<'_>) -> Result<Vec<Grasp>, PerceptionError>;
}

/// What [`check_grasp`] measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct GraspCheck {
    /// Cloud points inside the finger or palm boxes.
    pub collisions: usize,
    /// Cloud points inside the closing region.
    pub between: usize,
    /// Of those, points whose pixel is in the target mask.
    pub target_between: usize,
}

struct View<'a> {
    cloud: &'a OrganizedCloud,
    camera: &'a PinholeCamera,
    camera_from_world: Isometry3<f64>,
}

impl View<'_> {
    /// Pixel rectangle (inclusive) that holds every point of `b` placed at `world_from_hand`.
    fn footprint(
        &self,
        world_from_hand: &Isometry3<f64>,
        b: &HandBox,
    ) -> (usize, usize, usize, usize) {
        let (w, h) = (self.cloud.width(), self.cloud.height());
        let full = (0, 0, w - 1, h - 1);
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for k in 0..8 {
            let c = Vector3::new(
                if k & 1 == 0 { b.min.x } else { b.max.x },
                if k & 2 == 0 { b.min.y } else { b.max.y },
                if k & 4 == 0 { b.min.z } else { b.max.z },
            );
            let pc = self.camera_from_world * (world_from_hand * Point3::from(c));
            // A box reaching behind the camera could project anywhere.
            let Some(px) = (pc.z > 1e-3).then(|| self.camera.project(&pc)).flatten() else {
                return full;
            };
            lo = (lo.0.min(px.x), lo.1.min(px.y));
            hi = (hi.0.max(px.x), hi.1.max(px.y));
        }
        // Lens distortion moves pixels a little: pad the rectangle.
        let pad = 3.0;
        let clamp = |x: f64, m: usize| x.clamp(0.0, (m - 1) as f64) as usize;
        if hi.0 < -pad || hi.1 < -pad || lo.0 > (w as f64) + pad || lo.1 > (h as f64) + pad {
            return (1, 1, 0, 0);
        }
        (
            clamp((lo.0 - pad).floor(), w),
            clamp((lo.1 - pad).floor(), h),
            clamp((hi.0 + pad).ceil(), w),
            clamp((hi.1 + pad).ceil(), h),
        )
    }

    /// Counts cloud points inside `b` (stopping at `limit`), and those in `target`.
    fn count(
        &self,
        world_from_hand: &Isometry3<f64>,
        b: &HandBox,
        stride: usize,
        limit: usize,
        target: Option<&Mask>,
    ) -> (usize, usize) {
        let (u0, v0, u1, v1) = self.footprint(world_from_hand, b);
        let hand_from_world = world_from_hand.inverse();
        // As a matrix: a rotation matrix times a point is cheaper than a quaternion rotation.
        let rot = hand_from_world.rotation.to_rotation_matrix().into_inner();
        let shift = hand_from_world.translation.vector;
        let w = self.cloud.width();
        let pts = self.cloud.points();
        let (mut n, mut t) = (0, 0);
        let mut v = v0;
        while v <= v1 {
            let mut u = u0;
            while u <= u1 {
                let p = pts[v * w + u];
                if p.x.is_finite() && b.contains(&(rot * p.coords + shift)) {
                    n += 1;
                    if target.is_some_and(|m| m.data()[v * w + u]) {
                        t += 1;
                    }
                    if n >= limit {
                        return (n, t);
                    }
                }
                u += stride;
            }
            v += stride;
        }
        (n, t)
    }
}

fn view<'a>(input: &GraspInput<'a>) -> Result<View<'a>, PerceptionError> {
    let (w, h) = (input.cloud.width(), input.cloud.height());
    if (input.target.width(), input.target.height()) != (w, h) {
        return Err(PerceptionError::Size {
            what: "grasp input (target mask) vs cloud".into(),
            expected: format!("{w}x{h}"),
            got: format!("mask {}x{}", input.target.width(), input.target.height()),
        });
    }
    view_of(
        input.cloud,
        input.camera,
        input.world_from_camera,
        "grasp input",
    )
}

/// The other cameras of `input` as views, in order.
fn other_views<'a>(input: &GraspInput<'a>) -> Result<Vec<View<'a>>, PerceptionError> {
    input
        .others
        .iter()
        .enumerate()
        .map(|(k, o)| {
            view_of(
                o.cloud,
                o.camera,
                o.world_from_camera,
                &format!("grasp input, other camera {k}"),
            )
        })
        .collect()
}

fn view_of<'a>(
    cloud: &'a OrganizedCloud,
    camera: &'a PinholeCamera,
    world_from_camera: Isometry3<f64>,
    what: &str,
) -> Result<View<'a>, PerceptionError> {
    let (w, h) = (cloud.width(), cloud.height());
    if (camera.width as usize, camera.height as usize) != (w, h) {
        return Err(PerceptionError::Size {
            what: format!("{what} (camera vs cloud)"),
            expected: format!("{w}x{h}"),
            got: format!("camera {}x{}", camera.width, camera.height),
        });
    }
    if w == 0 || h == 0 {
        return Err(PerceptionError::Size {
            what: format!("{what} (cloud)"),
            expected: "at least 1x1".into(),
            got: format!("{w}x{h}"),
        });
    }
    Ok(View {
        cloud,
        camera,
        camera_from_world: world_from_camera.inverse(),
    })
}

/// Checks a grasp against every point of the cloud (no subsampling): points inside the gripper's
/// boxes (the other cameras' too), and points inside the closing region.
pub fn check_grasp(
    grasp: &Grasp,
    hand: &PandaHand,
    input: &GraspInput<'_>,
) -> Result<GraspCheck, PerceptionError> {
    let view = view(input)?;
    let others = other_views(input)?;
    let mut collisions = 0;
    for b in hand.collision_boxes(grasp.width) {
        for v in std::iter::once(&view).chain(&others) {
            collisions += v.count(&grasp.world_from_hand, &b, 1, usize::MAX, None).0;
        }
    }
    let (between, target_between) = view.count(
        &grasp.world_from_hand,
        &hand.closing_box(grasp.width),
        1,
        usize::MAX,
        Some(input.target),
    );
    Ok(GraspCheck {
        collisions,
        between,
        target_between,
    })
}

/// Settings of [`AntipodalSampler`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AntipodalSettings {
    /// The gripper.
    pub hand: PandaHand,
    /// Number of seed points drawn from the target.
    pub samples: usize,
    /// Seed of the generator (`Pcg64`).
    pub seed: u64,
    /// Free space added on each side of the object when opening, metres.
    pub clearance: f64,
    /// A grasp needs at least this many target points between the fingers.
    pub min_points_between: usize,
    /// Depths (metres) the TCP is pushed past the object's top, tried deepest first.
    pub depths: Vec<f64>,
    /// Rotations (radians) of the closing axis about the approach, around the local minor axis.
    pub closing_angles: Vec<f64>,
    /// Largest tilt (radians) of the approach from straight down; tilted approaches follow the seed
    /// point's normal.
    pub max_tilt: f64,
    /// Radius (metres) of the neighbourhood used for the local object extent.
    pub neighbourhood: f64,
    /// Pixel stride of the collision checks while sampling (1 = every point).
    pub collision_stride: usize,
    /// At most this many grasps are returned.
    pub max_grasps: usize,
    /// Two grasps closer than this (metres, TCP distance) with closing axes within 20 degrees are
    /// duplicates; the better one is kept.
    pub duplicate_distance: f64,
}

impl Default for AntipodalSettings {
    fn default() -> Self {
        AntipodalSettings {
            hand: PandaHand::default(),
            samples: 80,
            seed: 0,
            clearance: 0.008,
            min_points_between: 20,
            depths: vec![0.025, 0.015, 0.008],
            closing_angles: vec![0.0, 0.5, -0.5],
            // Up to side grasps on vertical faces (a drawer's handle, from the front), with
            // half a degree for the normals' noise; the approach term ranks them below top grasps.
            max_tilt: 90.5f64.to_radians(),
            neighbourhood: 0.06,
            collision_stride: 1,
            max_grasps: 50,
            duplicate_distance: 0.01,
        }
    }
}

impl AntipodalSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        positive("AntipodalSettings::hand.max_opening", self.hand.max_opening)?;
        positive("AntipodalSettings::neighbourhood", self.neighbourhood)?;
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(PerceptionError::InvalidParameter {
                what: "AntipodalSettings::clearance".into(),
                value: self.clearance,
                why: "must be finite and not negative".into(),
            });
        }
        if self.collision_stride == 0 || self.depths.is_empty() || self.closing_angles.is_empty() {
            return Err(PerceptionError::InvalidParameter {
                what: "AntipodalSettings::collision_stride / depths / closing_angles".into(),
                value: self.collision_stride as f64,
                why: "stride must be at least 1 and the lists must not be empty".into(),
            });
        }
        if let Some(d) = self
            .depths
            .iter()
            .chain(&self.closing_angles)
            .find(|d| !d.is_finite())
        {
            return Err(PerceptionError::InvalidParameter {
                what: "AntipodalSettings::depths / closing_angles".into(),
                value: *d,
                why: "must be finite".into(),
            });
        }
        Ok(())
    }
}

/// The default grasp proposer: samples hand poses around seed points of the target, opens just wide
/// enough for the local object extent across the closing axis, and keeps collision-free poses with
/// enough points between the fingers.
///
/// For each seed point: approaches straight down (against `up`) and along the point's inward normal
/// when it is tilted by less than `max_tilt`; closing axes along the minor principal axis of the
/// target's points around the seed (projected across the approach), rotated by `closing_angles`.
/// The two contacts are the outermost target points across the closing axis in the finger slab;
/// the score is
/// `(0.4 * antipodality + 0.3 * fill + 0.3 * approach) * coverage`, times the squared cosine of the
/// closing axis's rotation from the minor axis (a part gripped askew turns in the hand as the
/// fingers square it up), where antipodality is how well the contacts' normals oppose each other
/// along the closing axis (projected across the approach, 1 when both point straight outward), fill
/// is the points between the fingers (saturating at four times `min_points_between`), approach is
/// the cosine between the approach and straight down, and coverage is the fraction of the fingers'
/// width with the target between them (fingers hanging off a part's end hold it by a corner).
#[derive(Debug, Clone, Default)]
pub struct AntipodalSampler {
    /// The settings.
    pub settings: AntipodalSettings,
}

struct Local {
    pts: Vec<(usize, Vector3<f64>)>,
}

fn normal_at(cloud: &OrganizedCloud, i: usize, viewpoint: &Point3<f64>) -> Option<Vector3<f64>> {
    let (w, h) = (cloud.width() as i64, cloud.height() as i64);
    let (u, v) = ((i as i64) % w, (i as i64) / w);
    let centre = cloud.points()[i];
    let mut near = Vec::with_capacity(49);
    for dv in -3..=3i64 {
        for du in -3..=3i64 {
            let (nu, nv) = (u + du, v + dv);
            if nu < 0 || nv < 0 || nu >= w || nv >= h {
                continue;
            }
            let p = cloud.points()[(nv * w + nu) as usize];
            if p.x.is_finite() && (p - centre).norm() < 0.01 {
                near.push(p.coords);
            }
        }
    }
    let n = pca_normal(&near)?;
    Some(if n.dot(&(viewpoint - centre)) < 0.0 {
        -n
    } else {
        n
    })
}

fn frame(approach: &Vector3<f64>, closing_hint: &Vector3<f64>) -> Option<Rotation3<f64>> {
    let z = approach.normalize();
    let y = closing_hint - z * z.dot(closing_hint);
    let len = y.norm();
    if len.is_nan() || len <= 1e-6 {
        return None;
    }
    let y = y / len;
    let x = y.cross(&z);
    Some(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        x, y, z,
    ])))
}

impl AntipodalSampler {
    /// A sampler with validated settings.
    pub fn new(settings: AntipodalSettings) -> Result<AntipodalSampler, PerceptionError> {
        settings.validate()?;
        Ok(AntipodalSampler { settings })
    }

    fn local(&self, input: &GraspInput<'_>, seed: usize, view: &View<'_>) -> Local {
        let cloud = input.cloud;
        let (w, h) = (cloud.width(), cloud.height());
        let p = cloud.points()[seed];
        let depth = (view.camera_from_world * p).z.max(0.05);
        let r =
            ((self.settings.neighbourhood * input.camera.fx / depth).ceil() as usize).clamp(4, 200);
        let stride = (r / 15).max(1);
        let (u, v) = (seed % w, seed / w);
        let mut pts = Vec::new();
        let mut vv = v.saturating_sub(r);
        while vv <= (v + r).min(h - 1) {
            let mut uu = u.saturating_sub(r);
            while uu <= (u + r).min(w - 1) {
                let i = vv * w + uu;
                let q = cloud.points()[i];
                if input.target.data()[i]
                    && q.x.is_finite()
                    && (q - p).norm() < self.settings.neighbourhood
                {
                    pts.push((i, q.coords));
                }
                uu += stride;
            }
            vv += stride;
        }
        Local { pts }
    }
}

impl GraspProposer for AntipodalSampler {
    fn propose(&self, input: &GraspInput<'_>) -> Result<Vec<Grasp>, PerceptionError> {
        let s = &self.settings;
        s.validate()?;
        // The first view's, then the other cameras'.
        let views: Vec<View<'_>> = std::iter::once(view(input)?)
            .chain(other_views(input)?)
            .collect();
        let up_len = input.up.norm();
        if !(up_len.is_finite() && up_len > 1e-9) {
            return Err(PerceptionError::InvalidParameter {
                what: "GraspInput::up".into(),
                value: up_len,
                why: "must be a non-zero finite vector".into(),
            });
        }
        let up = input.up / up_len;
        let viewpoint = Point3::from(input.world_from_camera.translation.vector);
        let pts = input.cloud.points();
        let seeds: Vec<usize> = input
            .target
            .data()
            .iter()
            .enumerate()
            .filter(|(i, t)| **t && pts[*i].x.is_finite())
            .map(|(i, _)| i)
            .collect();
        if seeds.is_empty() {
            return Ok(Vec::new());
        }
        let mut rng = Pcg64::seed_from_u64(s.seed);
        let mut out: Vec<Grasp> = Vec::new();
        for _ in 0..s.samples {
            let seed = seeds[rng.random_range(0..seeds.len())];
            let p = pts[seed].coords;
            let Some(n) = normal_at(input.cloud, seed, &viewpoint) else {
                continue;
            };
            let local = self.local(input, seed, &views[0]);
            if local.pts.len() < 3 {
                continue;
            }
            let mut approaches = vec![-up];
            let tilt = n.dot(&up).clamp(-1.0, 1.0).acos();
            if tilt > 8f64.to_radians() && tilt < s.max_tilt {
                approaches.push(-n);
            }
            for a in &approaches {
                // Minor principal axis of the neighbourhood across the approach.
                let hint = if a.x.abs() < 0.9 {
                    Vector3::x()
                } else {
                    Vector3::y()
                };
                let Some(base) = frame(a, &hint) else {
                    continue;
                };
                let (bx, by) = (base * Vector3::x(), base * Vector3::y());
                let (mut sxx, mut sxy, mut syy, mut mx, mut my) = (0.0, 0.0, 0.0, 0.0, 0.0);
                for (_, q) in &local.pts {
                    let d = q - p;
                    let (x, y) = (d.dot(&bx), d.dot(&by));
                    mx += x;
                    my += y;
                    sxx += x * x;
                    sxy += x * y;
                    syy += y * y;
                }
                let m = local.pts.len() as f64;
                let (mx, my) = (mx / m, my / m);
                let (cxx, cxy, cyy) = (sxx / m - mx * mx, sxy / m - mx * my, syy / m - my * my);
                // Angle of the major axis; the closing axis is perpendicular to it.
                let major = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
                let minor = major + std::f64::consts::FRAC_PI_2;
                for da in &s.closing_angles {
                    let t = minor + da;
                    let hint = bx * t.cos() + by * t.sin();
                    let Some(rot) = frame(a, &hint) else { continue };
                    if let Some(mut g) = self.try_pose(input, &views, &local, &p, &rot, &up) {
                        // Closing askew to the part squares it up between the fingers, turning
                        // it in the hand by the angle: such grasps rank below square ones.
                        g.score *= da.cos().powi(2);
                        out.push(g);
                    }
                }
            }
        }
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        let cos20 = 20f64.to_radians().cos();
        let mut kept: Vec<Grasp> = Vec::new();
        for g in out {
            if kept.len() >= s.max_grasps {
                break;
            }
            let dup = kept.iter().any(|k| {
                (k.centre() - g.centre()).norm() < s.duplicate_distance
                    && k.closing().dot(&g.closing()).abs() > cos20
                    && k.approach().dot(&g.approach()) > cos20
            });
            if !dup {
                kept.push(g);
            }
        }
        Ok(kept)
    }
}

impl AntipodalSampler {
    fn try_pose(
        &self,
        input: &GraspInput<'_>,
        views: &[View<'_>],
        local: &Local,
        p: &Vector3<f64>,
        rot: &Rotation3<f64>,
        up: &Vector3<f64>,
    ) -> Option<Grasp> {
        let s = &self.settings;
        let hand = &s.hand;
        let fw = hand.finger_width / 2.0;
        // Object extent in the finger slab, in the rotated frame centred at the seed, over the
        // depth the fingertips reach past the nearest point (what lies deeper, such as a drawer's
        // front behind its handle, is not between the fingers; the collision checks see it).
        let rt = rot.transpose();
        let top = local
            .pts
            .iter()
            .map(|(_, q)| rt * (q - p))
            .filter(|d| d.x.abs() <= fw)
            .map(|d| d.z)
            .fold(f64::INFINITY, f64::min);
        if !top.is_finite() {
            return None;
        }
        let reach = top + s.depths.iter().copied().fold(0.0, f64::max) + s.clearance;
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, q) in &local.pts {
            let d = rt * (q - p);
            if d.x.abs() <= fw && d.z <= reach {
                ymin = ymin.min(d.y);
                ymax = ymax.max(d.y);
            }
        }
        if !ymin.is_finite() {
            return None;
        }
        let extent = ymax - ymin;
        let width = extent + 2.0 * s.clearance;
        if width > hand.max_opening {
            return None;
        }
        let yc = 0.5 * (ymin + ymax);
        let q = UnitQuaternion::from_rotation_matrix(rot);
        let boxes = hand.collision_boxes(width);
        for depth in &s.depths {
            let tcp = p + rot * Vector3::new(0.0, yc, top + depth);
            let pose = Isometry3::from_parts(Translation3::from(tcp), q);
            let fingers_free = boxes[..2].iter().all(|b| {
                views
                    .iter()
                    .all(|v| v.count(&pose, b, s.collision_stride, 1, None).0 == 0)
            });
            if !fingers_free {
                continue;
            }
            let (between, on_target) = views[0].count(
                &pose,
                &hand.closing_box(width),
                s.collision_stride,
                usize::MAX,
                Some(input.target),
            );
            let on_target = on_target * s.collision_stride * s.collision_stride;
            if on_target < s.min_points_between {
                continue;
            }
            // The palm is large and far from the fingertips: checked last, on every other pixel.
            if views.iter().any(|v| {
                v.count(&pose, &boxes[2], s.collision_stride.max(2), 1, None)
                    .0
                    > 0
            }) {
                continue;
            }
            let _ = between;
            let antipodality = self.antipodality(input, local, &pose, width);
            let fill = (on_target as f64 / (4.0 * s.min_points_between.max(1) as f64)).min(1.0);
            let approach = (-(rot * Vector3::z())).dot(up).max(0.0);
            let coverage = self.coverage(local, &pose, width);
            let score = (0.4 * antipodality + 0.3 * fill + 0.3 * approach) * coverage;
            return Some(Grasp {
                world_from_hand: pose,
                width,
                score,
                object_id: None,
            });
        }
        None
    }

    /// The fraction of the fingers' width (hand x) over which the target lies between them: a
    /// grasp whose fingers hang off a part's end holds it by a corner, with half its pads.
    fn coverage(&self, local: &Local, pose: &Isometry3<f64>, width: f64) -> f64 {
        let closing = self.settings.hand.closing_box(width);
        let fw = self.settings.hand.finger_width / 2.0;
        let inv = pose.inverse();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for (_, q) in &local.pts {
            let d = (inv * Point3::from(*q)).coords;
            if closing.contains(&d) {
                lo = lo.min(d.x);
                hi = hi.max(d.x);
            }
        }
        if hi < lo {
            return 0.0;
        }
        ((hi.min(fw) - lo.max(-fw)) / (2.0 * fw)).clamp(0.0, 1.0)
    }

    /// How well the outermost contacts' normals point outward along the closing axis (0..1).
    fn antipodality(
        &self,
        input: &GraspInput<'_>,
        local: &Local,
        pose: &Isometry3<f64>,
        width: f64,
    ) -> f64 {
        let closing = self.settings.hand.closing_box(width);
        let inv = pose.inverse();
        let mut lo: Option<(f64, usize)> = None;
        let mut hi: Option<(f64, usize)> = None;
        for (i, q) in &local.pts {
            let d = (inv * Point3::from(*q)).coords;
            if !closing.contains(&d) {
                continue;
            }
            if lo.is_none_or(|(y, _)| d.y < y) {
                lo = Some((d.y, *i));
            }
            if hi.is_none_or(|(y, _)| d.y > y) {
                hi = Some((d.y, *i));
            }
        }
        let (Some((_, il)), Some((_, ih))) = (lo, hi) else {
            return 0.0;
        };
        let viewpoint = Point3::from(input.world_from_camera.translation.vector);
        let y = pose.rotation * Vector3::y();
        let z = pose.rotation * Vector3::z();
        let outward = |i: usize, sign: f64| -> f64 {
            normal_at(input.cloud, i, &viewpoint)
                .map(|n| {
                    let across = n - z * z.dot(&n);
                    let len = across.norm();
                    if len < 1e-9 {
                        0.0
                    } else {
                        (sign * across.dot(&y) / len).max(0.0) * len.min(1.0)
                    }
                })
                .unwrap_or(0.0)
        };
        0.5 * (outward(il, -1.0) + outward(ih, 1.0))
    }
}

/// Settings of [`filter_by_mask`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FilterSettings {
    /// Dilate and retry while fewer grasps than this survive (5 in the reference).
    pub min_survivors: usize,
    /// Side of the square dilation kernel (5 in the reference).
    pub dilate: usize,
    /// At most this many dilations.
    pub max_dilations: usize,
}

impl Default for FilterSettings {
    fn default() -> Self {
        FilterSettings {
            min_survivors: 5,
            dilate: 5,
            max_dilations: 10,
        }
    }
}

/// The outcome of [`filter_by_mask`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GraspSelection {
    /// Indices of the grasps whose centre projects inside the (final) mask, best score first.
    pub kept: Vec<usize>,
    /// How many times the mask was dilated.
    pub dilations: usize,
    /// The best surviving grasp, if any survived.
    pub best: Option<usize>,
}

/// Keeps the grasps whose centre projects inside `mask`; while fewer than `min_survivors` survive,
/// the mask is dilated and the test repeated; the highest score wins.
pub fn filter_by_mask(
    grasps: &[Grasp],
    mask: &Mask,
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
    settings: &FilterSettings,
) -> GraspSelection {
    let camera_from_world = world_from_camera.inverse();
    let pixels: Vec<Option<(i64, i64)>> = grasps
        .iter()
        .map(|g| {
            let pc = camera_from_world * g.centre();
            if pc.z <= 0.0 {
                return None;
            }
            camera
                .project(&pc)
                .filter(|px| px.x.is_finite() && px.y.is_finite())
                .map(|px| (px.x.round() as i64, px.y.round() as i64))
        })
        .collect();
    let mut current = mask.clone();
    let mut dilations = 0;
    loop {
        let mut kept: Vec<usize> = (0..grasps.len())
            .filter(|&k| pixels[k].is_some_and(|(u, v)| current.get_signed(u, v)))
            .collect();
        kept.sort_by(|&a, &b| grasps[b].score.total_cmp(&grasps[a].score).then(a.cmp(&b)));
        if kept.len() >= settings.min_survivors
            || dilations >= settings.max_dilations
            || settings.dilate < 2
        {
            let best = kept.first().copied();
            return GraspSelection {
                kept,
                dilations,
                best,
            };
        }
        current = current.dilate(settings.dilate);
        dilations += 1;
    }
}

/// Decodes a GraspNet `GraspGroup` array held in memory (`.npy`, shape `(N, 17)`, float32 or
/// float64, C order): score, width, height, depth, rotation (3x3 row-major, columns x = approach,
/// y = closing), translation (camera frame), object id. Grasps are converted to copa's hand frame
/// (z = approach, y = closing, x = y cross z) in the world; the TCP is placed between the fingertips,
/// `depth` along the approach from GraspNet's grasp point.
pub fn decode_graspnet_npy(
    path: &std::path::Path,
    bytes: &[u8],
    world_from_camera: &Isometry3<f64>,
) -> Result<Vec<Grasp>, PerceptionError> {
    let err = |message: String| PerceptionError::Npy {
        path: path.to_path_buf(),
        message,
    };
    let npy = npyz::NpyFile::new(bytes).map_err(|e| err(format!("not a .npy file: {e}")))?;
    let shape = npy.shape().to_vec();
    let n = match shape.as_slice() {
        [n, 17] => *n,
        [0] => 0,
        other => return Err(err(format!("expected shape (N, 17), got {other:?}"))),
    };
    if npy.order() != npyz::Order::C {
        return Err(err("Fortran-ordered arrays are not supported".into()));
    }
    let item: u64 = match npy.dtype().descr().as_str() {
        "'<f4'" => 4,
        "'<f8'" => 8,
        other => {
            return Err(err(format!(
                "unsupported dtype {other}: expected float32 or float64"
            )));
        }
    };
    let available = bytes.len() as u64;
    if n.checked_mul(17 * item).is_none_or(|need| need > available) {
        return Err(err(format!(
            "shape ({n}, 17) needs more data than the file's {available} bytes"
        )));
    }
    let values: Vec<f64> = if item == 4 {
        npy.into_vec::<f32>()
            .map_err(|e| err(e.to_string()))?
            .into_iter()
            .map(f64::from)
            .collect()
    } else {
        npy.into_vec::<f64>().map_err(|e| err(e.to_string()))?
    };
    if values.len() as u64 != n * 17 {
        return Err(err(format!(
            "shape says {} values, file holds {}",
            n * 17,
            values.len()
        )));
    }
    values
        .chunks_exact(17)
        .enumerate()
        .map(|(k, g)| {
            if let Some(bad) = g.iter().position(|x| !x.is_finite()) {
                return Err(err(format!("grasp {k}: value {bad} is not finite")));
            }
            let r = Matrix3::new(g[4], g[5], g[6], g[7], g[8], g[9], g[10], g[11], g[12]);
            if (r.transpose() * r - Matrix3::identity()).abs().max() > 1e-3 || r.determinant() < 0.0
            {
                return Err(err(format!("grasp {k}: rotation is not a proper rotation")));
            }
            let (width, depth) = (g[1], g[3]);
            if !(0.0..=1.0).contains(&width) || !(-1.0..=1.0).contains(&depth) {
                return Err(err(format!(
                    "grasp {k}: width {width} or depth {depth} out of range"
                )));
            }
            let approach = r.column(0).into_owned();
            let closing = r.column(1).into_owned();
            let x = closing.cross(&approach);
            let hand = Matrix3::from_columns(&[x, closing, approach]);
            let rot = Rotation3::from_matrix(&hand);
            let t = Vector3::new(g[13], g[14], g[15]) + approach * depth;
            let camera_from_hand = Isometry3::from_parts(
                Translation3::from(t),
                UnitQuaternion::from_rotation_matrix(&rot),
            );
            Ok(Grasp {
                world_from_hand: world_from_camera * camera_from_hand,
                width,
                score: g[0],
                object_id: Some(g[16].round() as i64),
            })
        })
        .collect()
}

/// Reads a GraspNet `GraspGroup` `.npy` file; see [`decode_graspnet_npy`].
pub fn read_graspnet_npy(
    path: &std::path::Path,
    world_from_camera: &Isometry3<f64>,
) -> Result<Vec<Grasp>, PerceptionError> {
    let bytes = std::fs::read(path).map_err(|source| PerceptionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_graspnet_npy(path, &bytes, world_from_camera)
}

/// Grasps given up front (imported from GraspNet, say), restricted to those whose centre projects
/// into the target mask, best score first.
#[derive(Debug, Clone, Default)]
pub struct ImportedGrasps {
    /// The grasps, in the world frame.
    pub grasps: Vec<Grasp>,
}

impl GraspProposer for ImportedGrasps {
    fn propose(&self, input: &GraspInput<'_>) -> Result<Vec<Grasp>, PerceptionError> {
        view(input)?;
        let sel = filter_by_mask(
            &self.grasps,
            input.target,
            input.camera,
            &input.world_from_camera,
            &FilterSettings {
                min_survivors: 0,
                ..FilterSettings::default()
            },
        );
        Ok(sel
            .kept
            .into_iter()
            .map(|k| self.grasps[k].clone())
            .collect())
    }
}
