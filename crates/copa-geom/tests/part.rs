//! Part modelling on masks rendered from known geometry.

use copa_geom::GeomError;
use copa_geom::camera::PinholeCamera;
use copa_geom::cloud::OrganizedCloud;
use copa_geom::mask::Mask;
use copa_geom::part::{PartElement, PartSettings, PartView, model_part};
use copa_geom::synthetic::{Object, Scene, Shape, look_at, render};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const TABLE: u32 = 1;
const PART: u32 = 2;

fn camera() -> PinholeCamera {
    PinholeCamera::new(640, 480, 600.0, 600.0, 319.5, 239.5).expect("camera")
}

/// A camera 0.7 m above and in front of the table, looking at it obliquely (as a tabletop camera does).
fn view_pose() -> Isometry3<f64> {
    look_at(
        &Point3::new(1.1, 0.15, 0.75),
        &Point3::new(0.5, 0.0, 0.05),
        &Vector3::z(),
    )
}

fn table() -> Object {
    Object {
        shape: Shape::Plane {
            point: Point3::new(0.0, 0.0, 0.05),
            normal: Vector3::z_axis(),
        },
        label: TABLE,
        colour: [120, 160, 120],
    }
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.normalize()
        .dot(&b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

fn model(scene: &Scene, mask_label: u32) -> Result<copa_geom::part::PartModel, GeomError> {
    let cam = camera();
    let pose = view_pose();
    let r = render(scene, &cam, &pose);
    let cloud = OrganizedCloud::from_depth(&r.depth, &cam, &pose).expect("cloud");
    let view = PartView {
        camera: &cam,
        world_from_camera: pose,
        robot_base: Point3::origin(),
    };
    model_part(
        "part",
        &r.mask(mask_label),
        &cloud,
        &view,
        &PartSettings::default(),
    )
}

/// A slender cylinder (a handle) lying on the table at several yaws becomes a vector along its axis.
#[test]
fn slender_cylinder_becomes_a_vector_along_its_axis() {
    for (i, yaw) in [0.0f64, 0.5, 1.2, -0.9, std::f64::consts::FRAC_PI_2]
        .into_iter()
        .enumerate()
    {
        let radius = 0.012;
        let centre = Point3::new(
            0.5 + 0.02 * i as f64,
            -0.05 + 0.03 * i as f64,
            0.05 + radius,
        );
        // Cylinder axis along world (cos yaw, sin yaw, 0): rotate local z onto it.
        let axis = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let rotation =
            UnitQuaternion::rotation_between(&Vector3::z(), &axis).expect("not opposite");
        let pose = Isometry3::from_parts(Translation3::from(centre.coords), rotation);
        let scene = Scene {
            objects: vec![
                table(),
                Object {
                    shape: Shape::Cylinder {
                        pose,
                        radius,
                        half_length: 0.09,
                    },
                    label: PART,
                    colour: [200, 120, 40],
                },
            ],
        };
        let m = model(&scene, PART).expect("modelled");
        assert!(m.aspect_ratio > 3.0, "yaw {yaw}: aspect {}", m.aspect_ratio);
        let PartElement::Vector {
            tail,
            tip,
            direction,
            ..
        } = m.element
        else {
            panic!("yaw {yaw}: expected a vector, got {:?}", m.element);
        };
        let err = angle_deg(&direction, &axis).min(angle_deg(&direction, &-axis));
        assert!(
            err < 2.0,
            "yaw {yaw}: direction off the axis by {err} degrees"
        );
        // Tail nearer the robot base (the origin).
        assert!(tail.coords.norm() < tip.coords.norm());
        // The ends lie near the cylinder, inset from its caps: length about 0.9 * 0.18 m.
        let length = (tip - tail).norm();
        assert!((length - 0.162).abs() < 0.02, "yaw {yaw}: length {length}");
        for end in [tail, tip] {
            let along = (end - centre).dot(&axis);
            let off_axis = ((end - centre) - axis * along).norm();
            assert!(
                off_axis < radius + 0.005,
                "yaw {yaw}: end {end} is {off_axis} m off the axis"
            );
        }
    }
}

/// The top face of a flat box, tilted, becomes a surface within 2 degrees of the face normal.
#[test]
fn box_face_becomes_a_surface_along_its_normal() {
    for (i, (tilt_x, tilt_y)) in [(0.0, 0.0), (0.25, 0.0), (0.0, -0.3), (0.2, 0.2)]
        .into_iter()
        .enumerate()
    {
        let rotation = UnitQuaternion::from_euler_angles(tilt_x, tilt_y, 0.3 * i as f64);
        let centre = Point3::new(0.55, 0.02, 0.2);
        let pose = Isometry3::from_parts(Translation3::from(centre.coords), rotation);
        let scene = Scene {
            objects: vec![
                table(),
                Object {
                    shape: Shape::Cuboid {
                        pose,
                        half_extents: Vector3::new(0.06, 0.05, 0.004),
                    },
                    label: PART,
                    colour: [40, 80, 200],
                },
            ],
        };
        let m = model(&scene, PART).expect("modelled");
        let PartElement::Surface {
            centre: c,
            normal,
            inlier_fraction,
            ..
        } = m.element
        else {
            panic!(
                "tilt ({tilt_x}, {tilt_y}): expected a surface, got {:?}",
                m.element
            );
        };
        let truth = rotation * Vector3::z();
        let err = angle_deg(&normal, &truth);
        assert!(
            err < 2.0,
            "tilt ({tilt_x}, {tilt_y}): normal off by {err} degrees"
        );
        // The normal faces the camera.
        let eye = Point3::from(view_pose().translation.vector);
        assert!(normal.dot(&(eye - c)) > 0.0);
        assert!((c - (centre + truth * 0.004)).norm() < 0.01, "centre {c}");
        assert!(inlier_fraction > 0.8);
    }
}

/// A mask with depth holes still models; one with too few valid points is an error that names the mask
/// and the count.
#[test]
fn depth_holes_and_too_few_points() {
    let cam = camera();
    let pose = view_pose();
    let scene = Scene {
        objects: vec![
            table(),
            Object {
                shape: Shape::Cuboid {
                    pose: Isometry3::translation(0.5, 0.0, 0.1),
                    half_extents: Vector3::new(0.05, 0.05, 0.05),
                },
                label: PART,
                colour: [10, 10, 10],
            },
        ],
    };
    let r = render(&scene, &cam, &pose);
    let mask = r.mask(PART);
    let view = PartView {
        camera: &cam,
        world_from_camera: pose,
        robot_base: Point3::origin(),
    };

    // Knock out all but 10 of the part's readings.
    let mut depth = r.depth.clone();
    let mut kept = 0;
    for (u, v) in mask.pixels() {
        if kept < 10 {
            kept += 1;
        } else {
            depth[v * 640 + u] = f32::NAN;
        }
    }
    let cloud = OrganizedCloud::from_depth(&depth, &cam, &pose).expect("cloud");
    let err = model_part("mug rim", &mask, &cloud, &view, &PartSettings::default())
        .expect_err("too few points");
    let text = err.to_string();
    assert!(text.contains("mug rim") && text.contains("got"), "{text}");
    match err {
        GeomError::TooFewPoints { got, needed, .. } => assert!(got <= 10 && needed == 20),
        other => panic!("unexpected {other:?}"),
    }

    // Every second row missing: still a surface.
    let mut holes = r.depth.clone();
    for v in (0..480).step_by(2) {
        for u in 0..640 {
            holes[v * 640 + u] = f32::NAN;
        }
    }
    let cloud = OrganizedCloud::from_depth(&holes, &cam, &pose).expect("cloud");
    let m = model_part("cube", &mask, &cloud, &view, &PartSettings::default()).expect("model");
    assert_eq!(m.element.kind(), "surface");

    // A mask of the wrong size is an error.
    let small = Mask::new(10, 10);
    assert!(matches!(
        model_part("small", &small, &cloud, &view, &PartSettings::default()),
        Err(GeomError::SizeMismatch { .. })
    ));
}

/// A stick lying along a low camera's line of sight is short in the image (its mask's rectangle
/// is not slender) but long in space: its 3D extent makes it a vector.
#[test]
fn a_foreshortened_stick_is_a_vector_by_its_3d_extent() {
    let cam = camera();
    // 15 cm above the table, looking down the stick's axis from 60 cm away.
    let pose = look_at(
        &Point3::new(1.1, 0.0, 0.2),
        &Point3::new(0.5, 0.0, 0.05),
        &Vector3::z(),
    );
    let radius = 0.01;
    let axis = Vector3::x();
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis).expect("not opposite");
    let stick = Isometry3::from_parts(Translation3::new(0.5, 0.0, 0.05 + radius), rotation);
    let scene = Scene {
        objects: vec![
            table(),
            Object {
                shape: Shape::Cylinder {
                    pose: stick,
                    radius,
                    half_length: 0.075,
                },
                label: PART,
                colour: [200, 120, 40],
            },
        ],
    };
    let r = render(&scene, &cam, &pose);
    let cloud = OrganizedCloud::from_depth(&r.depth, &cam, &pose).expect("cloud");
    let view = PartView {
        camera: &cam,
        world_from_camera: pose,
        robot_base: Point3::origin(),
    };
    let mask = r.mask(PART);
    let m = model_part("stick", &mask, &cloud, &view, &PartSettings::default()).expect("modelled");
    assert!(
        m.aspect_ratio < 3.0,
        "the image alone says surface: aspect {}",
        m.aspect_ratio
    );
    assert!(m.extent_ratio > 4.0, "extent {}", m.extent_ratio);
    let PartElement::Vector { direction, .. } = m.element else {
        panic!("expected a vector, got {:?}", m.element);
    };
    let err = angle_deg(&direction, &axis).min(angle_deg(&direction, &-axis));
    assert!(err < 5.0, "direction off the axis by {err} degrees");

    // Without the 3D criterion (a threshold no extent reaches) it is a surface.
    let only_image = PartSettings {
        extent_threshold: 1e9,
        ..PartSettings::default()
    };
    let s = model_part("stick", &mask, &cloud, &view, &only_image).expect("modelled");
    assert!(
        matches!(s.element, PartElement::Surface { .. }),
        "{:?}",
        s.element
    );
    // A bad threshold is refused.
    let bad = PartSettings {
        extent_threshold: 0.5,
        ..PartSettings::default()
    };
    assert!(model_part("stick", &mask, &cloud, &view, &bad).is_err());
}
