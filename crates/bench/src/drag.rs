//! `idrag bench drag`: drags with ground truth on procedural models (the paper
//! reports none). A case is (model, θ₀, θ*, feature points): each feature is a
//! point the model's own parametrisation defines at any θ (the first crossing of
//! the surface along a ray whose origin and direction are functions of θ: a petal
//! tip, a cup's rim, a corner), so its true new position is known. The case drags
//! the features from their θ₀ positions to their θ* positions; an edit is judged by
//! where the same features are at the edited θ, and by the edited shape's Chamfer
//! distance to θ*'s shape.
//!
//! A case has fewer features than free parameters, so many θ can meet it exactly;
//! [`CaseMode::Unique`] freezes every parameter the case did not move, so that θ* is
//! its one exact answer, and the results say how often each method finds it. Each
//! case is also put in strata: tangential or normal drags (the drag mostly along
//! the surface or across it), and whether θ* keeps the local shape at the features
//! (relative |Δκ| ≤ 2 % and the normal within 1°) or changes it; features on flat
//! regions (|κ| < 0.1 everywhere at the point) are flagged.

use super::{dist, median};
use idrag_app::bundle::surface;
use idrag_app::{Result, invalid, refuse};
use idrag_drag::{EditSpec, Method, Optimizer, SolveOptions, solve};
use idrag_field::ProceduralField;
use idrag_mesh::{MeshOptions, ZeroSet, mesh_zero_set};
use idrag_sdf::first_sign_change;
use idrag_shape::Model;
use idrag_shape::ProceduralSdf;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Instant;

/// What the drag benchmark runs.
#[derive(Clone, Debug)]
pub struct DragBenchOptions {
    /// Cases per model.
    pub cases: usize,
    pub seed: u64,
    /// Only these models; empty: all with features.
    pub models: Vec<String>,
    /// Solver iterations per edit (with the stopping rule on).
    pub iterations: usize,
    pub curvature: CurvatureForm,
    pub mode: CaseMode,
    /// Adam (with `iterations` and a stopping rule) or Levenberg–Marquardt (its defaults).
    pub solver: Optimizer,
}

/// Which parameters an edit may move.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CaseMode {
    /// All of them (the cases' features do not pin θ* down).
    #[default]
    Free,
    /// Only those the case moved: θ* is the one exact answer.
    Unique,
}

impl CaseMode {
    /// [`CaseMode::Unique`] when `unique` is set (a front end's `--unique` flag).
    pub fn unique_if(unique: bool) -> CaseMode {
        if unique {
            CaseMode::Unique
        } else {
            CaseMode::Free
        }
    }
}

/// The curvature term of the full method.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CurvatureForm {
    /// The paper's: `w (κ − κ⁰)²`.
    Absolute,
    /// The residual divided by the source's curvature scale.
    Relative,
}

/// A ray `(origin, direction)` at θ, read through a parameter accessor.
type Ray = fn(&dyn Fn(&str) -> f64) -> ([f64; 3], [f64; 3]);

struct Feature {
    name: &'static str,
    ray: Ray,
}

struct Bench {
    model: &'static str,
    /// Parameters the cases vary (others stay at their defaults).
    vary: &'static [&'static str],
    features: Vec<Feature>,
}

fn benches() -> Vec<Bench> {
    vec![
        Bench {
            model: "circle",
            vary: &["radius", "cx", "cy"],
            features: vec![
                Feature {
                    name: "point at 0.3 rad",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [0.3f64.cos(), 0.3f64.sin(), 0.0]),
                },
                Feature {
                    name: "point at 2 rad",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [2f64.cos(), 2f64.sin(), 0.0]),
                },
            ],
        },
        Bench {
            model: "ellipse",
            vary: &["radius", "sx", "sy", "cx"],
            features: vec![
                Feature {
                    name: "tip",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [1.0, 0.0, 0.0]),
                },
                Feature {
                    name: "top",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [0.0, 1.0, 0.0]),
                },
            ],
        },
        Bench {
            model: "rounded-rect",
            vary: &["hx", "hy", "radius"],
            features: vec![
                Feature {
                    name: "corner (diagonal)",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [v("hx"), v("hy"), 0.0]),
                },
                Feature {
                    name: "side",
                    ray: |v| ([v("cx"), v("cy"), 0.0], [1.0, 0.0, 0.0]),
                },
            ],
        },
        Bench {
            model: "emoji",
            vary: &[
                "neutral",
                "happy",
                "sad",
                "surprised",
                "angry",
                "laughing",
                "skeptical",
            ],
            features: vec![
                Feature {
                    name: "left brow, top",
                    ray: |_| ([-0.28, 0.7, 0.0], [0.0, -1.0, 0.0]),
                },
                Feature {
                    name: "lower lip",
                    ray: |_| ([0.0, -0.7, 0.0], [0.0, 1.0, 0.0]),
                },
            ],
        },
        Bench {
            model: "flower",
            vary: &["rotation", "opening", "length", "thickness", "width"],
            features: vec![
                Feature {
                    name: "petal tip",
                    ray: |v| {
                        let d = petal_axis(v);
                        ([0.2 * d[0], 0.1 + 0.2 * d[1], 0.2 * d[2]], d)
                    },
                },
                Feature {
                    name: "petal top",
                    ray: |v| {
                        let (o, r) = (v("opening"), v("rotation"));
                        let a = petal_axis(v);
                        let s = 0.06 + 0.5 * v("length");
                        let n = [-r.cos() * o.sin(), o.cos(), r.sin() * o.sin()];
                        ([s * a[0], 0.1 + s * a[1], s * a[2]], n)
                    },
                },
            ],
        },
        Bench {
            model: "cup",
            vary: &["radius", "wall", "height", "taper", "rim"],
            features: vec![
                Feature {
                    name: "rim top",
                    ray: |v| {
                        // The top of the rim's half-round, over the wall's middle.
                        ([-v("radius"), 1.0, 0.0], [0.0, -1.0, 0.0])
                    },
                },
                Feature {
                    name: "outer wall at 40 %",
                    ray: |v| ([-1.0, v("height") * -0.1, 0.0], [1.0, 0.0, 0.0]),
                },
            ],
        },
        Bench {
            model: "snowman",
            vary: &[
                "body_y",
                "head_y",
                "body_radius",
                "head_radius",
                "hat_radius",
                "hat_height",
            ],
            features: vec![
                Feature {
                    name: "hat top",
                    ray: |_| ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]),
                },
                Feature {
                    name: "body bottom",
                    ray: |_| ([0.0, -1.0, 0.0], [0.0, 1.0, 0.0]),
                },
                Feature {
                    name: "head side",
                    ray: |v| ([-1.0, v("head_y"), 0.0], [1.0, 0.0, 0.0]),
                },
            ],
        },
        Bench {
            model: "house",
            vary: &["width", "depth", "wall_height", "roof_height", "base_y"],
            features: vec![
                Feature {
                    name: "ridge",
                    ray: |_| ([-0.1, 1.0, 0.0], [0.0, -1.0, 0.0]),
                },
                Feature {
                    name: "facade",
                    ray: |v| {
                        let x = -0.5 * (v("door_width") + v("window_x") - v("window_size"));
                        ([x, v("base_y") + 0.12, 1.0], [0.0, 0.0, -1.0])
                    },
                },
                Feature {
                    name: "side wall",
                    ray: |v| {
                        (
                            [1.0, v("base_y") + 0.5 * v("wall_height"), 0.05],
                            [-1.0, 0.0, 0.0],
                        )
                    },
                },
            ],
        },
        Bench {
            model: "table",
            vary: &[],
            features: vec![Feature {
                name: "top, centre",
                ray: |_| ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]),
            }],
        },
        Bench {
            model: "vase",
            vary: &[],
            features: vec![Feature {
                name: "belly",
                ray: |v| {
                    let h = v("height");
                    ([0.0, h * (v("h_belly") - 0.5), -1.0], [0.0, 0.0, 1.0])
                },
            }],
        },
    ]
}

/// The flower's petal axis (petal 0): `R_y(rotation) R_z(opening) x̂` in the
/// model's rotation convention.
fn petal_axis(v: &dyn Fn(&str) -> f64) -> [f64; 3] {
    let (o, r) = (v("opening"), v("rotation"));
    [r.cos() * o.cos(), o.sin(), -r.sin() * o.cos()]
}

/// The first crossing of the surface along the feature's ray at θ, within length 2.5.
fn crossing(model: &Model, theta: &[f64], f: &Feature) -> Option<Vec<f64>> {
    let v = |n: &str| model.param_index(n).map(|i| theta[i]).unwrap_or(f64::NAN);
    let (o, d) = (f.ray)(&v);
    let dim = model.dim as usize;
    let value = |x: &[f64]| model.eval_f64(theta, x);
    first_sign_change(&value, &o[..dim], &d[..dim], 0.0, 2.5, 0.004)
}

/// Chamfer (mean distance) between the shapes at two θ: 3D marching cubes at
/// 48³, 2D marching squares at 192².
fn chamfer(model: &Model, a: &[f64], b: &[f64]) -> Result<f64> {
    let sdf = |t: &[f64]| ProceduralSdf {
        model,
        theta: t.iter().map(|&v| v as f32).collect(),
    };
    if model.dim == 2 {
        let contour = |t: &[f64]| -> Result<idrag_mesh::Contours> {
            let meshed = mesh_zero_set(&sdf(t), &MeshOptions::at(192), &mut |_| {})?;
            match meshed.zero_set {
                ZeroSet::Contour(c) => Ok(c.into()),
                ZeroSet::Surface(_) => invalid!("a 2D model meshed as a surface"),
            }
        };
        let (r, _) = idrag_mesh::contour_metrics(&contour(a)?, &contour(b)?, 4000, 128);
        return Ok(r.chamfer_l1);
    }
    let (ma, mb) = (surface(&sdf(a), 48)?, surface(&sdf(b), 48)?);
    Ok(idrag_mesh::chamfer(&ma, &mb, idrag_mesh::Sampling::DEFAULT).chamfer_l1)
}

/// One method's outcome on a case of the drag benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// Mean distance of the features from where θ* puts them.
    pub feature_error: f64,
    /// The same over the mean drag length.
    pub feature_error_scaled: f64,
    pub chamfer: f64,
    pub ms: f64,
    pub iterations: usize,
    pub stop_reason: idrag_drag::StopReason,
    pub theta: Vec<f64>,
    /// Whether θ is θ* (every parameter within 1e-3 of its range).
    pub exact: bool,
}

/// A case and both methods' outcomes.
#[derive(Clone, Debug, Serialize)]
pub struct CaseResult {
    pub model: &'static str,
    pub theta0: Vec<f64>,
    pub theta_star: Vec<f64>,
    pub features: Vec<&'static str>,
    pub drag_length: f64,
    pub tangential: bool,
    /// θ* keeps the local shape at every feature.
    pub preserved: bool,
    /// Some feature lies where the surface is flat.
    pub flat: bool,
    pub ours: Outcome,
    pub baseline: Outcome,
}

/// The unit normal and the principal curvatures of the model at θ at each point.
fn local_frames(model: &Model, theta: &[f64], points: &[Vec<f64>]) -> Vec<Frame> {
    use idrag_field::curvature::{curvatures, normal};
    let f = ProceduralField::new(model.clone(), theta.to_vec());
    idrag_field::reference::derivatives(&f, theta, points)
        .iter()
        .map(|d| (normal(&d.grad), curvatures(&d.grad, &d.hess)))
        .collect()
}

/// A surface point's unit normal and principal curvatures.
type Frame = (Vec<f64>, Vec<f64>);

/// Whether θ* keeps the local shape at the features (relative |Δκ| ≤ 2 %, the normal
/// within 1°), from the frames at the sources (θ₀) and at the targets (θ*), and
/// whether any feature is on a flat region.
fn local_shape(before: &[Frame], after: &[Frame]) -> (bool, bool) {
    let (mut preserved, mut flat) = (true, false);
    for ((n0, k0), (n1, k1)) in before.iter().zip(after) {
        let scale = k0.iter().fold(1.0f64, |m, k| m.max(k.abs()));
        let dk = k0
            .iter()
            .zip(k1)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let cos: f64 = n0.iter().zip(n1).map(|(a, b)| a * b).sum();
        preserved &= dk / scale <= 0.02 && cos.clamp(-1.0, 1.0).acos().to_degrees() <= 1.0;
        flat |= k0.iter().all(|k| k.abs() < 0.1);
    }
    (preserved, flat)
}

/// FNV-1a of a name: a seed offset that does not change between builds.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// What [`drag_bench`] measured: a summary per model, over all cases and over the
/// strata of cases (`tangential`, `preserved`, ...), and every case.
#[derive(Clone, Debug, Serialize)]
pub struct DragBench {
    pub seed: u64,
    pub cases_per_model: usize,
    pub solver: &'static str,
    pub mode: String,
    pub models: BTreeMap<&'static str, DragSummary>,
    pub overall: DragSummary,
    pub strata: BTreeMap<&'static str, DragSummary>,
    pub case_results: Vec<CaseResult>,
}

/// Medians and shares over a set of cases, ours against the baseline.
#[derive(Clone, Debug, Serialize)]
pub struct DragSummary {
    pub cases: usize,
    pub tangential_cases: usize,
    pub preserved_cases: usize,
    pub flat_cases: usize,
    pub median_feature_error_ours: f64,
    pub median_feature_error_baseline: f64,
    pub median_feature_error_scaled_ours: f64,
    pub median_feature_error_scaled_baseline: f64,
    pub median_chamfer_ours: f64,
    pub median_chamfer_baseline: f64,
    /// Better / worse by more than 1e-4 (mean feature error, Chamfer); the rest are ties.
    pub share_ours_better: f64,
    pub share_ours_worse: f64,
    pub share_ours_better_chamfer: f64,
    pub share_ours_worse_chamfer: f64,
    pub share_exact_ours: f64,
    pub share_exact_baseline: f64,
    pub median_ms_per_edit_ours: f64,
    pub median_ms_per_edit_baseline: f64,
}

/// Runs the benchmark; `model_done` gets each model's summary as it finishes.
pub fn drag_bench(
    a: &DragBenchOptions,
    model_done: &mut dyn FnMut(&str, &DragSummary),
) -> Result<DragBench> {
    let known: Vec<&str> = benches().iter().map(|b| b.model).collect();
    for m in &a.models {
        if !known.contains(&m.as_str()) {
            return refuse!(
                "model",
                "`{m}` has no drag features here (models: {})",
                known.join(", ")
            );
        }
    }
    if a.cases == 0 {
        return refuse!("cases", "must be at least 1");
    }
    let mut per_model = BTreeMap::new();
    let mut all: Vec<CaseResult> = Vec::new();
    for b in benches() {
        if !a.models.is_empty() && !a.models.iter().any(|m| m == b.model) {
            continue;
        }
        // One stream per model, so that a model's cases depend only on the seed and
        // the model (not on which models ran before it, or on `--model`).
        let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed ^ name_hash(b.model));
        let model = idrag_shape::families::builtin(b.model)?;
        let theta0 = model.defaults();
        let vary: Vec<usize> = if b.vary.is_empty() {
            (0..model.params.len()).collect()
        } else {
            b.vary
                .iter()
                .map(|n| model.param_index(n))
                .collect::<Result<_, _>>()?
        };
        let mut rows: Vec<CaseResult> = Vec::new();
        let mut attempts = 0;
        while rows.len() < a.cases && attempts < 50 * a.cases {
            attempts += 1;
            // θ*: one or two parameters moved by up to 15 % of their range.
            let mut target = theta0.clone();
            for _ in 0..rng.random_range(1..=2) {
                let k = vary[rng.random_range(0..vary.len())];
                let p = &model.params[k];
                let d = rng.random_range(-0.15..0.15) * (p.max - p.min);
                target[k] = (target[k] + d).clamp(p.min, p.max);
            }
            // One or two features.
            let n = rng.random_range(1..=b.features.len().min(2));
            let mut chosen: Vec<&Feature> = Vec::new();
            while chosen.len() < n {
                let f = &b.features[rng.random_range(0..b.features.len())];
                if !chosen.iter().any(|c| c.name == f.name) {
                    chosen.push(f);
                }
            }
            let pairs: Option<Vec<(Vec<f64>, Vec<f64>)>> = chosen
                .iter()
                .map(|f| Some((crossing(&model, &theta0, f)?, crossing(&model, &target, f)?)))
                .collect();
            let Some(pairs) = pairs else { continue };
            if pairs.iter().all(|(p, q)| dist(p, q) < 0.005) {
                continue;
            }
            let field = ProceduralField::new(model.clone(), theta0.clone());
            let (sources, targets): (Vec<Vec<f64>>, Vec<Vec<f64>>) = pairs.iter().cloned().unzip();
            let at_sources = local_frames(&model, &theta0, &sources);
            // Tangential if the drag is mostly along the surface at its source.
            let tangential = pairs.iter().zip(&at_sources).any(|((p, q), (n, _))| {
                let m = dist(p, q).max(1e-12);
                let along: f64 = n
                    .iter()
                    .zip(p.iter().zip(q))
                    .map(|(n, (a, b))| n * (b - a))
                    .sum();
                (along / m).abs() < 0.5
            });
            let fmt = |v: &[f64]| {
                format!(
                    "[{}]",
                    v.iter()
                        .map(|x| format!("{x:.6}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            };
            let curvature = match a.curvature {
                CurvatureForm::Absolute => "0.01",
                CurvatureForm::Relative => r#"{"weight": 0.01, "relative": true}"#,
            };
            let constraints: Vec<String> = pairs
                .iter()
                .map(|(p, q)| {
                    format!(
                        r#"{{"kind": "drag", "source": {}, "target": {}, "terms": {{"level_set": 1.0, "orientation": 0.01, "curvature": {curvature}}}}}"#,
                        fmt(p),
                        fmt(q)
                    )
                })
                .collect();
            let solver = match a.solver {
                Optimizer::Adam => format!(
                    r#"{{"method": "adam", "iterations": {}, "learning_rate": 0.003, "stop_tolerance": 1e-5, "stop_window": 50}}"#,
                    a.iterations
                ),
                Optimizer::Lm => r#"{"method": "lm"}"#.to_string(),
            };
            let mut spec = EditSpec::from_json(&format!(
                r#"{{"constraints": [{}], "solver": {solver}}}"#,
                constraints.join(", "),
            ))?;
            if a.mode == CaseMode::Unique {
                spec.freeze = (0..model.params.len())
                    .filter(|&i| target[i] == theta0[i])
                    .map(|i| model.params[i].name.clone())
                    .collect();
            }
            let drag_length =
                pairs.iter().map(|(p, q)| dist(p, q)).sum::<f64>() / pairs.len() as f64;
            let run = |method: Method| -> Result<Outcome> {
                let t = Instant::now();
                let options = SolveOptions {
                    method,
                    ..Default::default()
                };
                let e = solve(&field, &spec, options)?;
                let ms = t.elapsed().as_secs_f64() * 1e3;
                let errs: Vec<f64> = chosen
                    .iter()
                    .zip(&pairs)
                    .map(|(f, (_, q))| {
                        crossing(&model, &e.theta, f).map_or(f64::INFINITY, |x| dist(&x, q))
                    })
                    .collect();
                let feature_error = errs.iter().sum::<f64>() / errs.len() as f64;
                let exact = model
                    .params
                    .iter()
                    .enumerate()
                    .all(|(i, p)| (e.theta[i] - target[i]).abs() <= 1e-3 * (p.max - p.min));
                Ok(Outcome {
                    feature_error,
                    feature_error_scaled: feature_error / drag_length,
                    chamfer: chamfer(&model, &e.theta, &target)?,
                    ms,
                    iterations: e.report.iterations,
                    stop_reason: e.report.stop_reason,
                    theta: e.theta,
                    exact,
                })
            };
            let (ours, baseline) = (run(Method::Full)?, run(Method::Baseline)?);
            let (preserved, flat) =
                local_shape(&at_sources, &local_frames(&model, &target, &targets));
            rows.push(CaseResult {
                model: b.model,
                theta0: theta0.clone(),
                theta_star: target,
                features: chosen.iter().map(|f| f.name).collect(),
                drag_length,
                tangential,
                preserved,
                flat,
                ours,
                baseline,
            });
        }
        let summary = summarise(&rows);
        model_done(b.model, &summary);
        per_model.insert(b.model, summary);
        all.extend(rows);
    }
    let overall = summarise(&all);
    let stratum = |keep: &dyn Fn(&CaseResult) -> bool| {
        summarise(&all.iter().filter(|c| keep(c)).cloned().collect::<Vec<_>>())
    };
    let strata = BTreeMap::from([
        ("tangential", stratum(&|c| c.tangential)),
        ("normal", stratum(&|c| !c.tangential)),
        ("preserved", stratum(&|c| c.preserved)),
        ("changed", stratum(&|c| !c.preserved)),
        (
            "preserved_tangential",
            stratum(&|c| c.preserved && c.tangential),
        ),
        ("not_flat", stratum(&|c| !c.flat)),
    ]);
    Ok(DragBench {
        seed: a.seed,
        cases_per_model: a.cases,
        solver: a.solver.name(),
        mode: format!("{:?}", a.mode).to_lowercase(),
        models: per_model,
        overall,
        strata,
        case_results: all,
    })
}

fn summarise(rows: &[CaseResult]) -> DragSummary {
    let col =
        |f: &dyn Fn(&CaseResult) -> f64| -> f64 { median(&rows.iter().map(f).collect::<Vec<_>>()) };
    let share = |f: &dyn Fn(&CaseResult) -> bool| {
        if rows.is_empty() {
            f64::NAN
        } else {
            rows.iter().filter(|r| f(r)).count() as f64 / rows.len() as f64
        }
    };
    DragSummary {
        cases: rows.len(),
        tangential_cases: rows.iter().filter(|r| r.tangential).count(),
        preserved_cases: rows.iter().filter(|r| r.preserved).count(),
        flat_cases: rows.iter().filter(|r| r.flat).count(),
        median_feature_error_ours: col(&|r| r.ours.feature_error),
        median_feature_error_baseline: col(&|r| r.baseline.feature_error),
        median_feature_error_scaled_ours: col(&|r| r.ours.feature_error_scaled),
        median_feature_error_scaled_baseline: col(&|r| r.baseline.feature_error_scaled),
        median_chamfer_ours: col(&|r| r.ours.chamfer),
        median_chamfer_baseline: col(&|r| r.baseline.chamfer),
        share_ours_better: share(&|r| r.ours.feature_error < r.baseline.feature_error - 1e-4),
        share_ours_worse: share(&|r| r.ours.feature_error > r.baseline.feature_error + 1e-4),
        share_ours_better_chamfer: share(&|r| r.ours.chamfer < r.baseline.chamfer - 1e-4),
        share_ours_worse_chamfer: share(&|r| r.ours.chamfer > r.baseline.chamfer + 1e-4),
        share_exact_ours: share(&|r| r.ours.exact),
        share_exact_baseline: share(&|r| r.baseline.exact),
        median_ms_per_edit_ours: col(&|r| r.ours.ms),
        median_ms_per_edit_baseline: col(&|r| r.baseline.ms),
    }
}

/// One line of a summary, as `idrag bench drag` prints it.
pub fn summary_line(s: &DragSummary) -> String {
    let pct = |v: f64| 100.0 * v;
    format!(
        "cases {:>3} (tangential {:>2})  feature error ours {:.4} / baseline {:.4} (per drag length {:.3} / {:.3})  chamfer ours {:.4} / baseline {:.4}  ours better / worse: feature {:>5.1} / {:>5.1} %, chamfer {:>5.1} / {:>5.1} %  exact ours {:>5.1} % / baseline {:>5.1} %  ms/edit {:.1} / {:.1}",
        s.cases,
        s.tangential_cases,
        s.median_feature_error_ours,
        s.median_feature_error_baseline,
        s.median_feature_error_scaled_ours,
        s.median_feature_error_scaled_baseline,
        s.median_chamfer_ours,
        s.median_chamfer_baseline,
        pct(s.share_ours_better),
        pct(s.share_ours_worse),
        pct(s.share_ours_better_chamfer),
        pct(s.share_ours_worse_chamfer),
        pct(s.share_exact_ours),
        pct(s.share_exact_baseline),
        s.median_ms_per_edit_ours,
        s.median_ms_per_edit_baseline,
    )
}
