//! Any bytes as the collision spheres of a robot (`copa plan --spheres`, Python's
//! `PlanningRobot.from_urdf`): the spheres file is parsed and, when it parses, put on the shipped
//! Panda's URDF and chain, and checkers built on it in a small and a large world test a
//! configuration and a motion: an error or an answer, never a panic.
#![no_main]

use std::sync::OnceLock;

use copa_plan::{Checker, RobotCollision, World};
use copa_robot::{Chain, CollisionSpheres, Robot};
use libfuzzer_sys::fuzz_target;

const PANDA_URDF: &str = include_str!("../../fixtures/robots/panda/panda.urdf");

fn panda() -> &'static (Robot, Chain) {
    static PANDA: OnceLock<(Robot, Chain)> = OnceLock::new();
    PANDA.get_or_init(|| {
        let robot = Robot::from_urdf_str(PANDA_URDF, "panda.urdf").expect("shipped URDF");
        let chain = Chain::new(&robot, "panda_link0", "panda_hand").expect("shipped chain");
        (robot, chain)
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(spheres) = CollisionSpheres::from_json_str(text, "fuzz.json") else {
        return;
    };
    let (robot, chain) = panda();
    let Ok(model) = RobotCollision::new(robot.clone(), chain.clone(), spheres, None) else {
        return;
    };
    // A world of one ball (scanned flat) and one of a hundred (scanned by the hierarchy).
    let mut one = World::new();
    let _ = one.add_sphere("ball", nalgebra::Point3::new(0.4, 0.0, 0.4), 0.1);
    let mut many = World::new();
    for k in 0..100 {
        let at = nalgebra::Point3::new(
            0.2 + 0.05 * f64::from(k % 10),
            0.0,
            0.05 * f64::from(k / 10),
        );
        let _ = many.add_sphere(&format!("ball{k}"), at, 0.02);
    }
    for world in [one, many] {
        let checker = Checker::new(world, model.clone());
        let q = chain.mid_limits();
        let _ = checker.is_valid(&q);
        let _ = checker.check(&q);
        let mut b = q.clone();
        b[0] += 1.0;
        let _ = checker.motion_valid(&q, &b);
    }
});
