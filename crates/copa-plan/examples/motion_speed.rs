//! Times `Checker::motion_valid` on random one-radian motions from valid configurations.
use std::time::Instant;

use copa_plan::{Checker, RobotCollision, load_scene};
use rand::{Rng, SeedableRng};

fn main() {
    let path = std::env::args().nth(1).expect("scene");
    let len: f64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let scene = load_scene(&path).expect("scene");
    let robot = RobotCollision::panda().expect("panda");
    let chain = robot.chain().clone();
    let checker = Checker::from_scene(&scene, robot).expect("checker");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
    let mut pairs = Vec::new();
    while pairs.len() < 20000 {
        let a: Vec<f64> = chain.random_configuration(&mut rng);
        if !checker.is_valid(&a) {
            continue;
        }
        let d: Vec<f64> = (0..7).map(|_| rng.random::<f64>() - 0.5).collect();
        let n = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        let b: Vec<f64> = a
            .iter()
            .zip(&d)
            .enumerate()
            .map(|(i, (x, y))| (x + y / n * len).clamp(chain.lower()[i], chain.upper()[i]))
            .collect();
        pairs.push((a, b));
    }
    let t0 = Instant::now();
    let mut ok = 0;
    for _ in 0..3 {
        for (a, b) in &pairs {
            if checker.motion_valid(a, b) {
                ok += 1;
            }
        }
    }
    let dt = t0.elapsed().as_secs_f64() / (3 * pairs.len()) as f64;
    println!(
        "motion_valid len {len}: {:.2} us per call, {} of {} valid",
        dt * 1e6,
        ok / 3,
        pairs.len()
    );
    let t0 = Instant::now();
    let mut ok = 0;
    for _ in 0..3 {
        for (a, _) in &pairs {
            if checker.is_valid(a) {
                ok += 1;
            }
        }
    }
    let dt = t0.elapsed().as_secs_f64() / (3 * pairs.len()) as f64;
    println!("is_valid on valid: {:.0} ns per call ({ok})", dt * 1e9);
}
