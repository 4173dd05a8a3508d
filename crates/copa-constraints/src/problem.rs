//! A constraint set bound to elements: residual terms on the unknown transform, with their
//! analytic Jacobians.
//!
//! The unknown `T` is a world-frame rigid motion applied to the grasped object's elements
//! (`T(p) = R p + t`, `T(V) = R V`). Every term is a sum of *groups*; a group is a residual
//! vector of 1 to 3 rows whose Euclidean norm is one of the paper's loss terms. The paper's loss
//! of a term is the sum of its groups' norms; the least-squares cost is the sum of squared norms.
//! Jacobians are with respect to a left perturbation `T <- exp(delta) * T`, `delta = (omega, v)`.

use copa_geom::lie::{se3, so3};
use nalgebra::{Isometry3, Matrix1x3, Matrix3, Matrix3x6, Point3, Vector3};
use serde::Serialize;

use crate::constraint::{Constraint, ConstraintKind, ConstraintSet, ElementRef, Pointing, RefKind};
use crate::element::{Element, Elements, Owner, Shape};
use crate::error::Error;

/// One residual term with resolved world-frame data. `pa` / `va` are on the grasped object (moved
/// by `T`); everything else is static.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Term {
    /// `|R va x vb| + |(T pa - pb) x vb| + |R va - s vb|` with `s = +1` (same direction) or `-1`.
    SameLine {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Moved unit direction.
        va: Vector3<f64>,
        /// Static point on the line (m).
        pb: Point3<f64>,
        /// Static unit direction of the line.
        vb: Vector3<f64>,
        /// `+1` or `-1`.
        sign: f64,
    },
    /// `|(T pa - pc) . vb - d| + |(T pa - pc) x vb|`.
    Along {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Static start point (m).
        pc: Point3<f64>,
        /// Static unit direction.
        vb: Vector3<f64>,
        /// Offset (m).
        distance: f64,
    },
    /// `|R va . vb - c|` (parallel to the table: `vb` the normal, `c = 0`).
    Dot {
        /// Moved unit direction.
        va: Vector3<f64>,
        /// Static unit direction.
        vb: Vector3<f64>,
        /// Wanted cosine.
        cos: f64,
    },
    /// `|R va x vb|`: parallel up to sign.
    Cross {
        /// Moved unit direction.
        va: Vector3<f64>,
        /// Static unit direction.
        vb: Vector3<f64>,
    },
    /// `|R va - vb|`: the same direction.
    Match {
        /// Moved unit direction.
        va: Vector3<f64>,
        /// Static unit direction.
        vb: Vector3<f64>,
    },
    /// `|(T pa - pb) . n - offset|`: signed height over a plane.
    PlaneOffset {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Static point on the plane (m).
        pb: Point3<f64>,
        /// Static unit normal.
        n: Vector3<f64>,
        /// Wanted height (m).
        offset: f64,
    },
    /// `max(0, offset - (T pa - pb) . n)`: at least `offset` above the plane.
    AtLeast {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Static point on the plane (m).
        pb: Point3<f64>,
        /// Static unit normal.
        n: Vector3<f64>,
        /// Minimum height (m).
        offset: f64,
    },
    /// `||T pa - pb| - d|` (for `d = 0`, `|T pa - pb|`).
    Distance {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Static point (m).
        pb: Point3<f64>,
        /// Distance (m).
        distance: f64,
    },
    /// The norm of how far `T pa` lies outside the box, per axis.
    InBox {
        /// Moved point (m).
        pa: Point3<f64>,
        /// Lower corner (m).
        min: Vector3<f64>,
        /// Upper corner (m).
        max: Vector3<f64>,
    },
    /// `|log R|`: no rotation.
    KeepOrientation,
    /// `max(0, |log R| - angle)`.
    MaxRotation {
        /// Largest angle (rad).
        angle: f64,
    },
}

/// One group of a term at a transform: the residual, its Jacobian and its row count.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Group {
    pub r: Vector3<f64>,
    pub j: Matrix3x6<f64>,
}

fn jq(q: &Vector3<f64>) -> Matrix3x6<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-so3::hat(q));
    j.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&Matrix3::identity());
    j
}

fn ju(u: &Vector3<f64>) -> Matrix3x6<f64> {
    let mut j = Matrix3x6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-so3::hat(u));
    j
}

fn row(v: &Vector3<f64>, j: &Matrix3x6<f64>) -> Matrix3x6<f64> {
    let r: Matrix1x3<f64> = v.transpose();
    let mut out = Matrix3x6::zeros();
    out.fixed_view_mut::<1, 6>(0, 0).copy_from(&(r * j));
    out
}

fn scalar(x: f64) -> Vector3<f64> {
    Vector3::new(x, 0.0, 0.0)
}

fn angle_between(u: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    u.cross(v).norm().atan2(u.dot(v))
}

impl Term {
    /// Calls `f` with every group of the term at transform `t`.
    pub(crate) fn groups(&self, t: &Isometry3<f64>, f: &mut impl FnMut(&Group)) {
        match self {
            Term::SameLine {
                pa,
                va,
                pb,
                vb,
                sign,
            } => {
                let u = t.rotation * va;
                let q = (t * pa).coords;
                let hb = so3::hat(vb);
                let jdir = ju(&u);
                f(&Group {
                    r: u.cross(vb),
                    j: -hb * jdir,
                });
                f(&Group {
                    r: (q - pb.coords).cross(vb),
                    j: -hb * jq(&q),
                });
                f(&Group {
                    r: u - vb * *sign,
                    j: jdir,
                });
            }
            Term::Along {
                pa,
                pc,
                vb,
                distance,
            } => {
                let q = (t * pa).coords;
                let d = q - pc.coords;
                let j = jq(&q);
                f(&Group {
                    r: scalar(d.dot(vb) - distance),
                    j: row(vb, &j),
                });
                f(&Group {
                    r: d.cross(vb),
                    j: -so3::hat(vb) * j,
                });
            }
            Term::Dot { va, vb, cos } => {
                let u = t.rotation * va;
                f(&Group {
                    r: scalar(u.dot(vb) - cos),
                    j: row(vb, &ju(&u)),
                });
            }
            Term::Cross { va, vb } => {
                let u = t.rotation * va;
                f(&Group {
                    r: u.cross(vb),
                    j: -so3::hat(vb) * ju(&u),
                });
            }
            Term::Match { va, vb } => {
                let u = t.rotation * va;
                f(&Group {
                    r: u - vb,
                    j: ju(&u),
                });
            }
            Term::PlaneOffset { pa, pb, n, offset } => {
                let q = (t * pa).coords;
                f(&Group {
                    r: scalar((q - pb.coords).dot(n) - offset),
                    j: row(n, &jq(&q)),
                });
            }
            Term::AtLeast { pa, pb, n, offset } => {
                let q = (t * pa).coords;
                let g = offset - (q - pb.coords).dot(n);
                if g > 0.0 {
                    f(&Group {
                        r: scalar(g),
                        j: -row(n, &jq(&q)),
                    });
                } else {
                    f(&Group {
                        r: Vector3::zeros(),
                        j: Matrix3x6::zeros(),
                    });
                }
            }
            Term::Distance { pa, pb, distance } => {
                let q = (t * pa).coords;
                let d = q - pb.coords;
                let len = d.norm();
                if *distance == 0.0 {
                    f(&Group { r: d, j: jq(&q) });
                } else if len > 1e-12 {
                    f(&Group {
                        r: scalar(len - distance),
                        j: row(&(d / len), &jq(&q)),
                    });
                } else {
                    f(&Group {
                        r: scalar(-distance),
                        j: Matrix3x6::zeros(),
                    });
                }
            }
            Term::InBox { pa, min, max } => {
                let q = (t * pa).coords;
                let jp = jq(&q);
                let mut r = Vector3::zeros();
                let mut j = Matrix3x6::zeros();
                for k in 0..3 {
                    if q[k] < min[k] {
                        r[k] = min[k] - q[k];
                        j.row_mut(k).copy_from(&-jp.row(k));
                    } else if q[k] > max[k] {
                        r[k] = q[k] - max[k];
                        j.row_mut(k).copy_from(&jp.row(k));
                    }
                }
                f(&Group { r, j });
            }
            Term::KeepOrientation => {
                let w = so3::log_quat(&t.rotation);
                let mut j = Matrix3x6::zeros();
                j.fixed_view_mut::<3, 3>(0, 0)
                    .copy_from(&so3::left_jacobian_inv(&w));
                f(&Group { r: w, j });
            }
            Term::MaxRotation { angle } => {
                let w = so3::log_quat(&t.rotation);
                let th = w.norm();
                if th > *angle && th > 1e-12 {
                    let mut j = Matrix3x6::zeros();
                    j.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&so3::left_jacobian_inv(&w));
                    f(&Group {
                        r: scalar(th - angle),
                        j: row(&(w / th), &j),
                    });
                } else {
                    f(&Group {
                        r: Vector3::zeros(),
                        j: Matrix3x6::zeros(),
                    });
                }
            }
        }
    }

    /// The paper's loss of the term at `t` (sum of its groups' norms).
    #[must_use]
    pub fn paper_loss(&self, t: &Isometry3<f64>) -> f64 {
        let mut s = 0.0;
        self.groups(t, &mut |g| s += g.r.norm());
        s
    }

    /// For inequality terms, the signed constraint values `g(T) <= 0` with their gradients
    /// (for the sequential QP); nothing for equality terms.
    pub(crate) fn inequalities(&self, t: &Isometry3<f64>, f: &mut impl FnMut(f64, [f64; 6])) {
        let arr = |m: &Matrix3x6<f64>, k: usize| -> [f64; 6] {
            let mut a = [0.0; 6];
            for (c, x) in a.iter_mut().enumerate() {
                *x = m[(k, c)];
            }
            a
        };
        match self {
            Term::AtLeast { pa, pb, n, offset } => {
                let q = (t * pa).coords;
                f(offset - (q - pb.coords).dot(n), arr(&-row(n, &jq(&q)), 0));
            }
            Term::InBox { pa, min, max } => {
                let q = (t * pa).coords;
                let jp = jq(&q);
                for k in 0..3 {
                    f(min[k] - q[k], arr(&-jp, k));
                    f(q[k] - max[k], arr(&jp, k));
                }
            }
            Term::MaxRotation { angle } => {
                let w = so3::log_quat(&t.rotation);
                let th = w.norm();
                let mut j = Matrix3x6::zeros();
                if th > 1e-9 {
                    j.fixed_view_mut::<3, 3>(0, 0)
                        .copy_from(&so3::left_jacobian_inv(&w));
                    j = row(&(w / th), &j);
                }
                f(th - angle, arr(&j, 0));
            }
            _ => {}
        }
    }

    /// True for the inequality terms.
    #[must_use]
    pub fn is_inequality(&self) -> bool {
        matches!(
            self,
            Term::AtLeast { .. } | Term::InBox { .. } | Term::MaxRotation { .. }
        )
    }

    /// The term's error at `t` in its own units: `(position in m, angle in rad)`.
    #[must_use]
    pub fn measure(&self, t: &Isometry3<f64>) -> (Option<f64>, Option<f64>) {
        let rot = |v: &Vector3<f64>| t.rotation * v;
        let mv = |p: &Point3<f64>| (t * p).coords;
        match self {
            Term::SameLine {
                pa,
                va,
                pb,
                vb,
                sign,
            } => (
                Some((mv(pa) - pb.coords).cross(vb).norm()),
                Some(angle_between(&rot(va), &(vb * *sign))),
            ),
            Term::Along {
                pa,
                pc,
                vb,
                distance,
            } => (Some((mv(pa) - (pc.coords + vb * *distance)).norm()), None),
            Term::Dot { va, vb, cos } => {
                let c = rot(va).dot(vb).clamp(-1.0, 1.0);
                (None, Some((c.acos() - cos.clamp(-1.0, 1.0).acos()).abs()))
            }
            Term::Cross { va, vb } => {
                let u = rot(va);
                (None, Some(u.cross(vb).norm().atan2(u.dot(vb).abs())))
            }
            Term::Match { va, vb } => (None, Some(angle_between(&rot(va), vb))),
            Term::PlaneOffset { .. }
            | Term::AtLeast { .. }
            | Term::Distance { .. }
            | Term::InBox { .. } => (Some(self.paper_loss(t)), None),
            Term::KeepOrientation | Term::MaxRotation { .. } => (None, Some(self.paper_loss(t))),
        }
    }
}

/// A term of a problem, tagged with the constraint it comes from and that constraint's weight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WeightedTerm {
    /// Index of the constraint in the set.
    pub constraint: usize,
    /// The constraint's weight.
    pub weight: f64,
    /// The term.
    pub term: Term,
}

/// A constraint set bound to elements, ready to solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Every residual term.
    pub terms: Vec<WeightedTerm>,
    /// The canonical sentence of every constraint.
    pub sentences: Vec<String>,
    /// The current hand pose `world_from_hand`.
    pub hand: Isometry3<f64>,
    /// Centre of the moved points (the pivot of multi-start rotations), m.
    pub pivot: Point3<f64>,
}

struct Binder<'a> {
    elements: &'a Elements,
    line: usize,
    sentence: String,
}

impl Binder<'_> {
    fn get(&self, r: &ElementRef) -> Result<&Element, Error> {
        self.elements
            .get(&r.id)
            .ok_or_else(|| Error::UnknownElement {
                line: self.line,
                sentence: self.sentence.clone(),
                kind: r.kind.word().to_string(),
                id: r.id.clone(),
            })
    }

    fn wrong(&self, e: &Element, used_as: &str) -> Error {
        Error::WrongKind {
            line: self.line,
            sentence: self.sentence.clone(),
            kind: e.shape.kind_name().to_string(),
            id: e.id.clone(),
            used_as: used_as.to_string(),
        }
    }

    /// The subject: must not be a scene element.
    fn subject(&self, r: &ElementRef) -> Result<&Element, Error> {
        let e = self.get(r)?;
        if e.owner == Owner::Scene {
            return Err(Error::StaticSubject {
                line: self.line,
                sentence: self.sentence.clone(),
                id: e.id.clone(),
            });
        }
        Ok(e)
    }

    fn check_ref_kind(&self, r: &ElementRef, e: &Element) -> Result<(), Error> {
        match (r.kind, &e.shape) {
            (RefKind::Point, _)
            | (RefKind::Vector, Shape::Vector { .. })
            | (RefKind::Surface, Shape::Surface { .. }) => Ok(()),
            (RefKind::Vector, _) => Err(self.wrong(e, "vector")),
            (RefKind::Surface, _) => Err(self.wrong(e, "surface")),
        }
    }

    fn point(&self, r: &ElementRef, e: &Element) -> Result<Point3<f64>, Error> {
        self.check_ref_kind(r, e)?;
        Ok(e.shape.point())
    }

    fn direction(&self, r: &ElementRef, e: &Element) -> Result<Vector3<f64>, Error> {
        self.check_ref_kind(r, e)?;
        match &e.shape {
            Shape::Vector { direction, .. } => Ok(*direction),
            _ => Err(self.wrong(e, "vector")),
        }
    }

    fn normal(&self, r: &ElementRef, e: &Element) -> Result<(Point3<f64>, Vector3<f64>), Error> {
        self.check_ref_kind(r, e)?;
        match &e.shape {
            Shape::Surface { center, normal } => Ok((*center, *normal)),
            _ => Err(self.wrong(e, "surface")),
        }
    }
}

impl Problem {
    /// Binds a set to elements: resolves every id, checks every kind, and builds the terms.
    ///
    /// # Errors
    /// [`Error::UnknownElement`], [`Error::WrongKind`] ("Surface 3 used as a vector"),
    /// [`Error::StaticSubject`], [`Error::BadValue`] for a non-positive weight, each naming the
    /// constraint's line and sentence.
    pub fn new(set: &ConstraintSet, elements: &Elements) -> Result<Self, Error> {
        let mut terms = Vec::new();
        let mut sentences = Vec::with_capacity(set.constraints.len());
        let mut moved = Vec::new();
        for (i, c) in set.constraints.iter().enumerate() {
            let (line, sentence) = c.line_and_text();
            let b = Binder {
                elements,
                line,
                sentence,
            };
            if !(c.weight.is_finite() && c.weight > 0.0) {
                return Err(Error::BadValue {
                    context: format!("line {line}"),
                    field: "weight".into(),
                    value: c.weight.to_string(),
                    reason: format!("a weight is a positive finite number (in {:?})", b.sentence),
                });
            }
            let mut push = |term: Term| {
                terms.push(WeightedTerm {
                    constraint: i,
                    weight: c.weight,
                    term,
                });
            };
            let table = elements.table;
            if let Some(a) = c.kind.refs().first() {
                let e = b.subject(a)?;
                moved.push(e.shape.point());
            }
            bind_one(c, &b, &table, &mut push)?;
            sentences.push(c.sentence());
        }
        let pivot = if moved.is_empty() {
            Point3::origin()
        } else {
            Point3::from(moved.iter().map(|p| p.coords).sum::<Vector3<f64>>() / moved.len() as f64)
        };
        Ok(Problem {
            terms,
            sentences,
            hand: elements.hand,
            pivot,
        })
    }

    /// The paper's total loss at `t`: the weighted sum of every term's loss.
    #[must_use]
    pub fn paper_loss(&self, t: &Isometry3<f64>) -> f64 {
        self.terms
            .iter()
            .map(|w| w.weight * w.term.paper_loss(t))
            .sum()
    }

    /// `Ad_C` of the translation `C` to the pivot: a step `delta` taken in pivot-centred
    /// coordinates is the world-frame left step `Ad_C delta`, so damped (minimum-norm) steps
    /// prefer turning the parts about their own centre to swinging them about the world origin.
    pub(crate) fn pivot_adjoint(&self) -> nalgebra::Matrix6<f64> {
        se3::adjoint(&Isometry3::translation(
            self.pivot.x,
            self.pivot.y,
            self.pivot.z,
        ))
    }

    /// True when some term is an inequality.
    #[must_use]
    pub fn has_inequalities(&self) -> bool {
        self.terms.iter().any(|w| w.term.is_inequality())
    }

    /// Every group residual stacked (weights applied as `sqrt(weight)`), for tests and
    /// finite-difference checks.
    #[must_use]
    pub fn residual_vector(&self, t: &Isometry3<f64>) -> Vec<f64> {
        let mut out = Vec::new();
        for w in &self.terms {
            let s = w.weight.sqrt();
            w.term
                .groups(t, &mut |g| out.extend(g.r.iter().map(|x| x * s)));
        }
        out
    }

    /// The Jacobian of [`Problem::residual_vector`] with respect to a left perturbation, row by row.
    #[must_use]
    pub fn jacobian_rows(&self, t: &Isometry3<f64>) -> Vec<[f64; 6]> {
        let mut out = Vec::new();
        for w in &self.terms {
            let s = w.weight.sqrt();
            w.term.groups(t, &mut |g| {
                for k in 0..3 {
                    let mut r = [0.0; 6];
                    for (c, x) in r.iter_mut().enumerate() {
                        *x = g.j[(k, c)] * s;
                    }
                    out.push(r);
                }
            });
        }
        out
    }
}

fn bind_one(
    c: &Constraint,
    b: &Binder<'_>,
    table: &crate::element::Table,
    push: &mut impl FnMut(Term),
) -> Result<(), Error> {
    use ConstraintKind as K;
    let n = table.normal;
    match &c.kind {
        K::SameLine {
            a,
            b: vb,
            same_direction,
        } => {
            let ea = b.get(a)?;
            let eb = b.get(vb)?;
            push(Term::SameLine {
                pa: b.point(a, ea)?,
                va: b.direction(a, ea)?,
                pb: b.point(vb, eb)?,
                vb: b.direction(vb, eb)?,
                sign: if *same_direction { 1.0 } else { -1.0 },
            });
        }
        K::AlongVector {
            a,
            b: vb,
            c: pc,
            distance,
        } => {
            let (ea, eb, ec) = (b.get(a)?, b.get(vb)?, b.get(pc)?);
            push(Term::Along {
                pa: b.point(a, ea)?,
                pc: b.point(pc, ec)?,
                vb: b.direction(vb, eb)?,
                distance: *distance,
            });
        }
        K::VectorParallelToTable { a } => {
            let e = b.get(a)?;
            push(Term::Dot {
                va: b.direction(a, e)?,
                vb: n,
                cos: 0.0,
            });
        }
        K::SurfaceParallelToTable { a } => {
            let e = b.get(a)?;
            push(Term::Cross {
                va: b.normal(a, e)?.1,
                vb: n,
            });
        }
        K::VectorPerpendicularToTable { a, pointing } => {
            let e = b.get(a)?;
            let va = b.direction(a, e)?;
            push(Term::Cross { va, vb: n });
            match pointing {
                Pointing::Any => {}
                Pointing::Up => push(Term::Match { va, vb: n }),
                Pointing::Down => push(Term::Match { va, vb: -n }),
            }
        }
        K::AboveTable { a, height } => {
            let e = b.get(a)?;
            push(Term::PlaneOffset {
                pa: b.point(a, e)?,
                pb: table.point,
                n,
                offset: *height,
            });
        }
        K::AtLeastAboveTable { a, height } => {
            let e = b.get(a)?;
            push(Term::AtLeast {
                pa: b.point(a, e)?,
                pb: table.point,
                n,
                offset: *height,
            });
        }
        K::VectorsParallel { a, b: vb }
        | K::VectorsPerpendicular { a, b: vb }
        | K::VectorsAngle { a, b: vb, .. } => {
            let (ea, eb) = (b.get(a)?, b.get(vb)?);
            let (va, vbd) = (b.direction(a, ea)?, b.direction(vb, eb)?);
            push(match &c.kind {
                K::VectorsParallel { .. } => Term::Cross { va, vb: vbd },
                K::VectorsPerpendicular { .. } => Term::Dot {
                    va,
                    vb: vbd,
                    cos: 0.0,
                },
                K::VectorsAngle { angle, .. } => Term::Dot {
                    va,
                    vb: vbd,
                    cos: angle.cos(),
                },
                _ => unreachable!("outer match"),
            });
        }
        K::PointDistance { a, b: pb, distance } => {
            let (ea, eb) = (b.get(a)?, b.get(pb)?);
            push(Term::Distance {
                pa: b.point(a, ea)?,
                pb: b.point(pb, eb)?,
                distance: *distance,
            });
        }
        K::PointOnPlane { a, b: sb } => {
            let (ea, eb) = (b.get(a)?, b.get(sb)?);
            let (center, normal) = b.normal(sb, eb)?;
            push(Term::PlaneOffset {
                pa: b.point(a, ea)?,
                pb: center,
                n: normal,
                offset: 0.0,
            });
        }
        K::PointInBox { a, min, max } => {
            let e = b.get(a)?;
            push(Term::InBox {
                pa: b.point(a, e)?,
                min: Vector3::from(*min),
                max: Vector3::from(*max),
            });
        }
        K::KeepOrientation => push(Term::KeepOrientation),
        K::MaxRotation { angle } => push(Term::MaxRotation { angle: *angle }),
    }
    Ok(())
}

/// The regulariser residual: the motion `T` seen from the pivot `c` (the moved parts' centre),
/// `log(C^-1 T C)` with `C` the translation to `c`, so that a pure translation of the parts is
/// the smallest motion; and its Jacobian `J_l^-1(xi) Ad_{C^-1}` under a left perturbation of `T`.
pub(crate) fn log_and_jacobian(
    t: &Isometry3<f64>,
    pivot: &Point3<f64>,
) -> (se3::Tangent, nalgebra::Matrix6<f64>) {
    let c = Isometry3::translation(pivot.x, pivot.y, pivot.z);
    let local = c.inverse() * t * c;
    let xi = se3::log(&local);
    (xi, se3::left_jacobian_inv(&xi) * se3::adjoint(&c.inverse()))
}

/// The regulariser residual alone (see [`log_and_jacobian`]).
pub(crate) fn local_log(t: &Isometry3<f64>, pivot: &Point3<f64>) -> se3::Tangent {
    let c = Isometry3::translation(pivot.x, pivot.y, pivot.z);
    se3::log(&(c.inverse() * t * c))
}
