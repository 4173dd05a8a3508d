//! Any bytes as a URDF, SRDF, collision-spheres file or STL mesh: an error or a model, never a
//! panic. A URDF that loads is also turned into chains and evaluated.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = copa_robot::mesh::TriMesh::from_stl_bytes(data);
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = copa_robot::Srdf::from_str(text, "fuzz.srdf");
    let _ = copa_robot::CollisionSpheres::from_json_str(text, "fuzz.json");
    let Ok(robot) = copa_robot::Robot::from_urdf_str(text, "fuzz.urdf") else {
        return;
    };
    let zeros = vec![0.0; robot.active_joints().len()];
    let _ = robot.link_poses(&zeros);
    let root = robot.links()[robot.root()].name.clone();
    for link in robot.links().iter().take(8) {
        if let Ok(chain) = copa_robot::Chain::new(&robot, &root, &link.name) {
            let q = chain.mid_limits();
            let _ = chain.fk(&q);
            let _ = chain.jacobian(&q);
            let _ = chain.manipulability(&q);
        }
    }
});
