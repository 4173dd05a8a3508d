//! The collision world: named objects made of boxes, spheres, cylinders, capsules, triangle
//! meshes and voxelised point clouds, with a bounding-volume hierarchy as the broad phase.
//!
//! Every shape is kept twice: as a parry shape (the exact geometry, for
//! [`World::intersects_shape`]) and as a compact f32 primitive for the sphere queries of the
//! robot check. A sphere query is exact for boxes, spheres, cylinders and capsules (closed-form
//! distance of a point to the solid) and uses parry for meshes; radii are padded by
//! [`SPHERE_PAD`] so that f32 rounding can only add contacts, never remove them.

use std::collections::BTreeSet;
use std::ops::ControlFlow;

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::math::Isometry as PIso;
use parry3d::shape::{Ball, Capsule, Cuboid, Cylinder, Shape, SharedShape, TriMesh};

use crate::convert::{Pose32, aabb_arrays, p32, parry_from_iso, pose32_from_iso};
use crate::error::{PlanError, Result};
use crate::moveit::{Scene, ShapeSpec};

/// Padding added to every sphere radius in the fast tests (metres): it covers the rounding of
/// f32 arithmetic over a workspace of a few metres, so the fast answer is never "free" where the
/// exact one is "in contact".
pub const SPHERE_PAD: f32 = 1e-5;

/// Leaves of the hierarchy hold at most this many obstacles.
const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone, Copy)]
pub(crate) enum Prim {
    /// An axis-aligned box (voxels).
    Aabb {
        lo: [f32; 3],
        hi: [f32; 3],
    },
    /// An oriented box: `inv` maps world points into the box frame.
    Box {
        inv: Pose32,
        half: [f32; 3],
    },
    Sphere {
        c: [f32; 3],
        r: f32,
    },
    /// A cylinder about the local z axis.
    Cylinder {
        inv: Pose32,
        r: f32,
        hh: f32,
    },
    /// A capsule between two points.
    Capsule {
        a: [f32; 3],
        b: [f32; 3],
        r: f32,
    },
    /// A mesh, tested with parry (the index into `exact`).
    Mesh {
        exact: u32,
    },
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Obstacle {
    pub object: u32,
    /// Index into `World::exact`.
    pub exact: u32,
    pub prim: Prim,
    pub lo: [f32; 3],
    pub hi: [f32; 3],
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// First item of a leaf, or the left child of an inner node (the right one follows it).
    first: u32,
    /// Items of a leaf; 0 for an inner node.
    count: u32,
}

/// A collision world in the robot's base frame (metres).
///
/// Objects have string ids; an object may hold several shapes (adding a shape with an existing
/// id extends that object).
#[derive(Clone, Default)]
pub struct World {
    ids: Vec<String>,
    /// Every shape in insertion order.
    items: Vec<Obstacle>,
    /// The exact parry geometry, `(world_from_shape, shape)`, indexed by `Obstacle::exact`.
    exact: Vec<(PIso<f32>, SharedShape)>,
    /// `items` in hierarchy order.
    sorted: Vec<Obstacle>,
    nodes: Vec<Node>,
    /// For worlds of at most [`FLAT`] shapes, the bounding boxes of `sorted` in blocks of
    /// [`FLAT_LANES`], lane by lane (`[lo x, lo y, lo z, hi x, hi y, hi z]`), scanned whole
    /// instead of walking the hierarchy; empty for larger worlds.
    flat: Vec<[[f32; FLAT_LANES]; 6]>,
}

/// Worlds of at most this many shapes are scanned flat (see `World::flat`).
const FLAT: usize = 64;

/// Shapes per block of the flat scan.
const FLAT_LANES: usize = 8;

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("objects", &self.ids)
            .field("shapes", &self.items.len())
            .field("nodes", &self.nodes.len())
            .finish()
    }
}

fn finite_pos(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

fn rotate_extent(pose: &Pose32, half: [f32; 3]) -> [f32; 3] {
    let mut e = [0.0f32; 3];
    for (i, ei) in e.iter_mut().enumerate() {
        *ei = pose.r[i][0].abs() * half[0]
            + pose.r[i][1].abs() * half[1]
            + pose.r[i][2].abs() * half[2];
    }
    e
}

impl World {
    /// An empty world.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The world of a MoveIt scene: every collision object with its id (attached objects are
    /// not part of the world; see [`crate::Checker::from_scene`]).
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for an unusable shape.
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        let mut w = Self::new();
        for o in &scene.objects {
            for (pose, shape) in &o.shapes {
                w.push_shape(&o.id, pose, shape)?;
            }
        }
        w.rebuild();
        Ok(w)
    }

    /// The object ids, in the order they were first added.
    #[must_use]
    pub fn object_ids(&self) -> &[String] {
        &self.ids
    }

    /// The number of shapes (a voxelised cloud counts one per voxel).
    #[must_use]
    pub fn shape_count(&self) -> usize {
        self.items.len()
    }

    /// Whether the world has no shapes.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Adds a shape to object `id`, posed by `world_from_shape`.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for non-finite or negative sizes or a broken mesh.
    pub fn add_shape(
        &mut self,
        id: &str,
        world_from_shape: &Isometry3<f64>,
        shape: &ShapeSpec,
    ) -> Result<()> {
        self.push_shape(id, world_from_shape, shape)?;
        self.rebuild();
        Ok(())
    }

    /// Adds a box with the given half extents.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for non-finite or negative sizes.
    pub fn add_box(
        &mut self,
        id: &str,
        world_from_box: &Isometry3<f64>,
        half_extents: Vector3<f64>,
    ) -> Result<()> {
        self.add_shape(id, world_from_box, &ShapeSpec::Box { half_extents })
    }

    /// Adds a sphere.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for a non-finite centre or radius.
    pub fn add_sphere(&mut self, id: &str, center: Point3<f64>, radius: f64) -> Result<()> {
        self.add_shape(
            id,
            &Isometry3::translation(center.x, center.y, center.z),
            &ShapeSpec::Sphere { radius },
        )
    }

    /// Adds a cylinder about the local z axis.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for non-finite or negative sizes.
    pub fn add_cylinder(
        &mut self,
        id: &str,
        world_from_cylinder: &Isometry3<f64>,
        radius: f64,
        half_height: f64,
    ) -> Result<()> {
        self.add_shape(
            id,
            world_from_cylinder,
            &ShapeSpec::Cylinder {
                radius,
                half_height,
            },
        )
    }

    /// Adds a capsule about the local z axis.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for non-finite or negative sizes.
    pub fn add_capsule(
        &mut self,
        id: &str,
        world_from_capsule: &Isometry3<f64>,
        radius: f64,
        half_height: f64,
    ) -> Result<()> {
        self.add_shape(
            id,
            world_from_capsule,
            &ShapeSpec::Capsule {
                radius,
                half_height,
            },
        )
    }

    /// Adds a triangle mesh (a surface).
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for non-finite vertices, indices out of range or no triangles.
    pub fn add_trimesh(
        &mut self,
        id: &str,
        world_from_mesh: &Isometry3<f64>,
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<()> {
        self.add_shape(
            id,
            world_from_mesh,
            &ShapeSpec::TriMesh {
                vertices,
                triangles,
            },
        )
    }

    /// Adds a point cloud (world frame) as the occupied cubes of a voxel grid with side
    /// `voxel_size`; non-finite points are skipped. Returns the number of voxels.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] when `voxel_size` is not positive and finite.
    pub fn add_point_cloud(
        &mut self,
        id: &str,
        points: &[Point3<f64>],
        voxel_size: f64,
    ) -> Result<usize> {
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(PlanError::BadShape {
                object: id.to_owned(),
                message: format!("voxel size {voxel_size} is not positive"),
            });
        }
        let cells: BTreeSet<[i64; 3]> = points
            .iter()
            .filter(|p| p.coords.iter().all(|x| x.is_finite()))
            .map(|p| {
                [
                    (p.x / voxel_size).floor() as i64,
                    (p.y / voxel_size).floor() as i64,
                    (p.z / voxel_size).floor() as i64,
                ]
            })
            .collect();
        let object = self.object_index(id);
        let h = (voxel_size * 0.5) as f32;
        let cube = SharedShape::new(Cuboid::new(Vector3::repeat(h)));
        for c in &cells {
            let centre = Point3::new(
                (c[0] as f64 + 0.5) * voxel_size,
                (c[1] as f64 + 0.5) * voxel_size,
                (c[2] as f64 + 0.5) * voxel_size,
            );
            let cc = p32(&centre);
            let lo = [cc[0] - h, cc[1] - h, cc[2] - h];
            let hi = [cc[0] + h, cc[1] + h, cc[2] + h];
            let exact = self.exact.len() as u32;
            self.exact.push((
                parry_from_iso(&Isometry3::translation(centre.x, centre.y, centre.z)),
                cube.clone(),
            ));
            self.items.push(Obstacle {
                object,
                exact,
                prim: Prim::Aabb { lo, hi },
                lo,
                hi,
            });
        }
        self.rebuild();
        Ok(cells.len())
    }

    fn object_index(&mut self, id: &str) -> u32 {
        if let Some(i) = self.ids.iter().position(|x| x == id) {
            return i as u32;
        }
        self.ids.push(id.to_owned());
        (self.ids.len() - 1) as u32
    }

    fn push_shape(&mut self, id: &str, pose: &Isometry3<f64>, shape: &ShapeSpec) -> Result<()> {
        let bad = |message: String| PlanError::BadShape {
            object: id.to_owned(),
            message,
        };
        if !(pose.translation.vector.iter().all(|x| x.is_finite())
            && pose.rotation.coords.iter().all(|x| x.is_finite()))
        {
            return Err(bad("pose is not finite".into()));
        }
        let p32pose = pose32_from_iso(pose);
        let piso = parry_from_iso(pose);
        let (prim, shared): (Prim, SharedShape) = match shape {
            ShapeSpec::Box { half_extents } => {
                if !half_extents.iter().all(|&x| finite_pos(x)) {
                    return Err(bad(format!("box half extents {half_extents:?}")));
                }
                let half = [
                    half_extents.x as f32,
                    half_extents.y as f32,
                    half_extents.z as f32,
                ];
                (
                    Prim::Box {
                        inv: p32pose.inverse(),
                        half,
                    },
                    SharedShape::new(Cuboid::new(half_extents.cast::<f32>())),
                )
            }
            ShapeSpec::Sphere { radius } => {
                if !finite_pos(*radius) {
                    return Err(bad(format!("sphere radius {radius}")));
                }
                (
                    Prim::Sphere {
                        c: p32pose.t,
                        r: *radius as f32,
                    },
                    SharedShape::new(Ball::new(*radius as f32)),
                )
            }
            ShapeSpec::Cylinder {
                radius,
                half_height,
            } => {
                if !(finite_pos(*radius) && finite_pos(*half_height)) {
                    return Err(bad(format!(
                        "cylinder radius {radius}, half height {half_height}"
                    )));
                }
                (
                    Prim::Cylinder {
                        inv: p32pose.inverse(),
                        r: *radius as f32,
                        hh: *half_height as f32,
                    },
                    SharedShape::new(Cylinder::new(*half_height as f32, *radius as f32)),
                )
            }
            ShapeSpec::Capsule {
                radius,
                half_height,
            } => {
                if !(finite_pos(*radius) && finite_pos(*half_height)) {
                    return Err(bad(format!(
                        "capsule radius {radius}, half height {half_height}"
                    )));
                }
                let a = pose * Point3::new(0.0, 0.0, -half_height);
                let b = pose * Point3::new(0.0, 0.0, *half_height);
                (
                    Prim::Capsule {
                        a: p32(&a),
                        b: p32(&b),
                        r: *radius as f32,
                    },
                    SharedShape::new(Capsule::new_z(*half_height as f32, *radius as f32)),
                )
            }
            ShapeSpec::TriMesh {
                vertices,
                triangles,
            } => {
                if triangles.is_empty() {
                    return Err(bad("mesh has no triangles".into()));
                }
                if !vertices
                    .iter()
                    .all(|v| v.coords.iter().all(|x| x.is_finite()))
                {
                    return Err(bad("mesh vertex is not finite".into()));
                }
                if let Some(t) = triangles
                    .iter()
                    .find(|t| t.iter().any(|&i| i as usize >= vertices.len()))
                {
                    return Err(bad(format!(
                        "triangle {t:?} indexes beyond {} vertices",
                        vertices.len()
                    )));
                }
                let verts = vertices.iter().map(|v| v.cast::<f32>()).collect();
                let mesh = TriMesh::new(verts, triangles.clone())
                    .map_err(|e| bad(format!("mesh: {e}")))?;
                (
                    Prim::Mesh {
                        exact: self.exact.len() as u32,
                    },
                    SharedShape::new(mesh),
                )
            }
        };
        // parry's cylinder axis is y; ours is z.
        let exact_pose = if matches!(shape, ShapeSpec::Cylinder { .. }) {
            piso * PIso::rotation(Vector3::x() * std::f32::consts::FRAC_PI_2)
        } else {
            piso
        };
        let (lo, hi) = match &prim {
            Prim::Box { half, .. } => {
                let e = rotate_extent(&p32pose, *half);
                let c = p32pose.t;
                (
                    [c[0] - e[0], c[1] - e[1], c[2] - e[2]],
                    [c[0] + e[0], c[1] + e[1], c[2] + e[2]],
                )
            }
            _ => aabb_arrays(&shared.compute_aabb(&exact_pose)),
        };
        let object = self.object_index(id);
        let exact = self.exact.len() as u32;
        self.exact.push((exact_pose, shared));
        self.items.push(Obstacle {
            object,
            exact,
            prim,
            lo,
            hi,
        });
        Ok(())
    }

    /// Rebuilds the hierarchy over every shape (median split on the longest axis).
    fn rebuild(&mut self) {
        self.sorted = self.items.clone();
        self.nodes.clear();
        self.flat.clear();
        if self.sorted.is_empty() {
            return;
        }
        self.nodes.push(Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            first: 0,
            count: 0,
        });
        let n = self.sorted.len();
        self.build(0, 0, n);
        if n <= FLAT {
            for chunk in self.sorted.chunks(FLAT_LANES) {
                // Unused lanes: a box far from everything.
                let mut block = [[FAR; FLAT_LANES]; 6];
                for (k, o) in chunk.iter().enumerate() {
                    for a in 0..3 {
                        block[a][k] = o.lo[a];
                        block[3 + a][k] = o.hi[a];
                    }
                }
                self.flat.push(block);
            }
        }
    }

    fn build(&mut self, node: usize, start: usize, end: usize) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for o in &self.sorted[start..end] {
            for k in 0..3 {
                lo[k] = lo[k].min(o.lo[k]);
                hi[k] = hi[k].max(o.hi[k]);
            }
        }
        self.nodes[node].lo = lo;
        self.nodes[node].hi = hi;
        if end - start <= LEAF_SIZE {
            self.nodes[node].first = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = start + (end - start) / 2;
        self.sorted[start..end].select_nth_unstable_by(mid - start, |a, b| {
            (a.lo[axis] + a.hi[axis]).total_cmp(&(b.lo[axis] + b.hi[axis]))
        });
        let left = self.nodes.len();
        let blank = Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            first: 0,
            count: 0,
        };
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[node].first = left as u32;
        self.nodes[node].count = 0;
        self.build(left, start, mid);
        self.build(left + 1, mid, end);
    }

    /// Calls `hit` with the hierarchy-order index of every shape (not skipped) that touches the
    /// sphere `c`, `r` (padded by [`SPHERE_PAD`]), until it breaks. Returns false when the
    /// hierarchy is deeper than the traversal stack, so that callers can answer conservatively.
    #[inline]
    fn touching(
        &self,
        c: [f32; 3],
        r: f32,
        skip: impl Fn(u32) -> bool,
        mut hit: impl FnMut(usize) -> ControlFlow<()>,
    ) -> bool {
        if self.nodes.is_empty() {
            return true;
        }
        let r = r + SPHERE_PAD;
        let r2 = r * r;
        if !self.flat.is_empty() {
            // Every bounding box at once, block by block; the shapes whose box the sphere
            // reaches, in order, get the exact test.
            for (b, block) in self.flat.iter().enumerate() {
                let mut mask = 0u32;
                // Lane by lane over six arrays, so that it runs as vector instructions.
                #[allow(clippy::needless_range_loop)]
                for k in 0..FLAT_LANES {
                    let mut d2 = 0.0;
                    for a in 0..3 {
                        let d = (block[a][k] - c[a]).max(0.0).max(c[a] - block[3 + a][k]);
                        d2 += d * d;
                    }
                    mask |= u32::from(d2 <= r2) << k;
                }
                while mask != 0 {
                    let i = b * FLAT_LANES + mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    // The last block's unused lanes (a far box) touch only a sphere that
                    // reaches everywhere; the lanes go up, so none after is a shape either.
                    let Some(o) = self.sorted.get(i) else {
                        break;
                    };
                    if !skip(o.object) && self.prim_hit(&o.prim, c, r, r2) && hit(i).is_break() {
                        return true;
                    }
                }
            }
            return true;
        }
        let mut stack = [0u32; 64];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if box_dist2(c, node.lo, node.hi) > r2 {
                continue;
            }
            if node.count == 0 {
                if top + 2 > stack.len() {
                    return false;
                }
                stack[top] = node.first;
                stack[top + 1] = node.first + 1;
                top += 2;
                continue;
            }
            let first = node.first as usize;
            for (k, o) in self.sorted[first..first + node.count as usize]
                .iter()
                .enumerate()
            {
                if box_dist2(c, o.lo, o.hi) <= r2
                    && !skip(o.object)
                    && self.prim_hit(&o.prim, c, r, r2)
                    && hit(first + k).is_break()
                {
                    return true;
                }
            }
        }
        true
    }

    /// The first object (its index) whose shapes touch the sphere, skipping objects for which
    /// `skip` says true. The radius is padded by [`SPHERE_PAD`].
    #[inline]
    pub(crate) fn sphere_hit(
        &self,
        c: [f32; 3],
        r: f32,
        skip: impl Fn(u32) -> bool,
    ) -> Option<u32> {
        let mut found = None;
        let walked = self.touching(c, r, &skip, |i| {
            found = Some(self.sorted[i].object);
            ControlFlow::Break(())
        });
        if !walked {
            // Deeper than the stack: test every shape, never answering free by mistake.
            let r = r + SPHERE_PAD;
            return self
                .sorted
                .iter()
                .find(|o| !skip(o.object) && self.prim_hit(&o.prim, c, r, r * r))
                .map(|o| o.object);
        }
        found
    }

    /// Collects into `out` the hierarchy-order indices of the shapes (not skipped) that touch
    /// the sphere; returns how many there are, which may exceed `out.len()` (then `out` holds
    /// only the first ones and the caller must fall back to [`World::sphere_hit`]).
    #[inline]
    pub(crate) fn collect(
        &self,
        c: [f32; 3],
        r: f32,
        skip: impl Fn(u32) -> bool,
        out: &mut [u32],
    ) -> usize {
        let mut n = 0;
        let walked = self.touching(c, r, skip, |i| {
            if n < out.len() {
                out[n] = i as u32;
            }
            n += 1;
            ControlFlow::Continue(())
        });
        // Deeper than the stack: report an overflow so the caller falls back.
        if walked { n } else { out.len() + 1 }
    }

    /// The candidates (hierarchy-order indices) among `cands` that touch the sphere, into `out`
    /// (which must be at least as long as `cands`); returns how many.
    #[inline]
    pub(crate) fn filter(&self, cands: &[u32], c: [f32; 3], r: f32, out: &mut [u32]) -> usize {
        let r = r + SPHERE_PAD;
        let r2 = r * r;
        let mut n = 0;
        for &i in cands {
            let o = &self.sorted[i as usize];
            if box_dist2(c, o.lo, o.hi) <= r2 && self.prim_hit(&o.prim, c, r, r2) {
                out[n] = i;
                n += 1;
            }
        }
        n
    }

    /// The object of the first candidate that touches the sphere.
    #[inline]
    pub(crate) fn hit_among(&self, cands: &[u32], c: [f32; 3], r: f32) -> Option<u32> {
        let r = r + SPHERE_PAD;
        let r2 = r * r;
        for &i in cands {
            let o = &self.sorted[i as usize];
            if box_dist2(c, o.lo, o.hi) <= r2 && self.prim_hit(&o.prim, c, r, r2) {
                return Some(o.object);
            }
        }
        None
    }

    /// The object of the first candidate that touches one of the spheres of `batch` (each
    /// radius padded by [`SPHERE_PAD`]): [`World::hit_among`] for a group of spheres at once,
    /// each shape tested against every lane in one pass with the same arithmetic as
    /// [`World::prim_hit`], so the answer is "free" exactly when every sphere's is.
    #[inline]
    pub(crate) fn batch_hit_among(&self, cands: &[u32], batch: &SphereBatch) -> Option<u32> {
        let mut r = [0.0f32; BATCH];
        let mut r2 = [0.0f32; BATCH];
        for k in 0..BATCH {
            r[k] = batch.r[k] + SPHERE_PAD;
            r2[k] = r[k] * r[k];
        }
        let (x, y, z) = (&batch.x, &batch.y, &batch.z);
        for &i in cands {
            let o = &self.sorted[i as usize];
            let hit = match o.prim {
                Prim::Aabb { lo, hi } => {
                    let mut any = false;
                    for k in 0..BATCH {
                        let d2 = box_dist2([x[k], y[k], z[k]], lo, hi);
                        any |= d2 <= r2[k];
                    }
                    any
                }
                Prim::Box { inv, half } => {
                    let mut any = false;
                    for k in 0..BATCH {
                        let p = inv.apply([x[k], y[k], z[k]]);
                        let mut d2 = 0.0;
                        for a in 0..3 {
                            let d = (p[a].abs() - half[a]).max(0.0);
                            d2 += d * d;
                        }
                        any |= d2 <= r2[k];
                    }
                    any
                }
                Prim::Sphere { c: sc, r: rs } => {
                    let mut any = false;
                    for k in 0..BATCH {
                        let d = [x[k] - sc[0], y[k] - sc[1], z[k] - sc[2]];
                        let rr = r[k] + rs;
                        any |= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= rr * rr;
                    }
                    any
                }
                Prim::Cylinder { inv, r: rc, hh } => {
                    let mut any = false;
                    for k in 0..BATCH {
                        let p = inv.apply([x[k], y[k], z[k]]);
                        let radial = (p[0] * p[0] + p[1] * p[1]).sqrt();
                        let dr = (radial - rc).max(0.0);
                        let dz = (p[2].abs() - hh).max(0.0);
                        any |= dr * dr + dz * dz <= r2[k];
                    }
                    any
                }
                Prim::Capsule { .. } | Prim::Mesh { .. } => (0..batch.n).any(|k| {
                    let c = [x[k], y[k], z[k]];
                    box_dist2(c, o.lo, o.hi) <= r2[k] && self.prim_hit(&o.prim, c, r[k], r2[k])
                }),
            };
            if hit {
                return Some(o.object);
            }
        }
        None
    }

    /// Which of `L` spheres (lanes of `x`, `y`, `z`, `r`; radii padded by [`SPHERE_PAD`])
    /// touch the shape at hierarchy-order index `i`: bit `k` for lane `k`, set exactly when
    /// [`World::filter`] would keep the shape for that sphere (the same bounding-box test and
    /// closed forms, lane by lane so that the compiler vectorises them).
    #[inline(always)]
    pub(crate) fn lanes_touching<const L: usize>(
        &self,
        i: u32,
        x: &[f32; L],
        y: &[f32; L],
        z: &[f32; L],
        r: &[f32; L],
    ) -> u64 {
        let o = &self.sorted[i as usize];
        let mut rp = [0.0f32; L];
        let mut r2 = [0.0f32; L];
        let mut hit = [false; L];
        for k in 0..L {
            rp[k] = r[k] + SPHERE_PAD;
            r2[k] = rp[k] * rp[k];
            hit[k] = box_dist2([x[k], y[k], z[k]], o.lo, o.hi) <= r2[k];
        }
        // No sphere near the shape's bounding box: none touches the shape.
        if !hit.contains(&true) {
            return 0;
        }
        match o.prim {
            Prim::Aabb { lo, hi } => {
                for k in 0..L {
                    hit[k] &= box_dist2([x[k], y[k], z[k]], lo, hi) <= r2[k];
                }
            }
            Prim::Box { inv, half } => {
                for k in 0..L {
                    let p = inv.apply([x[k], y[k], z[k]]);
                    let mut d2 = 0.0;
                    for a in 0..3 {
                        let d = (p[a].abs() - half[a]).max(0.0);
                        d2 += d * d;
                    }
                    hit[k] &= d2 <= r2[k];
                }
            }
            Prim::Sphere { c: sc, r: rs } => {
                for k in 0..L {
                    let d = [x[k] - sc[0], y[k] - sc[1], z[k] - sc[2]];
                    let rr = rp[k] + rs;
                    hit[k] &= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= rr * rr;
                }
            }
            Prim::Cylinder { inv, r: rc, hh } => {
                for k in 0..L {
                    let p = inv.apply([x[k], y[k], z[k]]);
                    let radial = (p[0] * p[0] + p[1] * p[1]).sqrt();
                    let dr = (radial - rc).max(0.0);
                    let dz = (p[2].abs() - hh).max(0.0);
                    hit[k] &= dr * dr + dz * dz <= r2[k];
                }
            }
            Prim::Capsule { .. } | Prim::Mesh { .. } => {
                for k in 0..L {
                    hit[k] = hit[k] && self.prim_hit(&o.prim, [x[k], y[k], z[k]], rp[k], r2[k]);
                }
            }
        }
        let mut mask = 0u64;
        for (k, h) in hit.iter().enumerate() {
            mask |= u64::from(*h) << k;
        }
        mask
    }

    #[inline(always)]
    fn prim_hit(&self, prim: &Prim, c: [f32; 3], r: f32, r2: f32) -> bool {
        match *prim {
            Prim::Aabb { lo, hi } => box_dist2(c, lo, hi) <= r2,
            Prim::Box { inv, half } => {
                let p = inv.apply(c);
                let mut d2 = 0.0;
                for k in 0..3 {
                    let d = (p[k].abs() - half[k]).max(0.0);
                    d2 += d * d;
                }
                d2 <= r2
            }
            Prim::Sphere { c: s, r: rs } => {
                let d = [c[0] - s[0], c[1] - s[1], c[2] - s[2]];
                let rr = r + rs;
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= rr * rr
            }
            Prim::Cylinder { inv, r: rc, hh } => {
                let p = inv.apply(c);
                let radial = (p[0] * p[0] + p[1] * p[1]).sqrt();
                let dr = (radial - rc).max(0.0);
                let dz = (p[2].abs() - hh).max(0.0);
                dr * dr + dz * dz <= r2
            }
            Prim::Capsule { a, b, r: rc } => {
                let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let ac = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
                let t = if len2 > 0.0 {
                    ((ac[0] * ab[0] + ac[1] * ab[1] + ac[2] * ab[2]) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let d = [ac[0] - t * ab[0], ac[1] - t * ab[1], ac[2] - t * ab[2]];
                let rr = r + rc;
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= rr * rr
            }
            Prim::Mesh { exact } => self.mesh_hit(exact, c, r),
        }
    }

    /// [`World::prim_hit`] for a mesh (parry's test; kept out of line so that the closed-form
    /// cases inline at every call).
    #[inline(never)]
    fn mesh_hit(&self, exact: u32, c: [f32; 3], r: f32) -> bool {
        let (pose, shape) = &self.exact[exact as usize];
        let ball = Ball::new(r);
        let at = PIso::translation(c[0], c[1], c[2]);
        parry3d::query::intersection_test(&at, &ball, pose, shape.as_ref()).unwrap_or(true)
    }

    /// Whether a sphere (world frame) touches any object; returns the first object's id.
    #[must_use]
    pub fn sphere_collides(&self, center: &Point3<f64>, radius: f64) -> Option<&str> {
        self.sphere_hit(p32(center), radius as f32, |_| false)
            .map(|i| self.ids[i as usize].as_str())
    }

    /// The exact test of any parry shape, posed by `world_from_shape`, against the world:
    /// the id of the first object it intersects, or `None` when it is free. A pair parry cannot
    /// test counts as intersecting.
    #[must_use]
    pub fn intersects_shape(
        &self,
        shape: &dyn Shape,
        world_from_shape: &Isometry3<f64>,
    ) -> Option<&str> {
        self.intersects_shape_at(shape, &parry_from_iso(world_from_shape), |_| false)
            .map(|i| self.ids[i as usize].as_str())
    }

    /// The exact test of a parry shape at a parry pose, skipping objects for which `skip` is true;
    /// returns the object index.
    pub(crate) fn intersects_shape_at(
        &self,
        shape: &dyn Shape,
        pose: &PIso<f32>,
        skip: impl Fn(u32) -> bool,
    ) -> Option<u32> {
        if self.nodes.is_empty() {
            return None;
        }
        let (lo, hi) = aabb_arrays(&shape.compute_aabb(pose));
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !boxes_overlap(lo, hi, node.lo, node.hi) {
                continue;
            }
            if node.count == 0 {
                stack.push(node.first);
                stack.push(node.first + 1);
                continue;
            }
            let first = node.first as usize;
            for o in &self.sorted[first..first + node.count as usize] {
                if !boxes_overlap(lo, hi, o.lo, o.hi) || skip(o.object) {
                    continue;
                }
                let (opose, oshape) = &self.exact[o.exact as usize];
                if parry3d::query::intersection_test(pose, shape, opose, oshape.as_ref())
                    .unwrap_or(true)
                {
                    return Some(o.object);
                }
            }
        }
        None
    }

    /// [`World::intersects_shape_at`] with the shape grown by `margin` metres (a distance test
    /// when the margin is positive).
    pub(crate) fn intersects_shape_within(
        &self,
        shape: &dyn Shape,
        pose: &PIso<f32>,
        margin: f32,
        skip: impl Fn(u32) -> bool,
    ) -> Option<u32> {
        if margin <= 0.0 {
            return self.intersects_shape_at(shape, pose, skip);
        }
        if self.nodes.is_empty() {
            return None;
        }
        let (mut lo, mut hi) = aabb_arrays(&shape.compute_aabb(pose));
        for k in 0..3 {
            lo[k] -= margin;
            hi[k] += margin;
        }
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !boxes_overlap(lo, hi, node.lo, node.hi) {
                continue;
            }
            if node.count == 0 {
                stack.push(node.first);
                stack.push(node.first + 1);
                continue;
            }
            let first = node.first as usize;
            for o in &self.sorted[first..first + node.count as usize] {
                if !boxes_overlap(lo, hi, o.lo, o.hi) || skip(o.object) {
                    continue;
                }
                let (opose, oshape) = &self.exact[o.exact as usize];
                let d =
                    parry3d::query::distance(pose, shape, opose, oshape.as_ref()).unwrap_or(0.0);
                if d <= margin {
                    return Some(o.object);
                }
            }
        }
        None
    }

    /// The first object (its index) that an oriented box touches: `world_from_box` and `half`
    /// extents, grown by `margin` metres along its own axes (which contains the box grown by
    /// `margin` in every direction, so the answer stays conservative). Boxes, voxels and spheres
    /// are tested in closed form (separating axes; point to box), the other shapes with parry
    /// against `exact`, the box's parry form, posed by `parry_pose()`.
    pub(crate) fn box_hit(
        &self,
        world_from_box: &Pose32,
        half: [f32; 3],
        margin: f32,
        exact: &dyn Shape,
        parry_pose: impl Fn() -> PIso<f32>,
        skip: impl Fn(u32) -> bool,
    ) -> Option<u32> {
        if self.nodes.is_empty() {
            return None;
        }
        let grow = margin.max(0.0) + SPHERE_PAD;
        let grown = [half[0] + grow, half[1] + grow, half[2] + grow];
        let e = rotate_extent(world_from_box, grown);
        let c = world_from_box.t;
        let lo = [c[0] - e[0], c[1] - e[1], c[2] - e[2]];
        let hi = [c[0] + e[0], c[1] + e[1], c[2] + e[2]];
        let box_from_world = world_from_box.inverse();
        let mut parry_at: Option<PIso<f32>> = None;
        let mut touches = |o: &Obstacle| -> bool {
            match o.prim {
                Prim::Aabb { lo: blo, hi: bhi } => {
                    let at = Pose32 {
                        r: Pose32::IDENTITY.r,
                        t: [
                            (blo[0] + bhi[0]) * 0.5,
                            (blo[1] + bhi[1]) * 0.5,
                            (blo[2] + bhi[2]) * 0.5,
                        ],
                    };
                    let hb = [
                        (bhi[0] - blo[0]) * 0.5,
                        (bhi[1] - blo[1]) * 0.5,
                        (bhi[2] - blo[2]) * 0.5,
                    ];
                    boxes_intersect(world_from_box, grown, &at, hb)
                }
                Prim::Box { inv, half: hb } => {
                    boxes_intersect(world_from_box, grown, &inv.inverse(), hb)
                }
                Prim::Sphere { c: sc, r } => {
                    let p = box_from_world.apply(sc);
                    let rr = r + grow;
                    point_box_dist2(p, half) <= rr * rr
                }
                _ => {
                    let at = *parry_at.get_or_insert_with(&parry_pose);
                    let (opose, oshape) = &self.exact[o.exact as usize];
                    if margin > 0.0 {
                        parry3d::query::distance(&at, exact, opose, oshape.as_ref()).unwrap_or(0.0)
                            <= margin
                    } else {
                        parry3d::query::intersection_test(&at, exact, opose, oshape.as_ref())
                            .unwrap_or(true)
                    }
                }
            }
        };
        let mut stack = [0u32; 64];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if !boxes_overlap(lo, hi, node.lo, node.hi) {
                continue;
            }
            if node.count == 0 {
                if top + 2 > stack.len() {
                    // Deeper than the stack: test every shape.
                    return self
                        .sorted
                        .iter()
                        .find(|o| {
                            boxes_overlap(lo, hi, o.lo, o.hi) && !skip(o.object) && touches(o)
                        })
                        .map(|o| o.object);
                }
                stack[top] = node.first;
                stack[top + 1] = node.first + 1;
                top += 2;
                continue;
            }
            let first = node.first as usize;
            for o in &self.sorted[first..first + node.count as usize] {
                if boxes_overlap(lo, hi, o.lo, o.hi) && !skip(o.object) && touches(o) {
                    return Some(o.object);
                }
            }
        }
        None
    }

    /// The exact test of one ball (parry, no padding), for reference checks.
    pub(crate) fn ball_exact(
        &self,
        c: [f32; 3],
        r: f32,
        skip: impl Fn(u32) -> bool,
    ) -> Option<u32> {
        let ball = Ball::new(r);
        let at = PIso::translation(c[0], c[1], c[2]);
        self.intersects_shape_at(&ball, &at, skip)
    }

    /// The smallest distance (metres) from a parry shape posed by `world_from_shape` to any
    /// object, with that object's id; 0 when they intersect, `None` for an empty world.
    #[must_use]
    pub fn distance_to_shape(
        &self,
        shape: &dyn Shape,
        world_from_shape: &Isometry3<f64>,
    ) -> Option<(f64, &str)> {
        let pose = parry_from_iso(world_from_shape);
        let mut best: Option<(f64, u32)> = None;
        for o in &self.items {
            let (opose, oshape) = &self.exact[o.exact as usize];
            let d = parry3d::query::distance(&pose, shape, opose, oshape.as_ref()).unwrap_or(0.0)
                as f64;
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, o.object));
            }
        }
        best.map(|(d, i)| (d, self.ids[i as usize].as_str()))
    }

    /// The object of the shape at hierarchy-order index `i`.
    #[inline]
    pub(crate) fn object_of(&self, i: u32) -> u32 {
        self.sorted[i as usize].object
    }

    /// The id of object `index`.
    pub(crate) fn id(&self, index: u32) -> &str {
        &self.ids[index as usize]
    }
}

/// The parry form of a validated shape (parry's cylinder is about y; see [`exact_pose`]).
pub(crate) fn exact_shape(shape: &ShapeSpec) -> Option<SharedShape> {
    Some(match shape {
        ShapeSpec::Box { half_extents } => {
            SharedShape::new(Cuboid::new(half_extents.cast::<f32>()))
        }
        ShapeSpec::Sphere { radius } => SharedShape::new(Ball::new(*radius as f32)),
        ShapeSpec::Cylinder {
            radius,
            half_height,
        } => SharedShape::new(Cylinder::new(*half_height as f32, *radius as f32)),
        ShapeSpec::Capsule {
            radius,
            half_height,
        } => SharedShape::new(Capsule::new_z(*half_height as f32, *radius as f32)),
        ShapeSpec::TriMesh {
            vertices,
            triangles,
        } => SharedShape::new(
            TriMesh::new(
                vertices.iter().map(|v| v.cast::<f32>()).collect(),
                triangles.clone(),
            )
            .ok()?,
        ),
    })
}

/// The pose of a shape's parry form given the shape's pose (a cylinder turns z onto parry's y).
pub(crate) fn exact_pose(shape: &ShapeSpec, pose: &Isometry3<f64>) -> Isometry3<f64> {
    if matches!(shape, ShapeSpec::Cylinder { .. }) {
        pose * Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
    } else {
        *pose
    }
}

/// Lanes of a [`SphereBatch`] (the largest group of fine spheres of a link fits).
pub(crate) const BATCH: usize = 24;

/// Up to [`BATCH`] spheres in the world frame, stored lane by lane for
/// [`World::batch_hit_among`]; lanes from `n` on hold a point of radius 0 far from any shape.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SphereBatch {
    pub x: [f32; BATCH],
    pub y: [f32; BATCH],
    pub z: [f32; BATCH],
    /// Radii (before [`SPHERE_PAD`]).
    pub r: [f32; BATCH],
    pub n: usize,
}

/// Where unused lanes of a [`SphereBatch`] sit: far from every shape, and small enough that
/// squares and sums stay finite.
pub(crate) const FAR: f32 = 1e15;

impl SphereBatch {
    /// `spheres` (`[x, y, z, r]` in the frame of `pose`, at most [`BATCH`]) placed by `pose`,
    /// every radius grown by `grow`.
    #[inline(always)]
    pub(crate) fn place(pose: &Pose32, spheres: &[[f32; 4]], grow: f32) -> Self {
        debug_assert!(spheres.len() <= BATCH);
        let mut b = Self {
            x: [FAR; BATCH],
            y: [FAR; BATCH],
            z: [FAR; BATCH],
            r: [0.0; BATCH],
            n: spheres.len().min(BATCH),
        };
        for (k, s) in spheres.iter().take(BATCH).enumerate() {
            let p = pose.apply([s[0], s[1], s[2]]);
            b.x[k] = p[0];
            b.y[k] = p[1];
            b.z[k] = p[2];
            b.r[k] = s[3] + grow;
        }
        b
    }

    /// Whether the sphere `c`, `r` touches one of the batch's spheres (the radii summed and
    /// padded by [`SPHERE_PAD`], as the single-sphere test of the checker does).
    #[inline(always)]
    pub(crate) fn touches(&self, c: [f32; 3], r: f32) -> bool {
        let mut any = false;
        for k in 0..BATCH {
            let d = [c[0] - self.x[k], c[1] - self.y[k], c[2] - self.z[k]];
            let rr = r + self.r[k] + SPHERE_PAD;
            any |= d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= rr * rr;
        }
        any
    }
}

/// Squared distance from a point to an axis-aligned box.
#[inline(always)]
pub(crate) fn box_dist2(c: [f32; 3], lo: [f32; 3], hi: [f32; 3]) -> f32 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let d = (lo[k] - c[k]).max(0.0).max(c[k] - hi[k]);
        d2 += d * d;
    }
    d2
}

/// Squared distance from a point to a box centred on the origin with `half` extents (all in
/// the box frame).
#[inline(always)]
pub(crate) fn point_box_dist2(p: [f32; 3], half: [f32; 3]) -> f32 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let d = (p[k].abs() - half[k]).max(0.0);
        d2 += d * d;
    }
    d2
}

/// Whether two oriented boxes (world poses and half extents) intersect: no separating axis
/// among the six face normals and the nine edge-pair directions. Near-parallel edges get a
/// small slack in the rotation's magnitudes, which can only add contacts.
pub(crate) fn boxes_intersect(a: &Pose32, ha: [f32; 3], b: &Pose32, hb: [f32; 3]) -> bool {
    // B's axes and centre in A's frame: r[i][j] = a_i . b_j, t[i] = a_i . (cb - ca).
    let d = [b.t[0] - a.t[0], b.t[1] - a.t[1], b.t[2] - a.t[2]];
    let mut r = [[0.0f32; 3]; 3];
    let mut ar = [[0.0f32; 3]; 3];
    let mut t = [0.0f32; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a.r[0][i] * b.r[0][j] + a.r[1][i] * b.r[1][j] + a.r[2][i] * b.r[2][j];
            ar[i][j] = r[i][j].abs() + 1e-6;
        }
        t[i] = a.r[0][i] * d[0] + a.r[1][i] * d[1] + a.r[2][i] * d[2];
    }
    for i in 0..3 {
        let rb = hb[0] * ar[i][0] + hb[1] * ar[i][1] + hb[2] * ar[i][2];
        if t[i].abs() > ha[i] + rb {
            return false;
        }
    }
    for j in 0..3 {
        let ra = ha[0] * ar[0][j] + ha[1] * ar[1][j] + ha[2] * ar[2][j];
        let tj = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
        if tj.abs() > ra + hb[j] {
            return false;
        }
    }
    // Axis a_i x b_j.
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            let ra = ha[i1] * ar[i2][j] + ha[i2] * ar[i1][j];
            let rb = hb[j1] * ar[i][j2] + hb[j2] * ar[i][j1];
            let tt = t[i2] * r[i1][j] - t[i1] * r[i2][j];
            if tt.abs() > ra + rb {
                return false;
            }
        }
    }
    true
}

#[inline(always)]
fn boxes_overlap(alo: [f32; 3], ahi: [f32; 3], blo: [f32; 3], bhi: [f32; 3]) -> bool {
    (0..3).all(|k| alo[k] <= bhi[k] && blo[k] <= ahi[k])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `n` points drawn in a 4 cm thick slab: x in `x`, y within 10 cm of 0, z within 2 cm.
    fn random_slab(rng: &mut impl Rng, n: usize, x: std::ops::Range<f64>) -> Vec<Point3<f64>> {
        (0..n)
            .map(|_| {
                Point3::new(
                    rng.random_range(x.clone()),
                    rng.random_range(-0.1..0.1),
                    rng.random_range(-0.02..0.02),
                )
            })
            .collect()
    }

    fn random_box(rng: &mut impl Rng) -> (Isometry3<f64>, Vector3<f64>) {
        let pose = Isometry3::new(
            Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            ),
            Vector3::new(
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            ),
        );
        let half = Vector3::new(
            rng.random_range(0.005..0.06),
            rng.random_range(0.005..0.06),
            rng.random_range(0.005..0.06),
        );
        (pose, half)
    }

    fn h32(h: &Vector3<f64>) -> [f32; 3] {
        [h.x as f32, h.y as f32, h.z as f32]
    }

    #[test]
    fn box_tests_agree_with_parry() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let (mut hits, mut near) = (0, 0);
        for _ in 0..4000 {
            let (pa, ha) = random_box(&mut rng);
            let (pb, hb) = random_box(&mut rng);
            let ca = Cuboid::new(ha.cast::<f32>());
            let cb = Cuboid::new(hb.cast::<f32>());
            let d = parry3d::query::distance(&parry_from_iso(&pa), &ca, &parry_from_iso(&pb), &cb)
                .expect("cuboids");
            let ours = boxes_intersect(
                &pose32_from_iso(&pa),
                h32(&ha),
                &pose32_from_iso(&pb),
                h32(&hb),
            );
            if d <= 0.0 {
                hits += 1;
                assert!(
                    ours,
                    "missed an intersection of {pa} {ha:?} and {pb} {hb:?}"
                );
            } else if ours {
                // Only the slack for near-parallel edges may add a contact.
                near += 1;
                assert!(d < 1e-4, "contact claimed {d} m apart");
            }
            // A sphere against the box, in closed form.
            let c: [f32; 3] = [
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.15..0.15),
            ];
            let r = rng.random_range(0.001..0.05f32);
            let inv = pose32_from_iso(&pa).inverse();
            let ours = point_box_dist2(inv.apply(c), h32(&ha)) <= r * r;
            let theirs = parry3d::query::intersection_test(
                &PIso::translation(c[0], c[1], c[2]),
                &Ball::new(r),
                &parry_from_iso(&pa),
                &ca,
            )
            .expect("ball and cuboid");
            let dist = parry3d::query::distance(
                &PIso::translation(c[0], c[1], c[2]),
                &Ball::new(r),
                &parry_from_iso(&pa),
                &ca,
            )
            .expect("ball and cuboid");
            if dist.abs() > 1e-5 {
                assert_eq!(ours, theirs, "sphere {c:?} {r} against {pa} {ha:?}");
            }
        }
        assert!(hits > 400, "only {hits} intersecting pairs");
        assert!(near < 40, "{near} contacts claimed for separate boxes");
    }

    #[test]
    fn box_queries_against_the_world_are_conservative_and_tight() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(8);
        let mut w = World::new();
        let cloud = random_slab(&mut rng, 300, -0.1..0.1);
        w.add_point_cloud("cloud", &cloud, 0.02).expect("cloud");
        let (pose, half) = random_box(&mut rng);
        w.add_box("box", &pose, half).expect("box");
        w.add_sphere("ball", Point3::new(0.0, 0.1, 0.08), 0.03)
            .expect("sphere");
        w.add_capsule(
            "capsule",
            &Isometry3::translation(-0.1, 0.0, 0.1),
            0.02,
            0.05,
        )
        .expect("capsule");
        let (mut hits, mut grown_hits) = (0, 0);
        for _ in 0..2000 {
            let (mut p, h) = random_box(&mut rng);
            p.translation.vector *= 2.0;
            let shape = Cuboid::new(h.cast::<f32>());
            let pp = parry_from_iso(&p);
            let exact = w.intersects_shape_at(&shape, &pp, |_| false).is_some();
            let ours = w
                .box_hit(&pose32_from_iso(&p), h32(&h), 0.0, &shape, || pp, |_| false)
                .is_some();
            if exact {
                hits += 1;
                assert!(ours, "missed a contact of {p} {h:?}");
            }
            if ours && !exact {
                let d = w.distance_to_shape(&shape, &p).expect("world").0;
                assert!(d < 1e-4, "contact claimed {d} m away");
            }
            // Grown by a margin: every shape within the margin is found.
            let margin = 0.01;
            let within = w.intersects_shape_within(&shape, &pp, margin, |_| false);
            let ours = w.box_hit(
                &pose32_from_iso(&p),
                h32(&h),
                margin,
                &shape,
                || pp,
                |_| false,
            );
            if within.is_some() {
                grown_hits += 1;
                assert!(
                    ours.is_some(),
                    "missed a shape within {margin} m of {p} {h:?}"
                );
            }
            // Skipped objects are skipped.
            assert!(
                w.box_hit(&pose32_from_iso(&p), h32(&h), 0.0, &shape, || pp, |_| true)
                    .is_none()
            );
        }
        assert!(
            hits > 100 && grown_hits > hits,
            "{hits} contacts, {grown_hits} grown"
        );
    }

    #[test]
    fn batched_sphere_tests_agree_with_single_spheres_and_parry() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(21);
        let mut w = World::new();
        let cloud = random_slab(&mut rng, 40, 0.1..0.3);
        w.add_point_cloud("cloud", &cloud, 0.02).expect("cloud");
        for k in 0..3 {
            let (mut pose, half) = random_box(&mut rng);
            pose.translation.vector.x -= 0.2 * k as f64;
            w.add_box(&format!("box{k}"), &pose, half).expect("box");
        }
        w.add_sphere("ball", Point3::new(0.0, 0.1, 0.08), 0.03)
            .expect("sphere");
        w.add_cylinder(
            "cylinder",
            &Isometry3::new(Vector3::new(0.05, -0.1, 0.0), Vector3::new(0.4, -0.2, 0.1)),
            0.03,
            0.06,
        )
        .expect("cylinder");
        w.add_capsule(
            "capsule",
            &Isometry3::translation(-0.1, 0.0, 0.1),
            0.02,
            0.05,
        )
        .expect("capsule");
        w.add_trimesh(
            "mesh",
            &Isometry3::identity(),
            vec![
                Point3::new(-0.05, 0.2, 0.0),
                Point3::new(0.05, 0.2, 0.0),
                Point3::new(0.0, 0.25, 0.05),
                Point3::new(0.0, 0.2, 0.08),
            ],
            vec![[0, 1, 2], [0, 2, 3], [1, 3, 2], [0, 3, 1]],
        )
        .expect("trimesh");
        let all: Vec<u32> = (0..w.sorted.len() as u32).collect();
        let (mut hits, mut exact_hits, mut masks_set) = (0, 0, 0);
        for _ in 0..3000 {
            // A group of spheres near one random point, placed by a random pose.
            let (pose, _) = random_box(&mut rng);
            let mut pose = pose32_from_iso(&pose);
            pose.t = [
                rng.random_range(-0.35..0.35),
                rng.random_range(-0.2..0.3),
                rng.random_range(-0.1..0.15),
            ];
            let n = rng.random_range(1..=BATCH);
            let spheres: Vec<[f32; 4]> = (0..n)
                .map(|_| {
                    [
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                        rng.random_range(-0.05..0.05),
                        rng.random_range(0.002..0.03),
                    ]
                })
                .collect();
            let grow = if rng.random::<bool>() { 0.0 } else { 0.01 };
            let batch = SphereBatch::place(&pose, &spheres, grow);
            let ours = w.batch_hit_among(&all, &batch).is_some();
            let single = spheres.iter().any(|s| {
                let c = pose.apply([s[0], s[1], s[2]]);
                w.hit_among(&all, c, s[3] + grow).is_some()
            });
            assert_eq!(ours, single, "batched and single tests differ");
            // Lane masks: shape by shape, the spheres `filter` keeps it for.
            let (mut x, mut y, mut z, mut r) = ([FAR; 32], [FAR; 32], [FAR; 32], [0.0f32; 32]);
            for (k, s) in spheres.iter().enumerate() {
                let c = pose.apply([s[0], s[1], s[2]]);
                (x[k], y[k], z[k], r[k]) = (c[0], c[1], c[2], s[3] + grow);
            }
            for &i in &all {
                let mask = w.lanes_touching(i, &x, &y, &z, &r);
                let mut want = 0u64;
                for k in 0..32 {
                    let mut out = [0u32; 1];
                    let kept = w.filter(&[i], [x[k], y[k], z[k]], r[k], &mut out);
                    want |= u64::from(kept == 1) << k;
                }
                assert_eq!(mask, want, "lane mask of shape {i}");
                masks_set += usize::from(mask != 0);
            }
            let exact = spheres.iter().any(|s| {
                let c = pose.apply([s[0], s[1], s[2]]);
                w.ball_exact(c, s[3] + grow, |_| false).is_some()
            });
            if exact {
                exact_hits += 1;
                assert!(ours, "missed a contact parry finds");
            }
            hits += usize::from(ours);
        }
        assert!(
            exact_hits > 300 && hits < 2900,
            "{exact_hits} exact contacts, {hits} batched"
        );
        assert!(masks_set > 300, "{masks_set} shapes touched by a lane");
    }

    #[test]
    fn a_sphere_that_reaches_everywhere_touches_every_shape_and_nothing_else() {
        // One shape: the flat scan's block has unused lanes, which such a sphere reaches too.
        let mut w = World::new();
        w.add_box("box", &Isometry3::identity(), Vector3::new(0.1, 0.1, 0.1))
            .expect("box");
        assert!(!w.flat.is_empty());
        for r in [1e20, 1e30, 3e38] {
            assert_eq!(
                w.sphere_collides(&Point3::new(5.0, 0.0, 0.0), r),
                Some("box")
            );
            // Every shape it touches: the one box, not the lanes past it.
            let mut out = [u32::MAX; 4];
            assert_eq!(w.collect([5.0, 0.0, 0.0], r as f32, |_| false, &mut out), 1);
            assert_eq!(out[0], 0);
        }
        assert_eq!(w.sphere_collides(&Point3::new(5.0, 0.0, 0.0), 1.0), None);
    }

    #[test]
    fn flat_and_hierarchical_scans_find_every_touching_shape() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(34);
        for shapes in [5, FLAT, 3 * FLAT] {
            let mut w = World::new();
            for k in 0..shapes {
                let (mut pose, half) = random_box(&mut rng);
                pose.translation.vector = Vector3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                );
                if k % 3 == 0 {
                    w.add_sphere(&format!("s{k}"), pose.translation.vector.into(), half.x)
                        .expect("sphere");
                } else {
                    w.add_box(&format!("b{k}"), &pose, half).expect("box");
                }
            }
            assert_eq!(w.flat.is_empty(), shapes > FLAT);
            let mut found = 0;
            for _ in 0..2000 {
                let c = [
                    rng.random_range(-0.6..0.6f32),
                    rng.random_range(-0.6..0.6f32),
                    rng.random_range(-0.6..0.6f32),
                ];
                let r = rng.random_range(0.0..0.1f32);
                let rp = r + SPHERE_PAD;
                let brute: Vec<u32> = (0..w.sorted.len() as u32)
                    .filter(|&i| w.prim_hit(&w.sorted[i as usize].prim, c, rp, rp * rp))
                    .collect();
                let mut out = [0u32; 3 * FLAT];
                let n = w.collect(c, r, |_| false, &mut out);
                let mut got = out[..n.min(out.len())].to_vec();
                got.sort_unstable();
                assert_eq!(got, brute, "shapes touching a sphere of {r} at {c:?}");
                assert_eq!(w.sphere_hit(c, r, |_| false).is_some(), !brute.is_empty());
                let exact = w.ball_exact(c, r, |_| false).is_some();
                assert!(!exact || !brute.is_empty(), "missed a contact parry finds");
                found += usize::from(!brute.is_empty());
            }
            assert!(found > 10, "{found} contacts among {shapes} shapes");
        }
    }
}
