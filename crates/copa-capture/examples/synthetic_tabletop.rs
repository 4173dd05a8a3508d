//! Renders the shipped example capture `fixtures/captures/tabletop`: a table with a hammer (handle
//! and head), a nail standing in a wooden block, and a book, seen by one camera across the table.
//!
//! `cargo run -p copa-capture --example synthetic_tabletop -- OUT_DIR`
//!
//! Ground truth, world frame (robot base, z up, metres): table top z = 0; hammer handle axis from
//! (0.40, -0.20, 0.013) toward (0.40 + 0.22 cos 0.5, -0.20 + 0.22 sin 0.5, 0.013); nail axis
//! vertical through (0.62, 0.12) from z = 0.04 to z = 0.09; book top face z = 0.03.

use std::path::PathBuf;

use copa_capture::folder::{CameraFrame, write_frame, write_mask};
use copa_capture::images::RgbImage;
use copa_geom::camera::PinholeCamera;
use copa_geom::synthetic::{Object, Scene, Shape, look_at, render};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .ok_or("usage: synthetic_tabletop OUT_DIR")?,
    );
    let yaw: f64 = 0.5;
    let axis = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let handle_start = Point3::new(0.40, -0.20, 0.013);
    let handle_centre = handle_start + axis * 0.11;
    let lying = UnitQuaternion::rotation_between(&Vector3::z(), &axis).ok_or("axis")?;
    let head_centre = handle_start + axis * 0.23;
    let head_rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let objects = vec![
        Object {
            shape: Shape::Plane {
                point: Point3::origin(),
                normal: Vector3::z_axis(),
            },
            label: 1,
            colour: [170, 150, 120],
        },
        Object {
            shape: Shape::Cylinder {
                pose: Isometry3::from_parts(Translation3::from(handle_centre.coords), lying),
                radius: 0.013,
                half_length: 0.11,
            },
            label: 2,
            colour: [190, 120, 50],
        },
        Object {
            shape: Shape::Cuboid {
                pose: Isometry3::from_parts(
                    Translation3::new(head_centre.x, head_centre.y, 0.018),
                    head_rotation,
                ),
                half_extents: Vector3::new(0.018, 0.055, 0.018),
            },
            label: 3,
            colour: [90, 90, 100],
        },
        Object {
            shape: Shape::Cylinder {
                pose: Isometry3::translation(0.62, 0.12, 0.065),
                radius: 0.004,
                half_length: 0.025,
            },
            label: 4,
            colour: [200, 200, 210],
        },
        Object {
            shape: Shape::Cuboid {
                pose: Isometry3::translation(0.62, 0.12, 0.02),
                half_extents: Vector3::new(0.04, 0.04, 0.02),
            },
            label: 5,
            colour: [150, 100, 60],
        },
        Object {
            shape: Shape::Cuboid {
                pose: Isometry3::from_parts(
                    Translation3::new(0.42, 0.17, 0.015),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.3),
                ),
                half_extents: Vector3::new(0.10, 0.07, 0.015),
            },
            label: 6,
            colour: [40, 90, 170],
        },
    ];
    let scene = Scene { objects };
    let camera = PinholeCamera::new(640, 480, 600.0, 600.0, 319.5, 239.5)?;
    let world_from_camera = look_at(
        &Point3::new(1.05, 0.0, 0.62),
        &Point3::new(0.5, 0.0, 0.0),
        &Vector3::z(),
    );
    let r = render(&scene, &camera, &world_from_camera);
    let frame = CameraFrame {
        name: "0".into(),
        rgb: RgbImage {
            width: r.width,
            height: r.height,
            data: r.rgb.iter().flatten().copied().collect(),
        },
        depth: r.depth.clone(),
        camera,
        world_from_camera,
    };
    write_frame(&out, &frame, &["0".to_string()])?;
    let masks = out.join("masks");
    std::fs::create_dir_all(&masks)?;
    for (label, name) in [
        (2, "hammer_handle"),
        (3, "hammer_head"),
        (4, "nail"),
        (5, "block"),
        (6, "book"),
    ] {
        write_mask(&masks.join(format!("{name}.png")), &r.mask(label))?;
    }
    println!("wrote {}", out.display());
    Ok(())
}
