//! The real gqcnn PrimeSense clutter frames from the shared data: the board plane by RANSAC and the
//! flashlight body as a vector. Skips with a printed reason when the shared data is absent.

use copa_capture::folder::CaptureFolder;
use copa_capture::images::read_mask;
use copa_geom::fit::{RansacSettings, ransac_plane};
use copa_geom::part::{PartElement, PartSettings, PartView, model_part};
use copa_tests::{largest_component, mask_in_box, shared_dir};
use nalgebra::{Point3, Vector3};

fn capture(test: &str) -> Option<CaptureFolder> {
    let dir = shared_dir(test)?.join("data/captures/gqcnn-primesense-clutter");
    Some(CaptureFolder::open(&dir).expect("the shared capture opens"))
}

#[test]
fn ransac_finds_the_board_plane_in_every_frame() {
    let Some(capture) = capture("ransac_finds_the_board_plane_in_every_frame") else {
        return;
    };
    assert_eq!(capture.frames(), ["0", "1", "2", "3", "4"]);
    for name in capture.frames() {
        let frame = capture.load(name).expect("frame loads");
        let cloud = frame.cloud().expect("cloud");
        let points = cloud.valid_points();
        assert!(
            points.len() > 250_000,
            "frame {name}: {} valid points",
            points.len()
        );
        let fit = ransac_plane(
            &points,
            &RansacSettings {
                seed: 7,
                ..RansacSettings::table()
            },
        )
        .expect("plane");
        let mut normal = fit.plane.normal.into_inner();
        if normal.z < 0.0 {
            normal = -normal;
        }
        let tilt = normal.angle(&Vector3::z()).to_degrees();
        let centroid = fit
            .inliers
            .iter()
            .map(|&i| points[i].coords)
            .sum::<Vector3<f64>>()
            / fit.inliers.len() as f64;
        let z = fit.plane.project(&Point3::from(centroid)).z;
        println!(
            "frame {name}: board z = {z:.4} m, normal tilt {tilt:.2} deg, {} inliers of {}, rms {:.4} m",
            fit.inliers.len(),
            points.len(),
            fit.rms
        );
        assert!((z - 0.160).abs() <= 0.005, "frame {name}: board at z = {z}");
        assert!(tilt <= 2.0, "frame {name}: normal {tilt} degrees from +z");
        assert!(fit.inliers.len() > points.len() / 3);
    }
}

#[test]
fn flashlight_body_is_a_vector() {
    let Some(capture) = capture("flashlight_body_is_a_vector") else {
        return;
    };
    let frame = capture.load("0").expect("frame 0");
    let cloud = frame.cloud().expect("cloud");
    let objects = read_mask(&capture.dir().join("segmask_0.png")).expect("segmask");
    // The flashlight body in frame 0 lies inside this box; the pill bottle that pokes into it is a
    // separate component.
    let body = largest_component(&mask_in_box(&objects, (270, 108), (370, 165)));
    assert!(body.count() > 1500, "body mask has {} pixels", body.count());
    let view = PartView {
        camera: &frame.camera,
        world_from_camera: frame.world_from_camera,
        robot_base: Point3::origin(),
    };
    let model = model_part(
        "flashlight body",
        &body,
        &cloud,
        &view,
        &PartSettings::default(),
    )
    .expect("modelled");
    println!("{model:?}");
    assert!(
        model.aspect_ratio > 3.0,
        "aspect ratio {}",
        model.aspect_ratio
    );
    let PartElement::Vector {
        tail,
        tip,
        direction,
        tail_pixel,
        tip_pixel,
    } = model.element
    else {
        panic!("expected a vector, got {:?}", model.element);
    };
    // The flashlight lies on the board: the vector is nearly horizontal and just above the board.
    assert!(direction.z.abs() < 0.2, "direction {direction:?}");
    for end in [tail, tip] {
        assert!((0.16..0.23).contains(&end.z), "end {end} not on the board");
    }
    let length = (tip - tail).norm();
    assert!((0.07..0.16).contains(&length), "length {length}");
    // In the image the body runs from lower left to upper right; both ends lie on the body.
    for px in [tail_pixel, tip_pixel] {
        let (u, v) = (px.x.round() as usize, px.y.round() as usize);
        assert!(body.dilate(3).get(u, v), "end pixel {px} is off the body");
    }
    assert!(tail.coords.norm() < tip.coords.norm());
}
