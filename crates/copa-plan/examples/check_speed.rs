//! Times `Checker::is_valid` on random configurations of one MotionBenchMaker scene:
//! `cargo run --release -p copa-plan --example check_speed -- SCENE.yaml`.

use std::time::Instant;

use copa_plan::{Checker, RobotCollision, load_scene};
use rand::SeedableRng;

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: check_speed SCENE.yaml");
        std::process::exit(2);
    };
    let scene = load_scene(&path).expect("scene");
    let robot = RobotCollision::panda().expect("panda");
    let chain = robot.chain().clone();
    let checker = Checker::from_scene(&scene, robot).expect("checker");
    println!("self pairs: {}", checker.self_pairs().len());
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
    let qs: Vec<Vec<f64>> = (0..100_000)
        .map(|_| chain.random_configuration(&mut rng))
        .collect();
    let t0 = Instant::now();
    let valid = qs.iter().filter(|q| checker.is_valid(q)).count();
    let dt = t0.elapsed().as_secs_f64() / qs.len() as f64;
    println!(
        "is_valid: {:.0} ns per call, {valid} of {} valid",
        dt * 1e9,
        qs.len()
    );
    let t0 = Instant::now();
    let mut poses = vec![nalgebra::IsometryMatrix3::identity(); chain.link_names().len()];
    for q in &qs {
        chain.link_poses_into(q, &mut poses).expect("fk");
    }
    let dt = t0.elapsed().as_secs_f64() / qs.len() as f64;
    println!("link_poses_into: {:.0} ns per call", dt * 1e9);
}
