//! copa-robot: the robot model of copa. It reads a URDF (and SRDF) description and gives:
//!
//! - [`Robot`]: the tree of links and joints (revolute, continuous, prismatic, fixed, mimic), with
//!   clear errors for malformed files, missing or duplicate links, loops and unsupported joints;
//! - [`Chain`]: the serial chain between a chosen base and tip link, with allocation-free forward
//!   kinematics of the tip and of every link, the geometric Jacobian and the manipulability;
//! - [`IkSolver`]: inverse kinematics for a full pose (damped least squares with joint limits and
//!   seeded random restarts within a time or try budget), returning an [`IkReport`];
//! - [`fit`]: fitting conservative spheres to link meshes (`copa robot fit-collision`), with the
//!   excess (how far the spheres reach beyond the mesh) measured densely and bounded;
//! - [`CollisionSpheres`] and [`SelfCollision`]: the fitted spheres per link and a self-collision
//!   check that honours the SRDF's disabled pairs ([`Srdf`]).
//!
//! The project's own Panda description is in `fixtures/robots/panda/` of the repository
//! (`panda.urdf`, `panda.srdf`, and `collision_spheres.json` fitted to Franka's collision meshes).
//!
//! ## Conventions
//! - SI units: metres, radians, seconds.
//! - Every pose of a [`Chain`] is in the chain's **base link frame** (the world frame when the base
//!   is the robot's root): [`Chain::fk`] returns `base_from_tip`.
//! - Jacobian rows are ordered `(omega, v)` like copa-geom's SE(3) tangents: column `i` holds the
//!   angular velocity of the tip and the linear velocity of the tip frame's origin, both in the base
//!   frame, per unit velocity of joint `i`. This is the Jacobian of a left perturbation of
//!   `base_from_tip` at the tip's origin: `T(q + dq) ~= (exp(J dq) at the tip origin) * T(q)`.
//! - Joint vectors of a chain hold one value per active joint on the chain (moving, not a mimic),
//!   base first; mimic joints follow `multiplier * q + offset`.
//! - IK rotation error is the angle of `R_target R^T`; position error is the distance of the tip
//!   origins. Randomness (IK restarts) comes from a seed in the settings. IK time budgets run on
//!   wall-clock time by default and on the thread's CPU time with [`BudgetClock::ThreadCpu`] (as in
//!   [`IkSettings::trac_ik_protocol`]).
//! - Collision spheres are in their link's frame; the shipped Panda set reaches at most 2.5 mm
//!   beyond Franka's collision meshes at the fine level (25 mm at the coarse level).
//!
//! ## Example
//! ```
//! use copa_robot::{Chain, IkSettings, IkSolver, Robot};
//!
//! let urdf = r#"<robot name="arm">
//!   <link name="base"/> <link name="upper"/> <link name="tool"/>
//!   <joint name="shoulder" type="revolute">
//!     <parent link="base"/> <child link="upper"/> <origin xyz="0 0 0.3"/> <axis xyz="0 0 1"/>
//!     <limit lower="-3" upper="3" effort="10" velocity="2"/>
//!   </joint>
//!   <joint name="tool_mount" type="fixed">
//!     <parent link="upper"/> <child link="tool"/> <origin xyz="0.5 0 0"/>
//!   </joint>
//! </robot>"#;
//! let robot = Robot::from_urdf_str(urdf, "arm.urdf")?;
//! let chain = Chain::new(&robot, "base", "tool")?;
//! let tip = chain.fk(&[std::f64::consts::FRAC_PI_2])?;
//! assert!((tip.translation.vector - nalgebra::Vector3::new(0.0, 0.5, 0.3)).norm() < 1e-12);
//! let jac = chain.jacobian(&[0.0])?; // rows (omega, v)
//! assert!((jac[(2, 0)] - 1.0).abs() < 1e-12 && (jac[(4, 0)] - 0.5).abs() < 1e-12);
//!
//! // IK for a full pose (here one the arm can reach), within 1e-5 m and 1e-5 rad.
//! let mut ik = IkSolver::new(chain.clone(), IkSettings::tries(20))?;
//! let report = ik.solve(&chain.fk(&[1.0])?, &[0.0])?;
//! assert!(report.converged() && (report.q[0] - 1.0).abs() < 1e-4);
//! # Ok::<(), copa_robot::RobotError>(())
//! ```

#![warn(missing_docs)]

mod chain;
pub mod collision;
mod error;
pub mod fit;
mod ik;
pub mod mesh;
mod model;
mod sample;
mod srdf;
mod trig;

pub use chain::Chain;
pub use collision::{
    CollisionSpheres, Contact, LinkSpheres, SelfCollision, SelfCollisionReport, Sphere,
};
pub use error::{Result, RobotError};
pub use ik::{BudgetClock, IkMode, IkReport, IkSettings, IkSolver, IkStatus};
pub use model::{CollisionElement, Joint, JointKind, JointLimits, Link, Mimic, Robot, Shape};
pub use srdf::{DisabledPair, Group, GroupState, Srdf};
pub use trig::{LANES as SIN_COS_LANES, sin_cos, sin_cos_lanes};
