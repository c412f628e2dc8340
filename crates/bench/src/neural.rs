//! `idrag bench neural-drag`: drags on a trained decoder with ground truth. The
//! training tables and vases are procedural, so an edit's intended result is known:
//! take a training shape with parameters p, move one parameter to get p* (a table's
//! height, top width, depth or thickness; a vase's height, body width, mouth or
//! wall), and drag a feature of the decoded surface (the first crossing of a ray
//! whose origin and direction are functions of the parameters: the top's centre,
//! the middle of a side, the belly) to where the true shape at p* has it. An edit
//! is judged by the Chamfer distance of the edited decoder surface to the true shape
//! at p*, beside the same for the unedited shape (an edit that does not beat it has
//! made things worse), and by its connected components against the truth's (a
//! stretcher torn loose, a broken leg).

use super::{dist, median};
use idrag_app::bundle::surface;
use idrag_app::eval::truth;
use idrag_app::source::{ModelSource, open_editable};
use idrag_app::whole::parts;
use idrag_app::{Context, Editable, Result, invalid, refuse};
use idrag_datasets_gen::{Manifest, ShapeEntry};
use idrag_drag::{EditSpec, Method, Optimizer, SolveOptions};
use idrag_field::Field;
use idrag_mesh::Mesh;
use idrag_model::ShapeDecoder;
use idrag_sdf::{Sdf, first_entry};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// What the neural drag benchmark runs.
#[derive(Clone, Debug)]
pub struct NeuralDragOptions {
    /// A checkpoint trained on a procedural family (tables or vases).
    pub checkpoint: PathBuf,
    pub cases: usize,
    pub seed: u64,
    pub solver: Optimizer,
    /// Marching-cubes resolution of the surfaces compared.
    pub resolution: usize,
    /// LM's continuation length (the solver's default when `None`).
    pub continuation_length: Option<f64>,
    /// The edits' latent prior (none when `None`).
    pub latent_prior: Option<idrag_drag::LatentPriorSpec>,
    /// LM's latent step units.
    pub latent_scale: idrag_drag::LatentScale,
    /// The curvature term's target.
    pub alpha: idrag_drag::Alpha,
    /// LM's trust radius per increment.
    pub trust_radius: Option<f64>,
    /// The metric of LM's step (the solver's default when `None`).
    pub metric: Option<idrag_drag::StepMetric>,
}

impl Default for NeuralDragOptions {
    fn default() -> Self {
        NeuralDragOptions {
            checkpoint: "checkpoints/tables".into(),
            cases: 24,
            seed: 1,
            solver: Optimizer::Lm,
            resolution: 128,
            continuation_length: None,
            latent_prior: None,
            latent_scale: idrag_drag::LatentScale::default(),
            alpha: idrag_drag::Alpha::default(),
            trust_radius: None,
            metric: None,
        }
    }
}

/// A ray `(origin, direction)` from the parameters (read by name).
type Ray = fn(&dyn Fn(&str) -> f64) -> ([f64; 3], [f64; 3]);

/// One kind of edit: the parameter moved, by how much (either sign), and the feature
/// dragged.
struct EditKind {
    param: &'static str,
    delta: (f64, f64),
    feature: &'static str,
    ray: Ray,
    /// Whether the edit changes local shape (a thickness), where the paper's terms
    /// should show.
    local: bool,
}

fn kinds(family: &str) -> Option<Vec<EditKind>> {
    Some(match family {
        "table" => vec![
            EditKind {
                param: "height",
                delta: (0.07, 0.08),
                feature: "top, centre",
                ray: |_| ([0.0, 1.0, 0.0], [0.0, -1.0, 0.0]),
                local: false,
            },
            EditKind {
                param: "top_width",
                delta: (0.04, 0.05),
                feature: "top, middle of the x side",
                ray: |v| {
                    let y = 0.5 * v("height") - 0.5 * v("top_thickness");
                    ([1.0, y, 0.0], [-1.0, 0.0, 0.0])
                },
                local: false,
            },
            EditKind {
                param: "top_depth",
                delta: (0.04, 0.05),
                feature: "top, middle of the z side",
                ray: |v| {
                    let y = 0.5 * v("height") - 0.5 * v("top_thickness");
                    ([0.0, y, 1.0], [0.0, 0.0, -1.0])
                },
                local: false,
            },
            EditKind {
                param: "top_thickness",
                delta: (0.015, 0.02),
                feature: "top, underside centre",
                ray: |_| ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
                local: true,
            },
        ],
        "vase" => vec![
            EditKind {
                param: "height",
                delta: (0.07, 0.08),
                feature: "foot, bottom",
                ray: |_| ([0.0, -1.0, 0.0], [0.0, 1.0, 0.0]),
                local: false,
            },
            EditKind {
                param: "body_width",
                delta: (0.03, 0.04),
                feature: "belly",
                ray: |v| {
                    let h = v("height");
                    ([0.0, h * (v("h_belly") - 0.5), -1.0], [0.0, 0.0, 1.0])
                },
                local: false,
            },
            EditKind {
                param: "r_mouth",
                delta: (0.1, 0.15),
                feature: "mouth, side",
                ray: |v| ([0.0, 0.5 * v("height") - 0.05, -1.0], [0.0, 0.0, 1.0]),
                local: false,
            },
            EditKind {
                param: "wall",
                delta: (0.006, 0.008),
                feature: "belly",
                ray: |v| {
                    let h = v("height");
                    ([0.0, h * (v("h_belly") - 0.5), -1.0], [0.0, 0.0, 1.0])
                },
                local: true,
            },
        ],
        _ => return None,
    })
}

/// The first entry into `sdf` along the ray, within length 2.
fn crossing(sdf: &dyn Sdf, (o, d): ([f64; 3], [f64; 3])) -> Option<Vec<f64>> {
    let t = first_entry(sdf, o, d, 0.0, 2.0, 1000)?.interpolated();
    Some((0..3).map(|k| o[k] + t * d[k]).collect())
}

fn chamfer(a: &Mesh, b: &Mesh) -> f64 {
    idrag_mesh::chamfer(a, b, idrag_mesh::Sampling::DEFAULT).chamfer_l1
}

/// One method's outcome on a case.
#[derive(Clone, Debug, Serialize)]
pub struct NeuralOutcome {
    pub chamfer: f64,
    pub components: usize,
    pub latent_change: f64,
    /// The edited code's distance from the training codes' mean in units of their
    /// spread ([`idrag_field::CodeSpread::distance`]; a training code: about 1).
    pub code_spread: f64,
    pub iterations: usize,
    pub steps: usize,
    /// The metric LM's step was measured in (`None`: Adam).
    pub metric: Option<String>,
    /// Milliseconds from the solve's start to the edited surface at the bench's
    /// resolution (the solve, its parts check, and the mesh, which at 128³ is the
    /// check's own).
    pub ms: f64,
    pub stop_reason: idrag_drag::StopReason,
    /// `|f(z, q)|` at the drag's target after the edit.
    pub residual: f64,
}

/// A case with both methods' outcomes.
#[derive(Clone, Debug, Serialize)]
pub struct NeuralCase {
    pub shape: usize,
    pub param: &'static str,
    pub from: f64,
    pub to: f64,
    pub feature: &'static str,
    pub local: bool,
    pub source: Vec<f64>,
    pub target: Vec<f64>,
    pub drag_length: f64,
    pub chamfer_unedited: f64,
    /// The unedited code's [`NeuralOutcome::code_spread`].
    pub code_spread_unedited: f64,
    pub components_truth: usize,
    pub components_unedited: usize,
    pub ours: NeuralOutcome,
    pub baseline: NeuralOutcome,
}

fn fmt(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", parts.join(", "))
}

/// The edit file of a case: one drag with the demo's terms, on the solver asked for
/// (Adam with the demo's settings).
fn edit_spec(o: &NeuralDragOptions, source: &[f64], target: &[f64]) -> Result<EditSpec> {
    let solver = match o.solver {
        Optimizer::Adam => r#"{"method": "adam", "iterations": 300, "learning_rate": 0.005, "stop_tolerance": 1e-4, "stop_window": 30}"#.to_string(),
        Optimizer::Lm => match o.continuation_length {
            Some(l) => format!(r#"{{"method": "lm", "continuation_length": {l}}}"#),
            None => r#"{"method": "lm"}"#.to_string(),
        },
    };
    let mut spec = EditSpec::from_json(&format!(
        r#"{{"constraints": [{{"kind": "drag", "source": {}, "target": {}, "terms": {{"level_set": 1.0, "orientation": 0.01, "curvature": {{"weight": 0.01, "alpha": {}}}}}}}], "solver": {solver}}}"#,
        fmt(source),
        fmt(target),
        serde_json::to_string(&o.alpha).expect("a number or a name")
    ))?;
    spec.latent_prior = o.latent_prior.clone();
    spec.solver.latent_scale = o.latent_scale;
    spec.solver.trust_radius = o.trust_radius;
    spec.solver.metric = o.metric;
    Ok(spec)
}

/// Runs the benchmark; `case_done` gets each case as it finishes.
pub fn neural_drag_bench(
    o: &NeuralDragOptions,
    case_done: &mut dyn FnMut(usize, &NeuralCase),
) -> Result<NeuralDragBench> {
    if o.cases == 0 {
        return refuse!("cases", "must be at least 1");
    }
    idrag_limits::GRID_RESOLUTION.check("resolution", o.resolution)?;
    let run = idrag_app::shipped::locate(&o.checkpoint)?;
    let manifest = Manifest::load(run.as_path()).with_context(|| {
        format!(
            "`{}`: the checkpoint's copy of its dataset manifest",
            o.checkpoint.display()
        )
    })?;
    let family = manifest
        .shapes
        .first()
        .map(|s| s.family.clone())
        .unwrap_or_default();
    let Some(kinds) = kinds(&family) else {
        return invalid!(
            "`{}` was trained on `{family}` shapes; the neural drag benchmark has cases for tables and vases",
            o.checkpoint.display()
        );
    };
    let model = idrag_datasets_gen::family_model(&manifest, &family)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(o.seed);
    let mut cases = Vec::new();
    let mut attempts = 0;
    // The farthest training code's spread distance (the same for every shape).
    let mut farthest = f64::NAN;
    while cases.len() < o.cases {
        attempts += 1;
        if attempts > 20 * o.cases {
            return invalid!(
                "only {} of {} cases could be built in {attempts} attempts (features missed the shapes)",
                cases.len(),
                o.cases
            );
        }
        let shape = rng.random_range(0..manifest.shapes.len());
        let kind = &kinds[rng.random_range(0..kinds.len())];
        let entry = &manifest.shapes[shape];
        let value = |e: &ShapeEntry, name: &str| -> f64 {
            e.params
                .get(name)
                .copied()
                .or_else(|| {
                    model
                        .param_index(name)
                        .ok()
                        .map(|i| model.params[i].default)
                })
                .unwrap_or(f64::NAN)
        };
        let k = model.param_index(kind.param)?;
        let (lo, hi) = (model.params[k].min, model.params[k].max);
        let from = value(entry, kind.param);
        let size = rng.random_range(kind.delta.0..kind.delta.1);
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        // The other way when the range ends too close on this side.
        let mut to = from + sign * size;
        if !(lo..=hi).contains(&to) {
            to = from - sign * size;
        }
        if !(lo..=hi).contains(&to) {
            continue;
        }
        let mut moved = entry.clone();
        moved.params.insert(kind.param.to_string(), to);
        let truth_star = truth(&manifest, &moved, 3)?;
        let opened = open_editable(&ModelSource::checkpoint_shape(
            run.as_path().display().to_string(),
            shape,
        ))?;
        let Editable::Neural(neural) = &opened else {
            return invalid!("`{}` is not a decoder checkpoint", o.checkpoint.display());
        };
        let z0: Vec<f32> = neural.field.theta0().iter().map(|&v| v as f32).collect();
        let decoded = ShapeDecoder::new(neural.net.clone(), &z0);
        let ray_at = |e: &ShapeEntry| (kind.ray)(&|n: &str| value(e, n));
        let (Some(source), Some(target)) = (
            crossing(&decoded, ray_at(entry)),
            crossing(truth_star.as_ref(), ray_at(&moved)),
        ) else {
            continue;
        };
        let drag_length = dist(&source, &target);
        if drag_length < 0.002 {
            continue;
        }
        let truth_mesh = surface(truth_star.as_ref(), o.resolution)?;
        let unedited = surface(&decoded, o.resolution)?;
        let spec = edit_spec(o, &source, &target)?;
        let spread = |z: &[f64]| {
            neural
                .field
                .spread
                .as_ref()
                .map_or(f64::NAN, |s| s.distance(z))
        };
        farthest = neural
            .field
            .spread
            .as_ref()
            .map_or(f64::NAN, |s| s.farthest);
        let outcome = |method: Method| -> Result<NeuralOutcome> {
            let t = Instant::now();
            let e = idrag_app::whole::solve(
                &opened,
                &spec,
                SolveOptions {
                    method,
                    ..Default::default()
                },
            )
            .with_context(|| format!("case {}: shape {shape}, {}", cases.len(), kind.param))?;
            // The time to the edited surface: the parts check's mesh is the one
            // compared when it has the bench's resolution.
            let mesh = e.surface(&opened, o.resolution)?;
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let e = &e.result;
            Ok(NeuralOutcome {
                chamfer: chamfer(&mesh, &truth_mesh),
                components: parts(&mesh),
                latent_change: dist(&e.theta, &e.report.theta0),
                code_spread: spread(&e.theta),
                iterations: e.report.iterations,
                steps: e.report.steps,
                metric: e.report.metric.clone(),
                ms,
                stop_reason: e.report.stop_reason,
                residual: e.report.constraints[0].residual,
            })
        };
        let case = NeuralCase {
            shape,
            param: kind.param,
            from,
            to,
            feature: kind.feature,
            local: kind.local,
            drag_length,
            chamfer_unedited: chamfer(&unedited, &truth_mesh),
            code_spread_unedited: spread(&neural.field.theta0()),
            components_truth: parts(&truth_mesh),
            components_unedited: parts(&unedited),
            ours: outcome(Method::Full)?,
            baseline: outcome(Method::Baseline)?,
            source,
            target,
        };
        case_done(cases.len(), &case);
        cases.push(case);
    }
    let local: Vec<NeuralCase> = cases.iter().filter(|c| c.local).cloned().collect();

    Ok(NeuralDragBench {
        checkpoint: o.checkpoint.display().to_string(),
        family,
        solver: o.solver.name(),
        seed: o.seed,
        resolution: o.resolution,
        latent_prior: o.latent_prior.clone(),
        alpha: o.alpha,
        trust_radius: o.trust_radius,
        metric: (o.solver == Optimizer::Lm)
            .then(|| o.metric.unwrap_or(idrag_drag::StepMetric::DEFAULT).name()),
        summary: summarise(&cases, farthest),
        local_shape: summarise(&local, farthest),
        cases,
    })
}

/// What [`neural_drag_bench`] measured: summaries over all cases and over those
/// whose drag keeps the local shape, and every case.
#[derive(Clone, Debug, Serialize)]
pub struct NeuralDragBench {
    pub checkpoint: String,
    pub family: String,
    pub solver: &'static str,
    pub seed: u64,
    pub resolution: usize,
    /// The edits' options beside the solver (what `--latent-prior`, `--alpha` and
    /// `--trust-radius` set), so that a saved run says what it measured.
    pub latent_prior: Option<idrag_drag::LatentPriorSpec>,
    pub alpha: idrag_drag::Alpha,
    pub trust_radius: Option<f64>,
    /// The metric of LM's step every case ran with (none for Adam).
    pub metric: Option<String>,
    pub summary: NeuralSummary,
    pub local_shape: NeuralSummary,
    pub cases: Vec<NeuralCase>,
}

/// Medians and shares over cases, for each method.
#[derive(Clone, Debug, Serialize)]
pub struct NeuralSummary {
    pub cases: usize,
    pub median_chamfer_unedited: f64,
    pub share_unedited_true_components: f64,
    pub ours: MethodSummary,
    pub baseline: MethodSummary,
}

/// One method's medians and shares over cases.
#[derive(Clone, Debug, Serialize)]
pub struct MethodSummary {
    pub median_chamfer: f64,
    pub share_closer_than_unedited: f64,
    pub share_true_components: f64,
    /// Whether the edit kept the parts of the shape it started from (a stretcher
    /// torn loose, a broken leg count here; the truth's count at this resolution
    /// may differ from the decoder's before any edit).
    pub share_unedited_components: f64,
    pub median_latent_change: f64,
    pub median_code_spread: f64,
    /// Cases whose edited code lies farther from the training codes' mean than the
    /// farthest training code.
    pub share_beyond_training_codes: f64,
    pub median_iterations: f64,
    pub max_iterations: usize,
    pub median_ms: f64,
}

/// Medians and shares over cases, for each method.
pub fn summarise(cases: &[NeuralCase], farthest: f64) -> NeuralSummary {
    let med = |f: &dyn Fn(&NeuralCase) -> f64| median(&cases.iter().map(f).collect::<Vec<_>>());
    let share = |f: &dyn Fn(&NeuralCase) -> bool| {
        cases.iter().filter(|c| f(c)).count() as f64 / cases.len().max(1) as f64
    };
    let method = |pick: fn(&NeuralCase) -> &NeuralOutcome| MethodSummary {
        median_chamfer: med(&|c| pick(c).chamfer),
        share_closer_than_unedited: share(&|c| pick(c).chamfer < c.chamfer_unedited),
        share_true_components: share(&|c| pick(c).components == c.components_truth),
        share_unedited_components: share(&|c| pick(c).components == c.components_unedited),
        median_latent_change: med(&|c| pick(c).latent_change),
        median_code_spread: med(&|c| pick(c).code_spread),
        share_beyond_training_codes: share(&|c| pick(c).code_spread > farthest),
        median_iterations: med(&|c| pick(c).iterations as f64),
        max_iterations: cases.iter().map(|c| pick(c).iterations).max().unwrap_or(0),
        median_ms: med(&|c| pick(c).ms),
    };
    NeuralSummary {
        cases: cases.len(),
        median_chamfer_unedited: med(&|c| c.chamfer_unedited),
        share_unedited_true_components: share(&|c| c.components_unedited == c.components_truth),
        ours: method(|c| &c.ours),
        baseline: method(|c| &c.baseline),
    }
}
