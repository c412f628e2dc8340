//! The conformance suite every derivative path runs (feature `conformance`, as
//! fidget exports its own): on fixed problems — procedural models in 2D and 3D,
//! small decoders in 2D, 3D and with DeepSDF's re-injected input; a drag, pins and a
//! floating point with every term — a path's energy, terms, values `f`, gradients
//! `∇f`, Hessians `∇²f` and principal curvatures at the points, and its `∂E/∂θ` and
//! `∂E/∂x`, agree with the reference path (stacked burn autodiff in f64); its `∂E/∂θ`
//! and `∂E/∂x` also agree with central finite differences of its own energy, and the
//! reference path's `f`, `∇f`, `∇²f` with central differences of the field's value. One macro, [`energy_path_conformance!`](crate::energy_path_conformance),
//! turns a path constructor into a test.

use crate::constraint::{Constraint, Kind, Terms};
use crate::energy::{Evaluation, evaluate, residuals};
use crate::path::{At, EnergyPath};
use burn_backend::FloatDType;
use idrag_field::curvature::{curvatures, normal};
use idrag_field::{Field, NeuralField, ProceduralField};

/// One problem: constraints with their θ₀ quantities, and the θ and points at which
/// the paths are compared (moved off θ₀ so that every term is non-zero).
pub struct Case {
    pub name: String,
    pub constraints: Vec<Constraint>,
    pub theta: Vec<f64>,
    pub xs: Vec<Vec<f64>>,
}

/// How close a path must come.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// Relative, against the reference path.
    pub agree: f64,
    /// Relative, of the gradients against central differences of the path's own
    /// energy (`None`: the path's precision is too low for differences, f32).
    pub differences: Option<f64>,
}

/// A constraint with its θ₀ quantities at `source` (tilt target: `n₀` reversed), its
/// target `offset` away along every axis.
pub fn constraint_at(
    f: &impl Field,
    kind: Kind,
    source: Vec<f64>,
    offset: f64,
    terms: Terms,
) -> Constraint {
    let d = &idrag_field::reference::derivatives(f, &f.theta0(), std::slice::from_ref(&source))[0];
    let n0 = normal(&d.grad);
    Constraint {
        kind,
        target: source.iter().map(|v| v + offset).collect(),
        source,
        terms,
        given: None,
        f0: d.value,
        tilted_n0: n0.iter().rev().copied().collect(),
        n0,
        k0: curvatures(&d.grad, &d.hess),
    }
}

/// Weights `(level set, orientation, tilt, curvature)` and the curvature scale α.
pub fn weights(level_set: f64, orientation: f64, tilt: f64, curvature: f64, alpha: f64) -> Terms {
    Terms {
        level_set,
        orientation,
        tilt,
        curvature,
        alpha: crate::Alpha::Scale(alpha),
    }
}

/// A drag with every term, a pin, a floating point and (decoders) a second pin.
fn case(f: &impl Field, name: String, points: &[Vec<f64>], offset: f64, theta: Vec<f64>) -> Case {
    let make = |kind, i: usize, terms| constraint_at(f, kind, points[i].clone(), offset, terms);
    let mut constraints = vec![
        make(Kind::Drag, 0, weights(1.0, 0.3, 0.2, 0.05, 1.5)),
        make(Kind::Pin, 1, weights(1.0, 0.1, 0.0, 0.0, 1.0)),
        make(Kind::Floating, 2, weights(0.5, 0.0, 0.0, 0.1, 1.0)),
    ];
    if points.len() > 3 {
        constraints.push(make(Kind::Pin, 3, weights(2.0, 0.0, 0.0, 0.0, 1.0)));
    }
    let xs = constraints.iter().map(|c| c.target.clone()).collect();
    Case {
        name,
        constraints,
        theta,
        xs,
    }
}

/// The procedural fields of the suite, each with its case: the emoji (2D), the
/// flower and the cup (3D).
pub fn procedural_cases() -> Vec<(ProceduralField, Case)> {
    [
        (
            "emoji",
            vec![vec![0.0, -0.4576], vec![-0.28, 0.478], vec![0.79, 0.1]],
        ),
        (
            "flower",
            vec![
                vec![0.264, 0.266, 0.0],
                vec![-0.1, 0.12, 0.08],
                vec![0.05, -0.2, 0.02],
            ],
        ),
        (
            "cup",
            vec![
                vec![0.38, 0.375, 0.0],
                vec![0.0, -0.4, 0.0],
                vec![-0.35, 0.1, 0.1],
            ],
        ),
    ]
    .into_iter()
    .map(|(name, points)| {
        let m = idrag_shape::families::builtin(name).expect("a built-in model");
        let f = ProceduralField::new(m.clone(), m.defaults());
        let theta = f.theta0().iter().map(|v| v * 1.01).collect();
        let c = case(&f, name.into(), &points, 0.01, theta);
        (f, c)
    })
    .collect()
}

/// The decoders of the suite (3 × 24, latent 5, seed 9): 2D, 3D, and 3D with the
/// input re-injected at layer 2, each with its case.
pub fn decoder_cases() -> Vec<(NeuralField, Case)> {
    [(2, None), (3, None), (3, Some(2))]
        .into_iter()
        .map(|(dim, latent_in)| {
            let mut cfg = idrag_model::DecoderConfig::new(dim)
                .with_hidden(24)
                .with_layers(3)
                .with_latent(5);
            cfg.latent_in = latent_in;
            let dec = cfg.init(&burn::tensor::Device::flex(), 9);
            let z0 = vec![0.05, -0.02, 0.1, 0.03, -0.07];
            let f = NeuralField::new(dec.to_plain(), z0.clone());
            let pt = |a: f64| -> Vec<f64> { (0..dim).map(|c| a + 0.13 * c as f64).collect() };
            let points = [pt(0.1), pt(-0.2), pt(0.3), pt(0.45)];
            let theta = z0.iter().map(|v| v + 0.01).collect();
            let c = case(
                &f,
                format!("decoder {dim}D {latent_in:?}"),
                &points,
                0.02,
                theta,
            );
            (f, c)
        })
        .collect()
}

/// `got` against `want` to `tol` (relative): energy, gradients, and with `full` the
/// terms, values and curvatures.
pub fn agree(got: &Evaluation, want: &Evaluation, tol: f64, full: bool) -> Result<(), String> {
    let close = |a: f64, b: f64, what: &str| {
        if (a - b).abs() <= tol * b.abs().max(1e-6) {
            Ok(())
        } else {
            Err(format!("{what}: {a} vs {b}"))
        }
    };
    let all = |a: &[f64], b: &[f64], what: &str| entries(a, b, tol, what);
    close(got.energy, want.energy, "energy")?;
    all(&got.grad_theta, &want.grad_theta, "∂E/∂θ")?;
    all(&got.grad_x.concat(), &want.grad_x.concat(), "∂E/∂x")?;
    if full {
        for (a, b) in got.terms.iter().zip(&want.terms) {
            close(a.level_set, b.level_set, "level set")?;
            close(a.orientation, b.orientation, "orientation")?;
            close(a.tilt, b.tilt, "tilt")?;
            close(a.curvature, b.curvature, "curvature term")?;
        }
        all(&got.values, &want.values, "f")?;
        all(&got.gradients.concat(), &want.gradients.concat(), "∇f")?;
        all(&got.hessians.concat(), &want.hessians.concat(), "∇²f")?;
        all(&got.curvatures.concat(), &want.curvatures.concat(), "κ")?;
    }
    Ok(())
}

/// A vector's entries against its largest one (to `tol`): entries that cancel to
/// near zero (a Hessian's off-diagonal) carry the rounding of the large ones.
fn entries(a: &[f64], b: &[f64], tol: f64, what: &str) -> Result<(), String> {
    let scale = b.iter().fold(1e-6f64, |m, v| m.max(v.abs()));
    match a
        .iter()
        .zip(b)
        .position(|(a, b)| (*a - *b).abs() > tol * scale)
    {
        None => Ok(()),
        Some(i) => Err(format!("{what}[{i}]: {} vs {}", a[i], b[i])),
    }
}

/// Moves one coordinate of θ or of a point by a step.
type Bump<'a> = &'a dyn Fn(&mut [f64], &mut [Vec<f64>], f64);

/// Checks `path` on `case` of `field` (both methods, both evaluation modes): against
/// the reference path, and its gradients against central differences of its energy.
pub fn check(
    field: &impl Field,
    path: &mut dyn EnergyPath,
    case: &Case,
    baseline: bool,
    tol: Tolerance,
) -> Result<(), String> {
    let (cs, theta, xs) = (&case.constraints, &case.theta, &case.xs);
    let name = path.name();
    let label = |what: String| format!("{} ({name}, baseline {baseline}): {what}", case.name);
    let at = |full: bool| At {
        constraints: cs,
        theta,
        xs,
        baseline,
        full,
    };
    let want = evaluate(field, at(true), false, FloatDType::F64);
    for full in [true, false] {
        let got = path.evaluate(at(full));
        agree(&got, &want, tol.agree, full).map_err(&label)?;
    }
    check_residuals(field, path, case, baseline, tol).map_err(&label)?;
    let Some(fd) = tol.differences else {
        return Ok(());
    };
    let got = path.evaluate(at(false));
    let h = 1e-5;
    let close = |d: f64, g: f64, what: String| {
        if (d - g).abs() <= fd * (g.abs() + got.energy.abs()).max(1e-8) {
            Ok(())
        } else {
            Err(label(format!("{what}: differences {d} vs gradient {g}")))
        }
    };
    // The field's own derivatives at the points, by central differences of its value
    // (step 1e-4, to 1e-3 of the largest entry: near a smooth blend of small radius
    // the differences' error, h² times the fourth derivative, reaches 2e-4).
    let full = path.evaluate(at(true));
    for (i, x) in xs.iter().enumerate() {
        let value = |p: &[f64]| field.value(theta, p);
        let fd =
            &idrag_field::probe_by_differences(x.len(), &value, std::slice::from_ref(x), 1e-4)[0];
        let (g, hs) = (fd.gradient.clone(), fd.hessian.concat());
        let near = |a: &[f64], b: &[f64], what: &str| {
            let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            match a
                .iter()
                .zip(b)
                .find(|(a, b)| (*a - *b).abs() > 1e-3 * scale)
            {
                None => Ok(()),
                Some((a, b)) => Err(label(format!(
                    "{what} at point {i}: {a} vs differences {b}"
                ))),
            }
        };
        near(&full.gradients[i], &g, "∇f")?;
        near(&full.hessians[i], &hs, "∇²f")?;
    }
    // Central differences of the path's energy in one coordinate of θ or of a point.
    let mut central = |theta: &[f64], xs: &[Vec<f64>], bump: Bump<'_>| {
        let mut e = [0.0; 2];
        for (s, e) in [h, -h].into_iter().zip(&mut e) {
            let (mut t, mut x) = (theta.to_vec(), xs.to_vec());
            bump(&mut t, &mut x, s);
            *e = path
                .evaluate(At {
                    constraints: cs,
                    theta: &t,
                    xs: &x,
                    baseline,
                    full: false,
                })
                .energy;
        }
        (e[0] - e[1]) / (2.0 * h)
    };
    for k in 0..theta.len() {
        let d = central(theta, xs, &|t, _, s| t[k] += s);
        close(d, got.grad_theta[k], format!("∂E/∂θ[{k}]"))?;
    }
    for (i, c) in cs.iter().enumerate() {
        if c.kind != Kind::Floating {
            continue;
        }
        for k in 0..c.target.len() {
            let d = central(theta, xs, &|_, x, s| x[i][k] += s);
            close(d, got.grad_x[i][k], format!("∂E/∂x[{i}][{k}]"))?;
        }
    }
    Ok(())
}

/// A test that runs a derivative path through the suite:
/// `energy_path_conformance!(name, cases, |field, constraints, baseline| path, tolerance)`
/// where `cases` is [`procedural_cases`] or [`decoder_cases`] (or a crate's own) and
/// the closure builds the path for one case.
#[macro_export]
macro_rules! energy_path_conformance {
    ($name:ident, $cases:expr, |$f:ident, $cs:ident, $baseline:ident| $make:expr, $tol:expr) => {
        #[test]
        fn $name() {
            for (field, case) in $cases {
                for $baseline in [false, true] {
                    let ($f, $cs) = (&field, &case.constraints[..]);
                    let mut path = $make;
                    $crate::conformance::check($f, &mut *path, &case, $baseline, $tol)
                        .unwrap_or_else(|e| panic!("{e}"));
                }
            }
        }
    };
}

/// The path's residuals: `Σ r² = E`, values and Jacobians against the reference
/// path's (burn autodiff, one backward pass per residual), and with `differences`
/// the Jacobians `∂r/∂θ`, `∂r/∂x` against central differences of its own residuals.
fn check_residuals(
    field: &impl Field,
    path: &mut dyn EnergyPath,
    case: &Case,
    baseline: bool,
    tol: Tolerance,
) -> Result<(), String> {
    let (cs, theta, xs) = (&case.constraints, &case.theta, &case.xs);
    let at = |t: &[f64], x: &[Vec<f64>], path: &mut dyn EnergyPath, jacobian: bool| {
        let x: Vec<Vec<f64>> = x.to_vec();
        path.residuals(
            At {
                constraints: cs,
                theta: t,
                xs: &x,
                baseline,
                full: false,
            },
            jacobian,
        )
    };
    let got = at(theta, xs, path, true);
    let at0 = At {
        constraints: cs,
        theta,
        xs,
        baseline,
        full: false,
    };
    let want = residuals(field, at0, false, FloatDType::F64, true);
    let energy = path
        .evaluate(At {
            constraints: cs,
            theta,
            xs,
            baseline,
            full: false,
        })
        .energy;
    if (got.energy() - energy).abs() > tol.agree * energy.abs().max(1e-6) {
        return Err(format!("Σ r² = {} vs E = {energy}", got.energy()));
    }
    if got.values.len() != want.values.len() || got.owner != want.owner {
        return Err(format!(
            "{} residuals owned by {:?} vs the reference's {} by {:?}",
            got.values.len(),
            got.owner,
            want.values.len(),
            want.owner
        ));
    }
    let all = |a: &[f64], b: &[f64], what: &str| entries(a, b, tol.agree, what);
    all(&got.values, &want.values, "r")?;
    all(&got.d_theta, &want.d_theta, "∂r/∂θ")?;
    all(&got.d_x, &want.d_x, "∂r/∂x")?;
    let Some(fd) = tol.differences else {
        return Ok(());
    };
    let (m, n, d) = (got.values.len(), theta.len(), xs[0].len());
    let h = 1e-5;
    let mut compare = |bump: Bump<'_>, column: &dyn Fn(usize) -> f64, what: String| {
        let mut r = Vec::new();
        for s in [h, -h] {
            let (mut t, mut x) = (theta.clone(), xs.clone());
            bump(&mut t, &mut x, s);
            r.push(at(&t, &x, path, false).values);
        }
        for p in 0..m {
            let diff = (r[0][p] - r[1][p]) / (2.0 * h);
            // Relative to the entry and the residual, as the energy's check is: a
            // residual of 1e7 (a curvature at a sharp rim) loses digits to rounding.
            if (diff - column(p)).abs() > fd * (column(p).abs() + got.values[p].abs()).max(1e-4) {
                return Err(format!(
                    "{what}, residual {p}: differences {diff} vs Jacobian {}",
                    column(p)
                ));
            }
        }
        Ok(())
    };
    for k in 0..n {
        compare(
            &|t, _, s| t[k] += s,
            &|p| got.d_theta[p * n + k],
            format!("∂r/∂θ[{k}]"),
        )?;
    }
    for (i, c) in cs.iter().enumerate() {
        if c.kind != Kind::Floating {
            continue;
        }
        for e in 0..d {
            let column = |p: usize| {
                if got.owner[p] == i {
                    got.d_x[p * d + e]
                } else {
                    0.0
                }
            };
            compare(&|_, x, s| x[i][e] += s, &column, format!("∂r/∂x[{i}][{e}]"))?;
        }
    }
    Ok(())
}
