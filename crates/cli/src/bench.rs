//! `idrag bench`: speed figures (never timed tests).

use crate::choices::{CurvatureForm, EditPath, Precision, SolverMethod, TrainSize};
use crate::commands::within;
use crate::progress::bar;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use idrag_bench as bench;
use idrag_bench::drag::{CaseMode, DragBenchOptions, drag_bench, summary_line};
use idrag_bench::neural::{NeuralDragOptions, neural_drag_bench};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Dense and adaptive meshing (seconds, points evaluated) of a procedural model and a
    /// decoder, the 512² render, and signed-distance queries per second on a mesh.
    Mesh(BenchMesh),
    /// The reference edit (docs/method.md, "Reference problems") on a network from an npz, checked against its outputs.
    Edit(BenchEdit),
    /// The reference training steps (16384 samples, Lipschitz term, two Adams).
    Train(BenchTrain),
    /// Time per point of value, gradient, Hessian and curvatures on both derivative paths.
    Derivatives(BenchDerivatives),
    /// The value path's time on a batch of points (what meshing, rendering and the
    /// Python package's `Model.values` run).
    Values(BenchValues),
    /// Drags with ground truth on procedural models: feature errors, Chamfer, time.
    Drag(BenchDrag),
    /// Drags with ground truth on a decoder trained on tables or vases: Chamfer to the
    /// intended shape, components, latent change, iterations, time.
    NeuralDrag(BenchNeuralDrag),
    /// The studio's live drag without the browser: surfaces per second while a scripted
    /// mouse drags a point up, and the release-to-surface time.
    Live(BenchLive),
}

#[derive(Args, Debug)]
pub struct BenchLive {
    /// A built-in model, model file or checkpoint; without it, the four standard
    /// drags: the tables and vases checkpoints, a glyph and the flower.
    #[arg(long)]
    pub model: Option<String>,
    /// A checkpoint's training shape.
    #[arg(long)]
    pub shape: Option<usize>,
    /// How far the point is dragged (up, from the first crossing of the surface
    /// below `--origin`).
    #[arg(long, default_value_t = 0.14)]
    pub length: f64,
    /// Where the ray down to the dragged point starts.
    #[arg(long, default_value = "0,1,0", value_parser = point3)]
    pub origin: [f64; 3],
    /// Mouse moves, 16 ms apart.
    #[arg(long, default_value_t = 60)]
    pub moves: usize,
    /// Frames compared with an exact remesh at their θ.
    #[arg(long, default_value_t = 6)]
    pub checked: usize,
    /// Every frame's figures as well (JSON).
    #[arg(long)]
    pub frames: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchNeuralDrag {
    /// A checkpoint trained on procedural tables or vases.
    #[arg(long, default_value = "checkpoints/tables")]
    pub checkpoint: PathBuf,
    #[arg(long, default_value_t = 24)]
    pub cases: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, value_enum, default_value_t = SolverMethod::Lm)]
    pub solver: SolverMethod,
    /// Marching-cubes resolution of the compared surfaces.
    #[arg(long, default_value_t = 128, value_parser = within(idrag_limits::GRID_RESOLUTION))]
    pub resolution: usize,
    /// LM's longest target move per increment (default: the solver's).
    #[arg(long)]
    pub continuation_length: Option<f64>,
    /// The edits' latent prior weight (the edit file's `latent_prior.weight`).
    #[arg(long)]
    pub latent_prior: Option<f64>,
    /// The latent prior's centre: `start` (the unedited code) or `mean` (the
    /// training codes' mean).
    #[arg(long, value_enum, default_value_t = PriorCentreArg::Start, requires = "latent_prior")]
    pub prior_centre: PriorCentreArg,
    /// LM's latent step units (the edit file's `solver.latent_scale`).
    #[arg(long, value_enum)]
    pub latent_scale: Option<LatentScaleArg>,
    /// The curvature term's target: a scale α, or `offset` (the edit file's
    /// `terms.curvature.alpha`).
    #[arg(long, default_value = "1", value_parser = str::parse::<idrag_drag::Alpha>)]
    pub alpha: idrag_drag::Alpha,
    /// LM's trust radius per increment (the edit file's `solver.trust_radius`).
    #[arg(long)]
    pub trust_radius: Option<f64>,
    /// The metric of LM's step: `latent`, `codes`, `surface` or a blend such as `codes=0.7,surface=0.3` (the edit file's
    /// `solver.metric`; default: the solver's).
    #[arg(long, value_parser = str::parse::<idrag_drag::StepMetric>)]
    pub metric: Option<idrag_drag::StepMetric>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum LatentScaleArg {
    Unit,
    Spread,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PriorCentreArg {
    Start,
    Mean,
}

#[derive(Args, Debug)]
pub struct BenchValues {
    #[command(flatten)]
    pub model: crate::fields::FieldArgs,
    /// Points per call, uniform in [-1, 1]^dim.
    #[arg(long, default_value_t = 100_000)]
    pub points: usize,
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchDerivatives {
    #[arg(long, default_value_t = 3)]
    pub dim: usize,
    #[arg(long, default_value_t = 256)]
    pub hidden: usize,
    #[arg(long, default_value_t = 4)]
    pub layers: usize,
    /// Points per call.
    #[arg(long, default_value_t = 256)]
    pub points: usize,
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchMesh {
    /// The mesh for distance queries.
    #[arg(long, default_value = "tests/data/meshes/stanford-bunny.obj")]
    pub mesh: PathBuf,
    #[arg(long, default_value_t = 200_000)]
    pub queries: usize,
    /// The procedural model to mesh.
    #[arg(long, default_value = "table")]
    pub model: String,
    /// The decoder to mesh, and its shape.
    #[arg(long, default_value = "checkpoints/tables")]
    pub checkpoint: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub shape: usize,
    /// Mesh resolutions.
    #[arg(long, value_delimiter = ',', default_values_t = [128usize, 256])]
    pub resolutions: Vec<usize>,
    /// Skip the dense runs (the decoder's at 256³ takes about a minute here).
    #[arg(long)]
    pub no_dense: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct BenchEdit {
    /// Reference problem (docs/method.md, "Reference problems"): tests/data/bench/small2d_init.npz or mid3d_init.npz.
    #[arg(long, required_unless_present = "model", conflicts_with = "model")]
    pub problem: Option<PathBuf>,
    /// Instead of a problem file: build the same kind of problem on a network of
    /// this size (SIREN initialisation, seed 0; no reference outputs to compare).
    #[arg(long, value_enum)]
    pub model: Option<EditSize>,
    #[arg(long, default_value_t = 2000)]
    pub iterations: usize,
    /// Run the whole edit this many times in this process (the figures are the
    /// first run's; `edit_seconds` lists every run, to show there is no warm-up).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    /// Float precision (the reference outputs and JAX's figures are f32).
    #[arg(long, value_enum, default_value_t = Precision::F32)]
    pub precision: Precision,
    /// Derivative path: the hand-written kernel, burn jets (fast) or stacked autodiff (reference).
    #[arg(long, value_enum, default_value_t = EditPath::Kernel)]
    pub path: EditPath,
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EditSize {
    /// DeepSDF's 8 × 512, 3D, with `[z, x]` re-injected at layer 4.
    #[value(name = "8x512")]
    Deep,
}

#[derive(Args, Debug)]
pub struct BenchTrain {
    #[arg(long, value_enum, default_value_t = TrainSize::Mid3d)]
    pub model: TrainSize,
    #[arg(long, default_value_t = 10)]
    pub steps: usize,
    /// What computes the gradients (the optimiser is burn's Adam either way).
    #[arg(long, value_enum, default_value_t = crate::choices::TrainEngine::Fused)]
    pub engine: crate::choices::TrainEngine,
    #[command(flatten)]
    pub device: crate::commands::DeviceArg,
    /// Step on several devices at once, each step's shapes split across them (burn engine).
    #[arg(long, value_delimiter = ',', value_parser = crate::commands::device_spec, conflicts_with = "device")]
    pub devices: Vec<idrag_app::device::DeviceSpec>,
    #[arg(long)]
    pub json: bool,
}

pub fn bench(c: BenchCommand) -> Result<()> {
    let (json, v) = match c {
        BenchCommand::Mesh(a) => {
            let o = bench::MeshBenchOptions {
                mesh: a.mesh,
                queries: a.queries,
                model: a.model,
                checkpoint: a.checkpoint,
                shape: a.shape,
                resolutions: a.resolutions,
                no_dense: a.no_dense,
            };
            (a.json, serde_json::to_value(bench::mesh_bench(&o)?)?)
        }
        BenchCommand::Edit(a) => {
            let o = bench::EditBenchOptions {
                problem: a.problem,
                iterations: a.iterations,
                repeat: a.repeat,
                precision: a.precision.into(),
                path: a.path.into(),
            };
            let pb = bar(a.iterations as u64, "editing");
            let v = serde_json::to_value(bench::edit_bench(&o, &mut |i, _| {
                pb.set_position(i as u64)
            })?)?;
            pb.finish_and_clear();
            (a.json, v)
        }
        BenchCommand::Train(a) => {
            let o = bench::TrainBenchOptions {
                model: a.model.into(),
                steps: a.steps,
                engine: a.engine.into(),
                devices: if a.devices.is_empty() {
                    vec![idrag_app::data::training_device(
                        a.device.device,
                        a.engine.into(),
                    )?]
                } else {
                    idrag_app::data::open_devices(&a.devices)?
                },
            };
            (a.json, serde_json::to_value(bench::train_bench(&o)?)?)
        }
        BenchCommand::Derivatives(a) => {
            let o = bench::DerivativesBenchOptions {
                dim: a.dim,
                hidden: a.hidden,
                layers: a.layers,
                points: a.points,
                repeats: a.repeats,
            };
            (a.json, serde_json::to_value(bench::derivatives_bench(&o)?)?)
        }
        BenchCommand::Values(a) => {
            let o = bench::ValuesBenchOptions {
                source: a.model.source(),
                points: a.points,
                repeats: a.repeats,
                seed: a.seed,
            };
            (a.json, serde_json::to_value(bench::values_bench(&o)?)?)
        }
        BenchCommand::Drag(a) => return drag(a),
        BenchCommand::NeuralDrag(a) => return neural_drag(a),
        BenchCommand::Live(a) => return live(a),
    };
    report(json, v)
}

/// The standard live drags: model, shape, where the ray down to the point starts.
const LIVE_CASES: [(&str, Option<usize>, [f64; 3]); 4] = [
    ("checkpoints/tables", Some(0), [0.0, 1.0, 0.0]),
    ("checkpoints/vases", Some(0), [0.12, 1.0, 0.0]),
    ("checkpoints/glyphs", Some(0), [0.05, 1.0, 0.0]),
    ("flower", None, [0.3, 1.0, 0.0]),
];

fn live(a: BenchLive) -> Result<()> {
    let cases: Vec<(String, Option<usize>, [f64; 3])> = match &a.model {
        Some(m) => vec![(m.clone(), a.shape, a.origin)],
        None => LIVE_CASES
            .iter()
            .map(|(m, s, o)| (m.to_string(), *s, *o))
            .collect(),
    };
    let mut rows = Vec::new();
    for (model, shape, origin) in cases {
        let mut source = idrag_app::ModelSource::named(model.clone());
        source.shape = shape;
        let doc = std::sync::Arc::new(
            idrag_studio::ModelDocument::open(&source)
                .with_context(|| format!("opening `{model}`"))?,
        );
        let o = idrag_bench::live::LiveBenchOptions {
            origin,
            length: a.length,
            moves: a.moves,
            checked: a.checked,
            ..Default::default()
        };
        let mut b = idrag_bench::live::live_bench(doc.as_ref(), &o)
            .with_context(|| format!("the live drag on `{model}`"))?;
        if !a.frames {
            b.frames.clear();
        }
        let http = idrag_bench::live::live_bench_http(doc.clone(), &o, &b.source)
            .with_context(|| format!("the live drag on `{model}` over HTTP"))?;
        let mut v = serde_json::to_value(&b)?;
        v["http"] = serde_json::to_value(&http)?;
        v["model"] = serde_json::Value::String(match shape {
            Some(s) => format!("{model} shape {s}"),
            None => model,
        });
        rows.push(v);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
        return Ok(());
    }
    let num = |v: &serde_json::Value, k: &str, digits: usize| {
        v[k].as_f64()
            .map_or("—".into(), |x| format!("{x:.digits$}"))
    };
    println!(
        "{:<26} {:>7} {:>7} {:>7} {:>7} {:>6} {:>7} {:>8} {:>9} {:>9} {:>10} {:>9} {:>9} {:>10}",
        "model",
        "surf/s",
        "http/s",
        "kB/s",
        "kB/surf",
        "B/vtx",
        "meshes",
        "faces≥",
        "med |f|",
        "chamfer≤",
        "refresh ms",
        "first ms",
        "exact ms",
        "release ms"
    );
    for v in &rows {
        println!(
            "{:<26} {:>7} {:>7} {:>7} {:>7} {:>6} {:>7} {:>8} {:>9} {:>9} {:>10} {:>9} {:>9} {:>10}",
            v["model"].as_str().unwrap_or(""),
            num(v, "surfaces_per_second", 1),
            num(&v["http"], "surfaces_per_second", 1),
            num(&v["http"], "kb_per_second", 0),
            num(&v["http"], "mean_event_kb", 1),
            num(&v["http"], "offsets_bytes_per_vertex", 2),
            format!("{}/{}", v["mesh_frames"], v["surfaces_while_moving"]),
            v["min_faces"],
            num(v, "median_error", 5),
            num(v, "max_chamfer", 4),
            num(v, "median_refresh_ms", 0),
            num(v, "first_surface_ms", 0),
            num(v, "release_to_exact_ms", 0),
            num(v, "release_to_surface_ms", 0),
        );
    }
    Ok(())
}

fn report(json: bool, v: serde_json::Value) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if let Some(o) = v.as_object() {
        for (k, x) in o {
            println!("{k:<28} {x}");
        }
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct BenchDrag {
    /// Cases per model.
    #[arg(long, default_value_t = 6)]
    pub cases: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only these models (repeatable); default: all with features.
    #[arg(long = "model")]
    pub models: Vec<String>,
    /// Solver iterations per edit (with the stopping rule on).
    #[arg(long, default_value_t = 800)]
    pub iterations: usize,
    /// The curvature term of the full method: `absolute` (the paper's) or `relative`
    /// (the residual divided by the source's curvature scale).
    #[arg(long, value_enum, default_value_t = CurvatureForm::Absolute)]
    pub curvature: CurvatureForm,
    /// Freeze every parameter a case does not move, so that θ* is its one exact answer.
    #[arg(long)]
    pub unique: bool,
    /// Adam (`--iterations`, stopping rule on) or Levenberg–Marquardt (its defaults).
    #[arg(long, value_enum, default_value_t = SolverMethod::Lm)]
    pub solver: SolverMethod,
    #[arg(long)]
    pub json: bool,
}

pub fn drag(a: BenchDrag) -> Result<()> {
    let o = DragBenchOptions {
        cases: a.cases,
        seed: a.seed,
        models: a.models,
        iterations: a.iterations,
        curvature: a.curvature.into(),
        mode: CaseMode::unique_if(a.unique),
        solver: a.solver.into(),
    };
    let v = drag_bench(&o, &mut |model, summary| {
        if !a.json {
            println!("{model:<13} {}", summary_line(summary));
        }
    })?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let strata = v.strata.iter().map(|(k, s)| (*k, s));
        for (name, s) in [("overall", &v.overall)].into_iter().chain(strata) {
            println!("{:<20} {}", name.replace('_', " "), summary_line(s));
        }
    }
    Ok(())
}

pub fn neural_drag(a: BenchNeuralDrag) -> Result<()> {
    let o = NeuralDragOptions {
        checkpoint: a.checkpoint,
        cases: a.cases,
        seed: a.seed,
        solver: a.solver.into(),
        resolution: a.resolution,
        continuation_length: a.continuation_length,
        latent_prior: a.latent_prior.map(|weight| idrag_drag::LatentPriorSpec {
            weight,
            centre: match a.prior_centre {
                PriorCentreArg::Start => idrag_drag::PriorCentre::Start,
                PriorCentreArg::Mean => idrag_drag::PriorCentre::Mean,
            },
        }),
        latent_scale: match a.latent_scale {
            None => idrag_drag::LatentScale::default(),
            Some(LatentScaleArg::Unit) => idrag_drag::LatentScale::Unit,
            Some(LatentScaleArg::Spread) => idrag_drag::LatentScale::Spread,
        },
        alpha: a.alpha,
        trust_radius: a.trust_radius,
        metric: a.metric,
    };
    let pb = bar(o.cases as u64, "cases");
    let v = neural_drag_bench(&o, &mut |i, c| {
        pb.set_position(i as u64 + 1);
        if !a.json {
            pb.println(format!(
                "case {i:>2}: shape {:>3} {} {:.3} -> {:.3} (drag {:.3})  chamfer unedited {:.4}  ours {:.4} ({} parts, {} it, {:.0} ms, |Δz| {:.2}, spread {:.1})  baseline {:.4} ({} parts, {} it, |Δz| {:.2}, spread {:.1})  truth {} parts",
                c.shape,
                c.param,
                c.from,
                c.to,
                c.drag_length,
                c.chamfer_unedited,
                c.ours.chamfer,
                c.ours.components,
                c.ours.iterations,
                c.ours.ms,
                c.ours.latent_change,
                c.ours.code_spread,
                c.baseline.chamfer,
                c.baseline.components,
                c.baseline.iterations,
                c.baseline.latent_change,
                c.baseline.code_spread,
                c.components_truth,
            ));
        }
    })?;
    pb.finish_and_clear();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("summary     {}", serde_json::to_value(&v.summary)?);
        println!("local shape {}", serde_json::to_value(&v.local_shape)?);
    }
    Ok(())
}

/// `X,Y,Z` as three finite numbers.
fn point3(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("`{x}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("`{s}` is not three finite numbers X,Y,Z")),
    }
}
