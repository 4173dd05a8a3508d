//! Writes the small MCAP fixtures copa's tests read: a ROS 2 capture and a Foxglove plan scene.
//!
//! `cargo run -p copa-capture --example mcap_fixtures -- fixtures/captures`
//!
//! The frame is 16x12, fx = fy = 20, cx = 7.5, cy = 5.5; colour (u * 16, v * 20, 200 - u - v);
//! depth 0.6 + 0.01 u metres, none at (0, 0); the camera 0.8 m above the world origin looking down.

use std::path::PathBuf;

use copa_capture::folder::CameraFrame;
use copa_capture::images::RgbImage;
use copa_capture::mcap_out::{
    FoxgloveWriteOptions, FoxgloveWriter, Ros2CaptureWriter, Ros2WriteOptions,
};
use copa_capture::messages::JointStateMsg;
use copa_capture::plan::{
    Element, ElementKind, Grasp, GraspPlan, JointTrajectory, Plan, PlanPose, Pose, TrajectoryPoint,
};
use copa_geom::camera::PinholeCamera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// The fixture frame.
pub fn frame() -> CameraFrame {
    let (w, h) = (16usize, 12usize);
    let mut data = Vec::new();
    let mut depth = Vec::new();
    for v in 0..h {
        for u in 0..w {
            data.extend([(u * 16) as u8, (v * 20) as u8, (200 - u - v) as u8]);
            depth.push(if u == 0 && v == 0 {
                f32::NAN
            } else {
                0.6 + 0.01 * u as f32
            });
        }
    }
    CameraFrame {
        name: "0".into(),
        rgb: RgbImage {
            width: w,
            height: h,
            data,
        },
        depth,
        camera: PinholeCamera::new(16, 12, 20.0, 20.0, 7.5, 5.5).expect("valid camera"),
        world_from_camera: Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.8),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
        ),
    }
}

/// A plan with one of everything.
pub fn plan() -> Plan {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let grasp = |x: f64, score: f64| Grasp {
        pose: Pose::from_isometry(&Isometry3::from_parts(Translation3::new(x, 0.0, 0.1), down)),
        width: 0.04,
        score,
    };
    let mut plan = Plan::new("put the block on the book", "world");
    plan.grasp = Some(GraspPlan {
        chosen: grasp(0.0, 0.9),
        object: Some("block".into()),
        part: Some("block".into()),
        candidates: vec![grasp(0.0, 0.9), grasp(0.05, 0.5)],
    });
    plan.poses.push(PlanPose {
        name: "P1".into(),
        pose: Pose::from_isometry(&Isometry3::from_parts(
            Translation3::new(0.1, 0.1, 0.2),
            down,
        )),
    });
    plan.elements.push(Element {
        name: "block_top".into(),
        kind: ElementKind::Surface,
        point: [0.0, 0.0, 0.05],
        direction: [0.0, 0.0, 1.0],
        length: Some(0.05),
    });
    plan.elements.push(Element {
        name: "pen".into(),
        kind: ElementKind::Vector,
        point: [0.1, 0.0, 0.02],
        direction: [1.0, 0.0, 0.0],
        length: Some(0.12),
    });
    plan.trajectory = Some(JointTrajectory {
        joint_names: vec!["j1".into(), "j2".into()],
        points: (0..3)
            .map(|i| TrajectoryPoint {
                time_s: i as f64 * 0.5,
                positions: vec![0.1 * i as f64, -0.2],
                velocities: Vec::new(),
                hand_position: Some([0.05 * i as f64, 0.05 * i as f64, 0.2]),
            })
            .collect(),
    });
    plan
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(std::env::args().nth(1).ok_or("usage: mcap_fixtures DIR")?);
    std::fs::create_dir_all(&dir)?;
    let f = frame();
    let t0 = 1_700_000_000_000_000_000;
    let mut ros =
        Ros2CaptureWriter::create(&dir.join("ros2_copa.mcap"), Ros2WriteOptions::default())?;
    for i in 0..2u64 {
        ros.write_frame("camera", t0 + i * 100_000_000, &f)?;
        ros.write_joint_state(&JointStateMsg {
            stamp_ns: t0 + i * 100_000_000,
            name: vec!["j1".into(), "j2".into()],
            position: vec![0.5, -0.5],
            ..JointStateMsg::default()
        })?;
    }
    ros.finish()?;
    let mut fx = FoxgloveWriter::create(
        &dir.join("foxglove_plan_copa.mcap"),
        FoxgloveWriteOptions {
            cloud_stride: 1,
            ..FoxgloveWriteOptions::default()
        },
    )?;
    fx.write_camera("camera", t0, &f)?;
    fx.write_plan(t0, &plan())?;
    fx.finish()?;
    Ok(())
}
