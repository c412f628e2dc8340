//! Constraints resolved against a field: checked, sources put on the surface,
//! and the reference quantities `f(θ₀, p)`, `n(θ₀, p)`, `κ(θ₀, p)` computed once.

use crate::DragError;
use crate::spec::{Alpha, ConstraintSpec, EditSpec, TermsSpec};
use idrag_field::Field;
use idrag_field::curvature::{curvatures, normal};
use idrag_field::reference::derivatives;
use idrag_sdf::NewtonEnd;
use serde::Serialize;

/// Which constraint (docs/method.md, "Energies").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Drag,
    Pin,
    Floating,
}

impl Kind {
    /// As the edit file spells it.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Drag => "drag",
            Kind::Pin => "pin",
            Kind::Floating => "floating",
        }
    }
}

/// Term weights of one constraint (0 = absent).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Terms {
    pub level_set: f64,
    pub orientation: f64,
    pub tilt: f64,
    pub curvature: f64,
    /// The target curvature's rule.
    pub alpha: Alpha,
}

/// A constraint ready for the energy.
#[derive(Clone, Debug, Serialize)]
pub struct Constraint {
    pub kind: Kind,
    /// The source point `p`, on the surface of `f(θ₀, ·)`.
    pub source: Vec<f64>,
    /// Where `f` is evaluated: `q` (drag), `p` (pin), the start of `x` (floating).
    pub target: Vec<f64>,
    pub terms: Terms,
    /// The point the file gave, when it was projected onto the surface.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub given: Option<Vec<f64>>,
    /// `f(θ₀, p)`, `n(θ₀, p)`, `R n(θ₀, p)`, `κ(θ₀, p)`.
    pub f0: f64,
    pub n0: Vec<f64>,
    pub tilted_n0: Vec<f64>,
    pub k0: Vec<f64>,
}

impl Constraint {
    /// The curvatures `E_Curv` asks for at the target ([`Alpha::target`]).
    pub fn curvature_target(&self) -> Vec<f64> {
        self.terms.alpha.target(&self.k0, self.normal_distance())
    }

    /// Whether the curvature target is held at its floor ([`Alpha::clamped`]).
    pub fn curvature_clamped(&self) -> bool {
        self.terms.curvature > 0.0 && self.terms.alpha.clamped(&self.k0, self.normal_distance())
    }

    /// The drag's distance along the source normal, `d = (q − p)·n₀`.
    fn normal_distance(&self) -> f64 {
        (0..self.n0.len())
            .map(|k| (self.target[k] - self.source[k]) * self.n0[k])
            .sum()
    }
}

/// A source within this distance estimate `|f| / |∇f|` is on the surface.
pub const ON_SURFACE: f64 = 1e-4;
/// A source within this distance is projected onto the surface (and the report says so).
pub const NEAR_SURFACE: f64 = 0.05;

fn check_point(p: &[f64], dim: usize, name: &str) -> Result<(), DragError> {
    if p.len() != dim {
        return Err(DragError::Constraint {
            at: name.into(),
            message: format!("has {} numbers; the model is {dim}D", p.len()),
        });
    }
    if p.iter().any(|v| !v.is_finite()) {
        return Err(DragError::Constraint {
            at: name.into(),
            message: "holds a NaN or infinite number".into(),
        });
    }
    Ok(())
}

/// Refuses a point outside the field's domain `[-half, half]^dim` (a decoder knows no
/// shape there: a target outside drags it into what it never saw).
pub(crate) fn check_in_domain(p: &[f64], half: f64, name: &str) -> Result<(), DragError> {
    if p.iter().all(|v| v.abs() <= half) {
        return Ok(());
    }
    Err(DragError::Constraint {
        at: name.into(),
        message: format!(
            "{p:?} is outside the model's domain [-{half}, {half}]^{}, where the decoder was trained: it knows no shape there; keep the point within it",
            p.len()
        ),
    })
}

/// The largest term weight: the energy's gradients hold the weight times squared
/// residuals, and beyond this they overflow to infinity before Adam normalises them.
pub const MAX_WEIGHT: f64 = 1e6;

fn check_weight(w: f64, name: &str) -> Result<f64, DragError> {
    if !(w.is_finite() && (0.0..=MAX_WEIGHT).contains(&w)) {
        return Err(DragError::Constraint {
            at: name.into(),
            message: format!("weight must be a number in 0..={MAX_WEIGHT:e}, not {w:e}"),
        });
    }
    Ok(w)
}

/// How close to `f = 0` the projection aims, on the side the point starts: at a crease
/// of the field (a polygon's edge, where `|∇f|` vanishes on the surface itself) the
/// point then stops beside it, where the normal is defined.
const AIM: f64 = 1e-11;
/// The projection has arrived when `|f| / |∇f|` is below this.
const ARRIVED: f64 = 1e-10;
/// Below this `|∇f|` there is no direction to the surface (a centre, a crease).
const FLAT: f64 = 1e-6;

/// Newton steps onto the surface ([`idrag_sdf::newton`]), along `dir` if given,
/// else along `∇f`, each aimed at `f = ±AIM` and halved while it would cross the
/// surface. An error when a step has no direction, leaves the neighbourhood, or 50
/// steps do not arrive.
pub(crate) fn project<F: Field>(
    field: &F,
    theta: &[f64],
    p: &[f64],
    dir: Option<&[f64]>,
    name: &str,
) -> Result<Vec<f64>, DragError> {
    let mut at = |x: &[f64]| {
        let d = derivatives(field, theta, &[x.to_vec()]).remove(0);
        (d.value, d.grad)
    };
    let steps = idrag_sdf::Newton {
        steps: 50,
        arrived: ARRIVED,
        flat: FLAT,
        along: dir,
        aim: AIM,
        keep_side: true,
        within: 2.0 * NEAR_SURFACE,
    };
    let end = idrag_sdf::newton(&mut at, p, &steps);
    let (x, f) = (&end.x, end.value);
    let message = match end.end {
        NewtonEnd::Arrived => return Ok(end.x),
        NewtonEnd::Flat => format!(
            "{p:?} cannot be projected onto the surface: at {x:?} |∇f| = {:.1e} (a centre or a crease of the field) and |f| = {:.4}",
            end.slope(),
            f.abs()
        ),
        NewtonEnd::Tangent => "the direction is tangent to the surface".into(),
        NewtonEnd::NotFinite => {
            format!("{p:?} cannot be projected onto the surface: the field is not finite at {x:?}")
        }
        NewtonEnd::Left => format!(
            "{p:?} cannot be projected onto the surface: the Newton steps left its neighbourhood (at {x:?}, f = {f:.4})"
        ),
        NewtonEnd::Steps => {
            format!("{p:?} did not reach the surface in 50 Newton steps (at {x:?}, f = {f:.2e})")
        }
    };
    Err(DragError::Constraint {
        at: name.into(),
        message,
    })
}

/// A point within `CREASE_STEP` of `p` along an axis, still on the surface, whose
/// gradient is the largest and not flat; `None` when every such point is flat.
fn off_crease<F: Field>(field: &F, theta: &[f64], p: &[f64]) -> Option<Vec<f64>> {
    const CREASE_STEP: f64 = 1e-7;
    let candidates: Vec<Vec<f64>> = (0..p.len())
        .flat_map(|k| {
            [-1.0, 1.0].map(|s| {
                let mut q = p.to_vec();
                q[k] += s * CREASE_STEP;
                q
            })
        })
        .collect();
    derivatives(field, theta, &candidates)
        .into_iter()
        .zip(candidates)
        .map(|(d, q)| (d.grad.iter().map(|v| v * v).sum::<f64>().sqrt(), d.value, q))
        .filter(|(g, v, _)| *g >= 0.5 && v.abs() / g <= ON_SURFACE)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, _, q)| q)
}

fn rotation(
    dim: usize,
    angle_deg: f64,
    axis: Option<&[f64]>,
    name: &str,
) -> Result<Vec<f64>, DragError> {
    if !(angle_deg.is_finite() && angle_deg.abs() <= 360.0) {
        return Err(DragError::Constraint {
            at: format!("{name}.angle_deg"),
            message: format!("must be a number of degrees in -360..=360, not {angle_deg:e}"),
        });
    }
    let (s, c) = angle_deg.to_radians().sin_cos();
    if dim == 2 {
        if axis.is_some() {
            return Err(DragError::Constraint {
                at: name.into(),
                message: "`axis` is for 3D models; omit it in 2D".into(),
            });
        }
        return Ok(vec![c, -s, s, c]);
    }
    let a = axis.ok_or_else(|| DragError::Constraint {
        at: name.into(),
        message: "a 3D tilt needs an `axis`".into(),
    })?;
    let len = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    if a.len() != 3 || !(len > 1e-12 && len.is_finite()) {
        return Err(DragError::Constraint {
            at: name.into(),
            message: "`axis` must be 3 numbers, not all zero".into(),
        });
    }
    let (x, y, z) = (a[0] / len, a[1] / len, a[2] / len);
    let t = 1.0 - c;
    // Rodrigues' rotation about (x, y, z).
    Ok(vec![
        c + x * x * t,
        x * y * t - z * s,
        x * z * t + y * s,
        y * x * t + z * s,
        c + y * y * t,
        y * z * t - x * s,
        z * x * t - y * s,
        z * y * t + x * s,
        c + z * z * t,
    ])
}

/// A constraint spec taken apart: kind, point, target, direction, terms, the point's field name.
type Parts<'a> = (
    Kind,
    &'a Vec<f64>,
    Option<&'a Vec<f64>>,
    Option<&'a Vec<f64>>,
    &'a TermsSpec,
    &'static str,
);

/// Checks an edit against a field and resolves every constraint.
pub fn resolve<F: Field>(
    field: &F,
    spec: &EditSpec,
) -> Result<(Vec<Constraint>, Vec<String>), DragError> {
    let dim = field.dim();
    let theta = field.theta0();
    let mut notes = Vec::new();
    idrag_limits::CONSTRAINTS
        .check("the number of constraints", spec.constraints.len())
        .map_err(|e| DragError::Constraint {
            at: "constraints".into(),
            message: e.to_string(),
        })?;
    if spec.constraints.is_empty() {
        return Err(DragError::Constraint {
            at: "constraints".into(),
            message: "is empty: nothing to edit".into(),
        });
    }
    let mut out = Vec::new();
    for (i, c) in spec.constraints.iter().enumerate() {
        let at = |f: &str| format!("constraints[{i}].{f}");
        let (kind, point, target, dir, terms, pname): Parts = match c {
            ConstraintSpec::Drag {
                source,
                target,
                direction,
                terms,
            } => (
                Kind::Drag,
                source,
                Some(target),
                direction.as_ref(),
                terms,
                "source",
            ),
            ConstraintSpec::Pin { point, terms } => (Kind::Pin, point, None, None, terms, "point"),
            ConstraintSpec::Floating { point, terms } => {
                (Kind::Floating, point, None, None, terms, "point")
            }
        };
        check_point(point, dim, &at(pname))?;
        if let Some(t) = target {
            check_point(t, dim, &at("target"))?;
        }
        if let Some(half) = field.domain() {
            check_in_domain(point, half, &at(pname))?;
            if let Some(t) = target {
                check_in_domain(t, half, &at("target"))?;
            }
        }
        if let Some(d) = dir {
            check_point(d, dim, &at("direction"))?;
            // The source is projected along it: a zero vector names no line.
            if d.iter().map(|v| v * v).sum::<f64>().sqrt() < 1e-12 {
                return Err(DragError::Constraint {
                    at: at("direction"),
                    message: format!(
                        "{d:?} has no length; give the direction to project the source along, or leave it out (then along ∇f)"
                    ),
                });
            }
        }
        let d = &derivatives(field, &theta, std::slice::from_ref(point))[0];
        if !d.value.is_finite() || !d.grad.iter().chain(&d.hess).all(|v| v.is_finite()) {
            return Err(DragError::NotTwiceDifferentiable {
                at: at(pname),
                point: point.clone(),
            });
        }
        let glen = d.grad.iter().map(|v| v * v).sum::<f64>().sqrt();
        // Where the gradient vanishes (a centre, a polygon's edge) `|f| / |∇f|` means
        // nothing; `|f|` is the distance for the distance fields this is used on.
        let flat = glen < FLAT;
        let dist = if flat {
            d.value.abs()
        } else {
            d.value.abs() / glen
        };
        let (source, given) = if flat && dist <= NEAR_SURFACE {
            // On a crease of the field (a polygon's edge, whose exact distance has
            // |∇f| = 0 on the edge itself): step off it by a hair, where it has a normal.
            let p = off_crease(field, &theta, point).ok_or_else(|| DragError::Constraint {
                at: at(pname),
                message: format!(
                    "{point:?} is {dist:.1e} from the surface, but |∇f| = {glen:.1e} there and around it (a corner or a crease of the field), so its normal is not defined; move the point a little along the surface"
                ),
            })?;
            notes.push(format!(
                "{}: {point:?} is on a crease of the field (|∇f| = {glen:.1e}); moved to {p:?}, where its normal is defined",
                at(pname)
            ));
            (p, Some(point.clone()))
        } else if dist <= ON_SURFACE {
            (point.clone(), None)
        } else if dist <= NEAR_SURFACE {
            let p = project(field, &theta, point, dir.map(|v| v.as_slice()), &at(pname))?;
            notes.push(format!(
                "{}: {point:?} was {dist:.4} from the surface; projected to {p:?}",
                at(pname)
            ));
            (p, Some(point.clone()))
        } else {
            return Err(DragError::Constraint {
                at: at(pname),
                message: if flat {
                    format!(
                        "{point:?} is not on the surface: f = {:.4} and |∇f| = {glen:.1e} there (a centre of the field), so it is about |f| = {dist:.4} away (at most {NEAR_SURFACE} is projected)",
                        d.value
                    )
                } else {
                    format!(
                        "{point:?} is not on the surface: f = {:.4}, about {dist:.4} away (at most {NEAR_SURFACE} is projected)",
                        d.value
                    )
                },
            });
        };
        // A floating point moves freely by default (as in the reference problem, docs/method.md); a
        // level-set weight keeps it on the surface as it moves.
        let level_default = if kind == Kind::Floating { 0.0 } else { 1.0 };
        let level_set = check_weight(
            terms.level_set.unwrap_or(level_default),
            &at("terms.level_set"),
        )?;
        let orientation = check_weight(terms.orientation.unwrap_or(0.0), &at("terms.orientation"))?;
        let (curvature, alpha) = match &terms.curvature {
            Some(k) => (check_weight(k.weight(), &at("terms.curvature"))?, k.alpha()),
            None => (0.0, Alpha::default()),
        };
        // Built in code rather than read from a file, α has not met its range yet.
        if let Alpha::Scale(a) = alpha
            && let Err(message) = Alpha::scale(a)
        {
            return Err(DragError::Constraint {
                at: at("terms.curvature.alpha"),
                message,
            });
        }
        let (tilt, rot) = match &terms.tilt {
            Some(t) => (
                check_weight(t.weight, &at("terms.tilt"))?,
                rotation(dim, t.angle_deg, t.axis.as_deref(), &at("terms.tilt"))?,
            ),
            None => (
                0.0,
                (0..dim * dim)
                    .map(|k| if k / dim == k % dim { 1.0 } else { 0.0 })
                    .collect(),
            ),
        };
        if level_set + orientation + tilt + curvature == 0.0 {
            return Err(DragError::Constraint {
                at: at("terms"),
                message: format!(
                    "every weight is 0, so this {} does nothing; give it a level_set, orientation, tilt or curvature weight",
                    match kind {
                        Kind::Drag => "drag",
                        Kind::Pin => "pin",
                        Kind::Floating => "floating point",
                    }
                ),
            });
        }
        let d0 = &derivatives(field, &theta, std::slice::from_ref(&source))[0];
        let n0 = normal(&d0.grad);
        let tilted_n0 = (0..dim)
            .map(|r| (0..dim).map(|k| rot[r * dim + k] * n0[k]).sum())
            .collect();
        let target = target.cloned().unwrap_or_else(|| source.clone());
        let k0 = curvatures(&d0.grad, &d0.hess);
        // Relative curvature (spec.rs): w (κ − ακ⁰)² / s² is the weight divided by s².
        let curvature = match &terms.curvature {
            Some(k) if k.relative() => {
                let s = k0.iter().fold(1.0f64, |m, k| m.max(k.abs()));
                if s > 1.0 {
                    notes.push(format!(
                        "{}: relative curvature, the weight {curvature} divided by the curvature scale {s:.3}²",
                        at("terms.curvature")
                    ));
                }
                curvature / (s * s)
            }
            _ => curvature,
        };
        out.push(Constraint {
            kind,
            source,
            target,
            terms: Terms {
                level_set,
                orientation,
                tilt,
                curvature,
                alpha,
            },
            given,
            f0: d0.value,
            n0,
            tilted_n0,
            k0,
        });
    }
    Ok((out, notes))
}
