//! One camera view prepared for the pipeline: colour image, world-frame cloud, camera and pose.

use copa_capture::folder::CameraFrame;
use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::mask::Mask;
use nalgebra::{Isometry3, Point3};

use crate::error::{PipelineError, Stage};

/// A camera view: what every stage looks at.
#[derive(Debug, Clone)]
pub struct View {
    /// The camera's name (or the frame's).
    pub name: String,
    /// Colour image, registered to the cloud.
    pub rgb: image::RgbImage,
    /// Organised world-frame cloud, one point per pixel (NaN without a depth reading).
    pub cloud: OrganizedCloud,
    /// Intrinsics.
    pub camera: PinholeCamera,
    /// The camera's pose in the world (robot base) frame.
    pub world_from_camera: Isometry3<f64>,
    /// Pixels of the robot itself, left out of every stage (see [`View::ignoring`]).
    pub robot: Option<Mask>,
    /// Further cameras of the same moment, whose points join this view's where a part is
    /// modelled (see [`View::fused_points`]).
    pub others: Vec<View>,
}

impl View {
    /// A view of one capture frame.
    ///
    /// # Errors
    /// [`PipelineError::Input`] when the colour image does not match the depth size or the depth
    /// cannot be turned into a cloud.
    pub fn from_frame(frame: &CameraFrame) -> Result<View, PipelineError> {
        let bad = |message: String| PipelineError::Input {
            stage: Stage::Observe,
            message,
        };
        let rgb = copa_perception::to_rgb_image(&frame.rgb).ok_or_else(|| {
            bad(format!(
                "frame '{}': the colour image's buffer does not match its size",
                frame.name
            ))
        })?;
        let cloud = frame
            .cloud()
            .map_err(|e| bad(format!("frame '{}': {e}", frame.name)))?;
        if (rgb.width() as usize, rgb.height() as usize) != (cloud.width(), cloud.height()) {
            return Err(bad(format!(
                "frame '{}': colour is {}x{} but depth is {}x{}",
                frame.name,
                rgb.width(),
                rgb.height(),
                cloud.width(),
                cloud.height()
            )));
        }
        Ok(View {
            name: frame.name.clone(),
            rgb,
            cloud,
            camera: frame.camera,
            world_from_camera: frame.world_from_camera,
            robot: None,
            others: Vec::new(),
        })
    }

    /// The view with `others` as further cameras of the same moment.
    #[must_use]
    pub fn with_others(mut self, others: Vec<View>) -> View {
        self.others = others;
        self
    }

    /// The points the other cameras see of what `mask` covers in this view: points of theirs
    /// that project into the mask, lie on or behind the surface this camera sees there (the far
    /// side of the part), within `margin` of the box around this view's points of the mask, and
    /// more than `min_height` above `table` (a plane `n . p + d = 0` with `n` up) when given.
    #[must_use]
    pub fn fused_points(
        &self,
        mask: &Mask,
        margin: f64,
        table: Option<(&nalgebra::Vector3<f64>, f64)>,
        min_height: f64,
    ) -> Vec<Point3<f64>> {
        if self.others.is_empty()
            || (mask.width(), mask.height()) != (self.cloud.width(), self.cloud.height())
        {
            return Vec::new();
        }
        let w = self.cloud.width();
        let own: Vec<Point3<f64>> = mask
            .pixels()
            .filter_map(|(u, v)| self.cloud.points().get(v * w + u).copied())
            .filter(copa_geom::cloud::is_finite)
            .collect();
        let Some(first) = own.first() else {
            return Vec::new();
        };
        let (mut lo, mut hi) = (first.coords, first.coords);
        for p in &own {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        let pad = nalgebra::Vector3::repeat(margin);
        let (lo, hi) = (lo - pad, hi + pad);
        let camera_from_world = self.world_from_camera.inverse();
        let tolerance = 0.005;
        let mut out = Vec::new();
        for other in &self.others {
            for p in other.cloud.points() {
                if !copa_geom::cloud::is_finite(p)
                    || p.coords
                        .iter()
                        .zip(lo.iter().zip(hi.iter()))
                        .any(|(c, (l, h))| c < l || c > h)
                {
                    continue;
                }
                if let Some((n, d)) = table
                    && n.dot(&p.coords) + d <= min_height
                {
                    continue;
                }
                let c = camera_from_world * p;
                let Some(px) = self.camera.project(&c) else {
                    continue;
                };
                let (u, v) = (px.x.round(), px.y.round());
                if u < 0.0 || v < 0.0 || u as usize >= w || v as usize >= self.cloud.height() {
                    continue;
                }
                let (u, v) = (u as usize, v as usize);
                if !mask.get(u, v) {
                    continue;
                }
                // On or behind this camera's surface at that pixel.
                let surface = self.cloud.points()[v * w + u];
                if copa_geom::cloud::is_finite(&surface) {
                    let seen = (camera_from_world * surface).z;
                    if c.z < seen - tolerance {
                        continue;
                    }
                }
                out.push(*p);
            }
        }
        out
    }

    /// The view with the robot's own pixels left out: a view taken after the grasp sees the arm
    /// and the object in its hand. Those pixels lose their points (so they are neither objects
    /// nor obstacles), count as table for the segmenter's enclosure test, and an object next to
    /// them counts as held up (see
    /// [`ObjectSegmenter::segment_scene_held`](copa_perception::segment::ObjectSegmenter::segment_scene_held)).
    /// Calling it again adds to the pixels left out.
    ///
    /// # Errors
    /// [`PipelineError::Input`] when the mask is not the view's size.
    pub fn ignoring(mut self, robot: Mask) -> Result<View, PipelineError> {
        let (w, h) = (self.cloud.width(), self.cloud.height());
        if (robot.width(), robot.height()) != (w, h) {
            return Err(PipelineError::Input {
                stage: Stage::Observe,
                message: format!(
                    "view '{}': the robot mask is {}x{} but the view is {w}x{h}",
                    self.name,
                    robot.width(),
                    robot.height()
                ),
            });
        }
        let robot = match self.robot.take() {
            Some(old) => old.or(&robot),
            None => robot,
        };
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        let points: Vec<Point3<f64>> = self
            .cloud
            .points()
            .iter()
            .zip(robot.data())
            .map(|(p, &r)| if r { nan } else { *p })
            .collect();
        self.cloud =
            OrganizedCloud::from_points(w, h, points).map_err(|e| PipelineError::Input {
                stage: Stage::Observe,
                message: format!("view '{}': {e}", self.name),
            })?;
        self.robot = Some(robot);
        Ok(self)
    }

    /// The camera centre in the world.
    #[must_use]
    pub fn viewpoint(&self) -> Point3<f64> {
        Point3::from(self.world_from_camera.translation.vector)
    }

    /// The segmenters' input for this view, optionally restricted to a region.
    #[must_use]
    pub fn input<'a>(
        &'a self,
        region: Option<&'a copa_geom::mask::Mask>,
    ) -> copa_perception::segment::SceneInput<'a> {
        copa_perception::segment::SceneInput {
            rgb: &self.rgb,
            cloud: &self.cloud,
            viewpoint: self.viewpoint(),
            region,
        }
    }
}
