//! Several cameras: the other cameras' points of a part join its model, so a round handle's axis
//! is found through its middle rather than along the side one camera sees.

use copa::View;
use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::part::{PartElement, PartSettings, PartView, model_part_with};
use copa_geom::synthetic::{Object, Scene, Shape, look_at, render};
use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};

const RADIUS: f64 = 0.02;

fn scene() -> Scene {
    let axis = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, RADIUS),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2),
    );
    Scene {
        objects: vec![
            Object {
                shape: Shape::Plane {
                    point: Point3::origin(),
                    normal: Unit::new_normalize(Vector3::z()),
                },
                label: 1,
                colour: [110, 190, 60],
            },
            Object {
                shape: Shape::Cylinder {
                    pose: axis,
                    radius: RADIUS,
                    half_length: 0.09,
                },
                label: 2,
                colour: [150, 100, 50],
            },
        ],
    }
}

fn view_from(eye: Point3<f64>, name: &str) -> (View, copa_geom::mask::Mask) {
    let camera = PinholeCamera::new(320, 240, 300.0, 300.0, 159.5, 119.5).expect("camera");
    let pose = look_at(&eye, &Point3::new(0.0, 0.0, 0.0), &Vector3::z());
    let r = render(&scene(), &camera, &pose);
    let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).expect("cloud");
    let rgb = image::RgbImage::from_fn(320, 240, |u, v| image::Rgb(r.rgb[(v * 320 + u) as usize]));
    let view = View {
        name: name.into(),
        rgb,
        cloud,
        camera,
        world_from_camera: pose,
        robot: None,
        others: Vec::new(),
    };
    (view, r.mask(2))
}

/// The offset of the modelled vector's middle from the cylinder's true axis (the x axis at
/// height RADIUS): sideways (y) and up (z).
fn axis_error(e: &PartElement) -> (f64, f64) {
    let PartElement::Vector { tail, tip, .. } = e else {
        panic!("a handle is a vector, got {e:?}");
    };
    let mid = Point3::from((tail.coords + tip.coords) / 2.0);
    (mid.y, mid.z - RADIUS)
}

#[test]
fn the_far_camera_moves_a_handles_axis_to_its_middle() {
    let (near, mask) = view_from(Point3::new(0.05, -0.45, 0.4), "near");
    let (far, _) = view_from(Point3::new(-0.05, 0.45, 0.4), "far");
    let info = PartView {
        camera: &near.camera,
        world_from_camera: near.world_from_camera,
        robot_base: Point3::origin(),
    };
    let settings = PartSettings::default();
    let alone =
        model_part_with("handle", &mask, &near.cloud, &info, &settings, &[]).expect("one camera");
    assert!(
        near.fused_points(&mask, 0.015, None, 0.0).is_empty(),
        "no other camera"
    );

    let fused_view = near.clone().with_others(vec![far]);
    let up = Vector3::z();
    let extra = fused_view.fused_points(&mask, 0.015, Some((&up, 0.0)), 0.008);
    assert!(
        extra.len() > 200,
        "{} points from the far camera",
        extra.len()
    );
    // They are the cylinder's: on its surface, and on the far side (y > 0 mostly).
    for p in &extra {
        let r = Vector3::new(0.0, p.y, p.z - RADIUS).norm();
        assert!(
            (r - RADIUS).abs() < 0.004 && p.x.abs() < 0.095,
            "{p:?} is not on the handle"
        );
    }
    assert!(extra.iter().filter(|p| p.y > 0.0).count() * 10 > extra.len() * 8);
    let both = model_part_with("handle", &mask, &near.cloud, &info, &settings, &extra)
        .expect("two cameras");

    // One camera puts the axis on the side it sees, toward itself (y < 0); the far camera's
    // points bring it back to the middle sideways. Both look down, so both see the top: the
    // line stays somewhat high.
    let ((y1, z1), (y2, z2)) = (axis_error(&alone.element), axis_error(&both.element));
    eprintln!("one camera: y {y1:.4} z {z1:.4}; two: y {y2:.4} z {z2:.4}");
    assert!(y1 < -0.006, "one camera: {y1} m sideways");
    assert!(y2.abs() < 0.3 * y1.abs(), "fused {y2} m sideways vs {y1} m");
    assert!(
        y2.hypot(z2) < y1.hypot(z1),
        "fused is farther from the axis"
    );
}
