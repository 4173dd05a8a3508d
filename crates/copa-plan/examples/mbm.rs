//! Times the planner on unpacked MotionBenchMaker problems:
//! `cargo run --release -p copa-plan --example mbm -- DIR [FAMILY]` where DIR holds
//! `<family>_panda/sceneNNNN.yaml` and `requestNNNN.yaml`.

use cpu_time::ThreadTime as Instant;

use copa_plan::{Checker, PlannerSettings, RobotCollision, load_request, load_scene, simplify};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(dir) = args.get(1) else {
        eprintln!("usage: mbm DIR [FAMILY]");
        std::process::exit(2);
    };
    let only = args.get(2).filter(|a| !a.is_empty());
    let unclamped = std::env::var_os("MBM_UNCLAMPED_FINGERS").is_some();
    let mut families: Vec<_> = std::fs::read_dir(dir)
        .expect("read dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    families.sort();
    let robot = RobotCollision::panda().expect("panda");
    let mut settings = PlannerSettings::default();
    if let Some(r) = std::env::var("MBM_RANGE").ok().and_then(|r| r.parse().ok()) {
        settings.range = r;
    }
    if let Some(t) = std::env::var("MBM_TIME").ok().and_then(|r| r.parse().ok()) {
        settings.max_time = std::time::Duration::from_secs_f64(t);
    }
    if let Some(r) = std::env::var("MBM_RES").ok().and_then(|r| r.parse().ok()) {
        settings.resolution = r;
    }
    if let Some(n) = std::env::var("MBM_SHORTCUTS")
        .ok()
        .and_then(|r| r.parse().ok())
    {
        settings.shortcut_attempts = n;
    }
    if std::env::var_os("MBM_HALTON").is_some() {
        settings.sampler = copa_plan::Sampler::Halton;
    }
    let mut all = Vec::new();
    let mut all_simp = Vec::new();
    for fam in families {
        let name = fam
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        if only.is_some_and(|o| !name.starts_with(o.as_str())) {
            continue;
        }
        let mut times = Vec::new();
        let mut simp = Vec::new();
        let mut failed = Vec::new();
        for i in 1..=100 {
            let scene = fam.join(format!("scene{i:04}.yaml"));
            let req = fam.join(format!("request{i:04}.yaml"));
            let (Ok(scene), Ok(req)) = (load_scene(&scene), load_request(&req)) else {
                continue;
            };
            let mut robot = robot.clone();
            if let (Some(f), true) = (req.start_value("panda_finger_joint1"), unclamped) {
                robot = robot
                    .with_joint_value_unclamped("panda_finger_joint1", f)
                    .expect("finger");
            }
            let mut checker = Checker::from_scene(&scene, robot.clone()).expect("checker");
            if std::env::var_os("MBM_SAMPLED").is_some() {
                checker.set_motion_check(copa_plan::MotionCheck::Sampled);
            }
            let start = req.start_arm(robot.chain()).expect("start");
            let goals = req.goal_configs(robot.chain()).expect("goals");
            let t0 = Instant::now();
            let r = copa_plan::rrt_connect(&checker, &start, &goals, &settings).expect("plan");
            let dt = t0.elapsed().as_secs_f64() * 1e6;
            if r.solved() {
                times.push(dt);
                let t1 = Instant::now();
                let (short, _) = simplify(&checker, &r.path, &settings);
                simp.push(t1.elapsed().as_secs_f64() * 1e6);
                LEN.with(|l| {
                    let mut l = l.borrow_mut();
                    l.0 += copa_plan::path_length(&short);
                    l.1 += 1;
                    l.2 += short.len();
                });
            } else {
                failed.push(format!("{i}: {}", r.status));
            }
        }
        report(&name, &mut times, &mut simp);
        for f in &failed {
            println!("   failed {f}");
        }
        all.extend(times);
        all_simp.extend(simp);
    }
    report("all", &mut all, &mut all_simp);
    let (sum, n, waypoints) = LEN.with(|l| *l.borrow());
    println!(
        "mean simplified length {:.3}, waypoints {:.2}",
        sum / n.max(1) as f64,
        waypoints as f64 / n.max(1) as f64
    );
}

thread_local! {
    /// Sum of simplified path lengths, their count, and the sum of their waypoints.
    static LEN: std::cell::RefCell<(f64, usize, usize)> =
        const { std::cell::RefCell::new((0.0, 0, 0)) };
}

fn report(name: &str, t: &mut [f64], s: &mut [f64]) {
    t.sort_by(f64::total_cmp);
    s.sort_by(f64::total_cmp);
    let q = |v: &[f64], p: f64| {
        if v.is_empty() {
            0.0
        } else {
            v[((v.len() - 1) as f64 * p).round() as usize]
        }
    };
    let mean = t.iter().sum::<f64>() / t.len().max(1) as f64;
    println!(
        "{name:28} solved {:3}  median {:8.1} us  mean {:8.1} us  p95 {:8.1} us  simplify median {:8.1} us",
        t.len(),
        q(t, 0.5),
        mean,
        q(t, 0.95),
        q(s, 0.5)
    );
}
