//! `idrag bench drag`: drags with ground truth on procedural models (the paper
//! reports none). A case is (model, θ₀, θ*, feature points): each feature is a
//! point the model's own parametrisation defines at any θ (the first crossing of
//! the surface along a ray whose origin and direction are functions of θ: a petal
//! tip, a cup's rim, a corner), so its true new position is known. The case drags
//! the features from their θ₀ positions to their θ* positions; an edit is judged by
//! where the same features are at the edited θ, and by the edited shape's Chamfer
//! distance to θ*'s shape.

use super::median;
use crate::bundle::surface;
use crate::{Result, invalid};
use idrag_drag::{EditSpec, Method, SolveOptions, solve};
use idrag_field::ProceduralField;
use idrag_mesh::{MeshOptions, ZeroSet, mesh_zero_set};
use idrag_sdf::first_sign_change;
use idrag_shape::Model;
use idrag_shape::ProceduralSdf;
use rand::{Rng, SeedableRng};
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

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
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
    Ok(idrag_mesh::chamfer(&ma, &mb, 4000, 7).chamfer_l1)
}

/// One method's outcome on a case.
#[derive(Clone, Copy)]
struct Outcome {
    feature_error: f64,
    chamfer: f64,
    ms: f64,
}

/// FNV-1a of a name: a seed offset that does not change between builds.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Runs the benchmark; `model_done` gets each model's summary as it finishes.
/// Returns `{"seed", "cases_per_model", "models": {name: summary}, "overall"}`.
pub fn drag_bench(
    a: &DragBenchOptions,
    model_done: &mut dyn FnMut(&str, &serde_json::Value),
) -> Result<serde_json::Value> {
    let known: Vec<&str> = benches().iter().map(|b| b.model).collect();
    for m in &a.models {
        if !known.contains(&m.as_str()) {
            return invalid!(
                "--model `{m}` has no drag features here (models: {})",
                known.join(", ")
            );
        }
    }
    if a.cases == 0 {
        return invalid!("--cases must be at least 1");
    }
    let mut per_model = serde_json::Map::new();
    let mut all: Vec<(Outcome, Outcome, bool)> = Vec::new();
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
        let mut rows: Vec<(Outcome, Outcome, bool)> = Vec::new();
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
            // Tangential if the drag is mostly along the surface at its source.
            let tangential = pairs.iter().any(|(p, q)| {
                let d =
                    &idrag_field::reference::derivatives(&field, &theta0, std::slice::from_ref(p))
                        [0];
                let g = idrag_field::curvature::normal(&d.grad);
                let m = dist(p, q).max(1e-12);
                let along: f64 = g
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
            let spec = EditSpec::from_json(&format!(
                r#"{{"constraints": [{}], "solver": {{"iterations": {}, "learning_rate": 0.003, "stop_tolerance": 1e-5, "stop_window": 50}}}}"#,
                constraints.join(", "),
                a.iterations
            ))?;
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
                Ok(Outcome {
                    feature_error: errs.iter().sum::<f64>() / errs.len() as f64,
                    chamfer: chamfer(&model, &e.theta, &target)?,
                    ms,
                })
            };
            let (ours, base) = (run(Method::Full)?, run(Method::Baseline)?);
            rows.push((ours, base, tangential));
        }
        let summary = summarise(&rows);
        model_done(b.model, &summary);
        per_model.insert(b.model.to_string(), summary);
        all.extend(rows);
    }
    let overall = summarise(&all);
    Ok(
        serde_json::json!({"seed": a.seed, "cases_per_model": a.cases, "models": per_model, "overall": overall}),
    )
}

fn summarise(rows: &[(Outcome, Outcome, bool)]) -> serde_json::Value {
    let col = |f: &dyn Fn(&(Outcome, Outcome, bool)) -> f64| -> f64 {
        median(&mut rows.iter().map(f).collect::<Vec<_>>())
    };
    // Better / worse by more than 1e-4 in mean feature error; the rest are ties.
    let better = rows
        .iter()
        .filter(|(o, b, _)| o.feature_error < b.feature_error - 1e-4)
        .count();
    let worse = rows
        .iter()
        .filter(|(o, b, _)| o.feature_error > b.feature_error + 1e-4)
        .count();
    serde_json::json!({
        "cases": rows.len(),
        "tangential_cases": rows.iter().filter(|r| r.2).count(),
        "median_feature_error_ours": col(&|r| r.0.feature_error),
        "median_feature_error_baseline": col(&|r| r.1.feature_error),
        "median_chamfer_ours": col(&|r| r.0.chamfer),
        "median_chamfer_baseline": col(&|r| r.1.chamfer),
        "share_ours_better": if rows.is_empty() { f64::NAN } else { better as f64 / rows.len() as f64 },
        "share_ours_worse": if rows.is_empty() { f64::NAN } else { worse as f64 / rows.len() as f64 },
        "median_ms_per_edit_ours": col(&|r| r.0.ms),
        "median_ms_per_edit_baseline": col(&|r| r.1.ms),
    })
}
