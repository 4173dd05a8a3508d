//! The pipeline end to end on the shipped tabletop capture, with the ground-truth oracle as the
//! model: the grasp lands on the hammer's handle, the solved pose puts the head above the nail,
//! and every stage leaves its image and exchange behind.

use std::path::{Path, PathBuf};

use copa::oracle::{OracleTask, oracle};
use copa::{PipelineSettings, PoseSource, Stage, View, run};
use copa_capture::folder::CaptureFolder;
use copa_geom::part::PartElement;
use copa_perception::import::read_mask_folder;
use copa_perception::segment::Segment;
use copa_vlm::{Blocking, Reply, Scripted};
use nalgebra::{Point3, Vector3};

fn capture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/captures/tabletop")
}

fn view() -> View {
    let capture = CaptureFolder::open(&capture_dir()).expect("shipped capture");
    let name = capture.frames()[0].clone();
    View::from_frame(&capture.load(&name).expect("frame")).expect("view")
}

fn truth() -> Vec<Segment> {
    read_mask_folder(&capture_dir().join("masks")).expect("ground-truth masks")
}

/// Writes a failed run's images next to the test binaries and panics with its exchanges.
fn explain(f: Box<copa::Failure>) -> ! {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pipeline-failure");
    let _ = f.trace.write_images(&dir);
    for x in &f.trace.exchanges {
        eprintln!("--- {} asked; answer:\n{}", x.stage, x.response);
    }
    panic!("pipeline failed: {f} (images in {})", dir.display());
}

fn hammer_task() -> OracleTask {
    OracleTask {
        grasp_part: "hammer_handle".into(),
        task_parts: vec!["hammer_head".into(), "nail".into()],
        constraints: copa::oracle::HAMMER_CONSTRAINTS.into(),
    }
}

/// Runs the pipeline on the example view with the oracle answering for the hammer task.
fn hammer_run(view: &View, settings: &PipelineSettings, instruction: &str) -> copa::Run {
    let vlm = oracle(view, &settings.grasp, truth(), hammer_task()).expect("oracle");
    let vlm = Blocking::new(vlm).expect("runtime");
    run(&vlm, instruction, view, view, settings).unwrap_or_else(|f| explain(f))
}

#[test]
fn hammer_the_nail_end_to_end() {
    let view = view();
    let settings = PipelineSettings::seeded(7);
    let r = hammer_run(&view, &settings, "hammer the nail into the block");

    // For a person to look at: the run's images next to the test binaries.
    r.trace
        .write_images(&Path::new(env!("CARGO_TARGET_TMPDIR")).join("pipeline-hammer"))
        .expect("images written");

    // The grasp is on the handle: its centre projects into the handle's ground-truth mask.
    let handle = truth()
        .into_iter()
        .find(|s| s.name == "hammer_handle")
        .expect("handle mask")
        .mask
        .dilate(5);
    let c = r.grasp.grasp.centre();
    let px = view
        .camera
        .project(&(view.world_from_camera.inverse() * c))
        .expect("grasp in front of the camera");
    assert!(
        handle.get_signed(px.x.round() as i64, px.y.round() as i64),
        "grasp centre {c:?} (pixel {px:?}) is not on the handle"
    );
    assert!(r.grasp.kept >= 1 && r.grasp.candidates.len() >= r.grasp.kept);

    // Two task elements: the hammer head on the grasped object, the nail in the scene.
    assert_eq!(r.motion.elements.len(), 2, "{:?}", r.motion.elements);
    let head = &r.motion.elements[0];
    assert!(head.grasped && !r.motion.elements[1].grasped);

    // The solve moved the head 13 cm above the table and 9 cm from the nail's block, and the
    // hand followed rigidly.
    let report = r.motion.solve.as_ref().expect("constraint mode solves");
    assert!(
        report.loss < 1e-4,
        "loss {} ({:?})",
        report.loss,
        report.status
    );
    let moved = report.transform * head.element.point();
    assert!((moved.z - 0.13).abs() < 1e-3, "head at z {}", moved.z);
    let block = r.motion.elements[1].element.point();
    assert!(
        ((moved - block).norm() - 0.09).abs() < 1e-3,
        "{moved:?} vs {block:?}"
    );
    if let PartElement::Surface { normal, .. } = &head.element {
        let n = report.transform.rotation * normal.into_inner();
        assert!(n.z.abs() > 0.999, "head normal {n:?} not vertical");
    }
    let hand = report.transform * r.grasp.grasp.world_from_hand;
    let p1 = r.motion.steps[0].world_from_hand;
    assert!((hand.translation.vector - p1.translation.vector).norm() < 1e-9);

    // The freedom the constraints leave: turns about the vertical through the head that meet
    // them as well, each moving the head to the same height and distance.
    assert!(!r.motion.alternatives.is_empty());
    let hand0 = r.grasp.grasp.world_from_hand;
    for alt in &r.motion.alternatives {
        let t = alt[0].world_from_hand * hand0.inverse();
        let p = t * head.element.point();
        assert!((p.z - 0.13).abs() < 1e-3, "alternative head at z {}", p.z);
        assert!(((p - block).norm() - 0.09).abs() < 1e-3);
        let moved = (alt[0].world_from_hand.translation.vector - p1.translation.vector).norm();
        assert!(moved > 1e-3, "an alternative equals the solved pose");
    }

    // Poses in order; the action moved the hand 4 cm down.
    let names: Vec<String> = r.poses().into_iter().map(|(n, _, _)| n).collect();
    assert_eq!(names, ["pre-grasp", "grasp", "lift", "P1", "P2"]);
    let poses = r.poses();
    let d = poses[4].1.translation.vector - poses[3].1.translation.vector;
    assert!((d - Vector3::new(0.0, 0.0, -0.04)).norm() < 1e-9, "{d:?}");
    // The pre-grasp pose is 10 cm back along the approach.
    let back = poses[1].1.translation.vector - poses[0].1.translation.vector;
    assert!((back.norm() - 0.10).abs() < 1e-9);
    assert!(back.normalize().dot(&r.grasp.grasp.approach()) > 0.999);

    // Every question was asked once, each stage drew its image.
    let stages: Vec<Stage> = r.trace.exchanges.iter().map(|x| x.stage).collect();
    assert_eq!(
        stages,
        [
            Stage::GraspObject,
            Stage::GraspPart,
            Stage::TaskParts,
            Stage::TaskParts,
            Stage::TaskParts,
            Stage::Constraints
        ]
    );
    let files: Vec<&str> = r.trace.images.iter().map(|i| i.file.as_str()).collect();
    for want in [
        "grasp_objects.png",
        "grasp.png",
        "task_objects.png",
        "constraints_elements.png",
    ] {
        assert!(files.contains(&want), "{want} missing from {files:?}");
    }

    // The plan document reads back.
    let plan = r.plan("world", "images");
    let text = plan.to_json();
    let back = copa_capture::Plan::from_json(Path::new("plan.json"), &text).expect("plan reads");
    assert_eq!(back.poses.len(), 5);
    assert_eq!(back.vlm_exchanges.len(), 6);
    assert_eq!(back.elements.len(), 2);
}

#[test]
fn a_part_the_object_samples_miss_still_gets_a_grasp_proposed_on_it() {
    // One seed point per proposal: on the whole hammer it often lands where no grasp inside the
    // handle comes of it; the proposal on the handle itself then finds one.
    let view = view();
    for seed in 0..11 {
        let mut settings = PipelineSettings::seeded(seed);
        settings.grasp.sampler.samples = 1;
        // Take the part as it is (no dilation to gather survivors).
        settings.grasp.filter.min_survivors = 1;
        settings.grasp.filter.max_dilations = 0;
        let vlm = oracle(&view, &settings.grasp, truth(), hammer_task()).expect("oracle");
        let vlm = Blocking::new(vlm).expect("runtime");
        let mut trace = copa::Trace::default();
        let g =
            copa::task_oriented_grasp(&vlm, "hammer the nail", &view, &settings.grasp, &mut trace)
                .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        let px = view
            .camera
            .project(&(view.world_from_camera.inverse() * g.grasp.centre()))
            .expect("grasp in front of the camera");
        assert!(
            g.part_mask
                .get_signed(px.x.round() as i64, px.y.round() as i64),
            "seed {seed}: grasp centre off the chosen part"
        );
    }
}

#[test]
fn same_seed_same_plan() {
    let view = view();
    let settings = PipelineSettings::seeded(3);
    let once = || hammer_run(&view, &settings, "hammer the nail into the block");
    let (a, b) = (once(), once());
    let pa: Vec<_> = a.poses().into_iter().map(|(_, p, _)| p).collect();
    let pb: Vec<_> = b.poses().into_iter().map(|(_, p, _)| p).collect();
    assert_eq!(pa, pb);
}

#[test]
fn a_mark_that_is_not_drawn_fails_the_object_stage_and_keeps_the_trace() {
    let view = view();
    let vlm = Scripted::new("bad", |_, _| Ok(Reply::text("Object Label: [42]", "bad")));
    let vlm = Blocking::new(vlm).expect("runtime");
    let f = run(
        &vlm,
        "hammer the nail",
        &view,
        &view,
        &PipelineSettings::seeded(0),
    )
    .expect_err("mark 42 is not drawn");
    assert_eq!(f.error.stage(), Stage::GraspObject);
    assert!(f.error.is_provider(), "{}", f.error);
    assert!(f.to_string().contains("grasp-object"), "{f}");
    assert_eq!(f.trace.images.len(), 1, "the object image is kept");
}

#[test]
fn rule_based_poses_need_no_model_after_the_grasp() {
    let view = view();
    let settings = PipelineSettings::seeded(1).with_ablation(true, PoseSource::Rules);
    let r = hammer_run(&view, &settings, "hammer the nail");
    // Only the two grasping questions were asked.
    assert_eq!(r.trace.exchanges.len(), 2);
    // "Hammer": above the target, then down 6 cm.
    assert_eq!(r.motion.steps.len(), 2);
    let d = r.motion.steps[1].world_from_hand.translation.vector
        - r.motion.steps[0].world_from_hand.translation.vector;
    assert!((d.z + 0.06).abs() < 1e-9 && d.xy().norm() < 1e-9, "{d:?}");
    let _ = Point3::<f64>::origin();
}

#[test]
fn the_arm_reaches_every_pose_on_a_checked_trajectory() {
    use copa::{ExecutionSettings, plan_execution};
    use copa_plan::RobotCollision;

    let view = view();
    let settings = PipelineSettings::seeded(7);
    let r = hammer_run(&view, &settings, "hammer the nail into the block");
    let robot = RobotCollision::panda().expect("shipped Panda");
    let exec = plan_execution(&view, &[], &r, &robot, None, &ExecutionSettings::default())
        .unwrap_or_else(|e| panic!("execution planning failed: {e}"));

    // One configuration and one motion per pose, in order.
    let names: Vec<&str> = exec
        .configurations
        .iter()
        .map(|(n, _, _)| n.as_str())
        .collect();
    assert_eq!(names, ["pre-grasp", "grasp", "lift", "P1", "P2"]);
    assert_eq!(exec.motions.len(), 5);
    assert!(!exec.motions[1].holding && exec.motions[2].holding);

    // Each configuration puts the TCP on its pose.
    let tcp = copa_robot::Chain::new(robot.robot(), "panda_link0", "panda_hand_tcp").expect("tcp");
    for ((name, q, _), (_, pose, _)) in exec.configurations.iter().zip(r.poses()) {
        let t = tcp.fk_isometry(q).expect("fk");
        let dp = (t.translation.vector - pose.translation.vector).norm();
        let dr = t.rotation.angle_to(&pose.rotation);
        assert!(dp < 1e-4 && dr < 1e-3, "{name}: {dp} m, {dr} rad off");
    }

    // The joined trajectory starts at the start, ends at the last pose, and its times increase.
    let traj = &exec.trajectory;
    assert_eq!(traj.positions.first(), Some(&exec.start));
    assert_eq!(
        traj.positions.last(),
        exec.configurations.last().map(|c| &c.1)
    );
    assert!(traj.times.windows(2).all(|w| w[1] > w[0]));
    assert_eq!(exec.hand_path.len(), traj.positions.len());
    assert_eq!(exec.alternative, None, "the solved poses are reachable");
    // Joint limits hold at every sample.
    let chain = robot.chain();
    for q in &traj.positions {
        assert!(chain.within_limits(q), "{q:?} outside the limits");
    }

    // The follow-up action (P1 -> P2, "move down") is a straight line of the hand through IK
    // waypoints, timed as one motion, not a planned joint-space segment.
    let line = &exec.motions[4].plan;
    assert_eq!(line.report.iterations, 0, "no search for a straight action");
    assert!(line.path.len() > 3, "{} waypoints", line.path.len());
    let (a, b) = (
        tcp.fk_isometry(&exec.configurations[3].1)
            .expect("fk")
            .translation
            .vector,
        tcp.fk_isometry(&exec.configurations[4].1)
            .expect("fk")
            .translation
            .vector,
    );
    let off_line = |q: &Vec<f64>| {
        let p = tcp.fk_isometry(q).expect("fk").translation.vector;
        let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        (p - (a + (b - a) * t)).norm()
    };
    let samples = &line.trajectory.as_ref().expect("timed").positions;
    let worst = samples.iter().map(off_line).fold(0.0, f64::max);
    assert!(worst < 1e-3, "the hand leaves the line by {worst} m");
    // It does not stop at its waypoints: the speed is zero only at the ends.
    let speeds: Vec<f64> = line
        .trajectory
        .as_ref()
        .expect("timed")
        .velocities
        .iter()
        .map(|v| v.iter().map(|x| x * x).sum::<f64>().sqrt())
        .collect();
    let inner = &speeds[1..speeds.len() - 1];
    assert!(
        inner.iter().all(|v| *v > 1e-6),
        "the motion stops on the way"
    );

    // Without straight actions the same step is planned.
    let planned = plan_execution(
        &view,
        &[],
        &r,
        &robot,
        None,
        &ExecutionSettings {
            straight_actions: false,
            ..ExecutionSettings::default()
        },
    )
    .unwrap_or_else(|e| panic!("execution planning failed: {e}"));
    assert!(planned.motions[4].plan.path.len() < line.path.len());
}

#[test]
fn without_coarse_to_fine_the_parts_are_chosen_on_the_whole_image() {
    let view = view();
    let settings = PipelineSettings::seeded(7).with_ablation(false, PoseSource::Constraints);
    let r = hammer_run(&view, &settings, "hammer the nail into the block");
    // No object questions: one part question for the grasp, one for the task, the constraints.
    let stages: Vec<Stage> = r.trace.exchanges.iter().map(|x| x.stage).collect();
    assert_eq!(
        stages,
        [Stage::GraspPart, Stage::TaskParts, Stage::Constraints]
    );
    let files: Vec<&str> = r.trace.images.iter().map(|i| i.file.as_str()).collect();
    assert!(files.contains(&"grasp_parts_all.png") && files.contains(&"task_parts_all.png"));
    // The same elements come out: the head moves with the hand, the nail's block stays.
    assert_eq!(r.motion.elements.len(), 2);
    assert!(r.motion.elements[0].grasped ^ r.motion.elements[1].grasped);
    let report = r.motion.solve.as_ref().expect("solved");
    assert!(report.loss < 1e-4, "loss {}", report.loss);
}

#[test]
fn an_unreachable_solved_pose_falls_back_to_an_alternative_turn() {
    use copa::{ExecutionSettings, plan_execution};
    use copa_plan::RobotCollision;

    let view = view();
    let settings = PipelineSettings::seeded(7);
    let mut r = hammer_run(&view, &settings, "hammer the nail into the block");
    // Move the solved P1 and P2 two metres away: out of the arm's reach.
    for s in &mut r.motion.steps {
        s.world_from_hand = nalgebra::Translation3::new(2.0, 0.0, 0.0) * s.world_from_hand;
    }
    let robot = RobotCollision::panda().expect("shipped Panda");
    let exec = plan_execution(&view, &[], &r, &robot, None, &ExecutionSettings::default())
        .unwrap_or_else(|e| panic!("execution planning failed: {e}"));
    let i = exec.alternative.expect("an alternative was used");
    assert_eq!(exec.steps, r.motion.alternatives[i]);
    // Without alternatives the same poses are an IK failure naming P1.
    r.motion.alternatives.clear();
    let e = plan_execution(&view, &[], &r, &robot, None, &ExecutionSettings::default())
        .expect_err("unreachable");
    assert_eq!(e.stage(), Stage::Ik);
    assert!(e.to_string().contains("'P1'"), "{e}");
}

/// O1 as a camera sees it after the lift: the hammer's points 10 cm higher, and the pixels of an
/// "arm" (a strip from the image's top edge down to the grasp) that the pipeline is told about.
fn after_lift(view: &View, grasp: &copa::GraspOutcome, up: f64) -> View {
    let hammer = truth()
        .into_iter()
        .filter(|s| s.name.starts_with("hammer"))
        .fold(
            copa_geom::mask::Mask::new(view.cloud.width(), view.cloud.height()),
            |m, s| m.or(&s.mask),
        );
    let points: Vec<Point3<f64>> = view
        .cloud
        .points()
        .iter()
        .zip(hammer.data())
        .map(|(p, &h)| if h { p + Vector3::z() * up } else { *p })
        .collect();
    let mut lifted = view.clone();
    lifted.cloud = copa_geom::cloud::OrganizedCloud::from_points(
        view.cloud.width(),
        view.cloud.height(),
        points,
    )
    .expect("same size");
    let c = view
        .camera
        .project(&(view.world_from_camera.inverse() * grasp.grasp.centre()))
        .expect("grasp in view");
    let (cu, cv) = (c.x.round() as usize, c.y.round() as usize);
    let arm = copa_geom::mask::Mask::from_fn(view.cloud.width(), view.cloud.height(), |u, v| {
        u.abs_diff(cu) <= 6 && v + 3 <= cv
    });
    lifted.ignoring(arm).expect("same size")
}

#[test]
fn a_view_after_the_lift_moves_the_hand_from_where_it_is() {
    use copa::{After, task_aware_motion_after, task_oriented_grasp};

    let view = view();
    let settings = PipelineSettings::seeded(7);
    let vlm =
        Blocking::new(oracle(&view, &settings.grasp, truth(), hammer_task()).expect("oracle"))
            .expect("runtime");
    let mut trace = copa::Trace::default();
    let instruction = "hammer the nail into the block";
    let grasp = task_oriented_grasp(&vlm, instruction, &view, &settings.grasp, &mut trace)
        .unwrap_or_else(|e| panic!("grasp: {e}"));

    let up = 0.10;
    let o1 = after_lift(&view, &grasp, up);
    let lift = nalgebra::Translation3::new(0.0, 0.0, up) * grasp.grasp.world_from_hand;
    let vlm1 = Blocking::new(oracle(&o1, &settings.grasp, truth(), hammer_task()).expect("oracle"))
        .expect("runtime");
    let m = task_aware_motion_after(
        &vlm1,
        instruction,
        &o1,
        &grasp,
        &After::Observed {
            world_from_hand: lift,
        },
        &settings.motion,
        &mut trace,
    )
    .unwrap_or_else(|e| panic!("motion on the view after the lift: {e}"));

    // The held hammer, hovering in the hand, is still an object; its head is read where O1 sees
    // it, 10 cm above where O0 saw it.
    let head = m
        .elements
        .iter()
        .find(|e| e.grasped)
        .expect("a grasped element");
    assert!(
        head.element.point().z > 0.1,
        "head at {:?}",
        head.element.point()
    );
    let report = m.solve.as_ref().expect("solved");
    assert!(report.loss < 1e-4, "loss {}", report.loss);
    let moved = report.transform * head.element.point();
    assert!((moved.z - 0.13).abs() < 1e-3, "head at z {}", moved.z);
    // The hand follows from where it was when O1 was taken, not from the grasp.
    let p1 = m.steps[0].world_from_hand;
    let want = report.transform * lift;
    assert!((p1.translation.vector - want.translation.vector).norm() < 1e-9);

    // The same run from O0 with the grasp applied lands the hand at the same place (the scene is
    // the same; only where the hammer was seen differs).
    let r = hammer_run(&view, &settings, instruction);
    let d = (r.motion.steps[0].world_from_hand.translation.vector - p1.translation.vector).norm();
    assert!(
        d < 0.01,
        "P1 differs by {d} m between O0+grasp and the lifted view"
    );
}

#[test]
fn an_unreachable_grasp_falls_back_to_another_candidate_with_the_motion_moved_to_it() {
    use copa::{ExecutionSettings, plan_execution};
    use copa_plan::RobotCollision;

    let view = view();
    let settings = PipelineSettings::seeded(7);
    let mut r = hammer_run(&view, &settings, "hammer the nail into the block");
    let chosen = r.grasp.chosen;
    let old = r.grasp.grasp.world_from_hand;
    // The chosen candidate two metres away (out of reach), and the motion solved for it.
    let far = nalgebra::Translation3::new(2.0, 0.0, 0.0) * old;
    r.grasp.candidates[chosen].world_from_hand = far;
    r.grasp = r.grasp.with_candidate(chosen).expect("in range");
    r.motion = copa::closed_loop::motion_for_grasp(&r.motion, &old, &far);
    let robot = RobotCollision::panda().expect("shipped Panda");
    let exec = plan_execution(&view, &[], &r, &robot, None, &ExecutionSettings::default())
        .unwrap_or_else(|e| panic!("execution planning failed: {e}"));
    let used = exec.grasp_candidate.expect("planned here");
    assert_ne!(used, chosen);
    let g = exec.grasp.as_deref().expect("the grasp used");
    assert_eq!(g.grasp, r.grasp.candidates[used]);
    // The grasp configuration puts the hand at the candidate used.
    let names: Vec<&str> = exec.configurations.iter().map(|c| c.0.as_str()).collect();
    assert_eq!(names, ["pre-grasp", "grasp", "lift", "P1", "P2"]);
    // P1..PN carry the object as the solved motion did: the object's pose at each step (hand
    // pose times hand-from-object at the grasp) is the same for both grasps.
    let steps = match exec.alternative {
        None => &r.motion.steps,
        Some(i) => &r.motion.alternatives[i],
    };
    for (solved, executed) in steps.iter().zip(&exec.steps) {
        let a = solved.world_from_hand * far.inverse();
        let b = executed.world_from_hand * g.grasp.world_from_hand.inverse();
        assert!((a.to_homogeneous() - b.to_homogeneous()).abs().max() < 1e-9);
    }
}
