//! The subcommands.

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use idrag_app::device::DeviceSpec;
use idrag_limits::{GEN_SAMPLES, GRID_RESOLUTION, IMAGE_SIZE, ITERATIONS, Limit};
use idrag_render::Camera;
use std::path::PathBuf;

/// implicit-drag: train neural implicit shape models and edit them, and procedural
/// implicit models, by dragging points on the surface.
#[derive(Parser, Debug)]
#[command(name = "idrag", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// List the built-in procedural models, or show one with its parameters.
    Models(ModelsArgs),
    /// Render a model to PNG: 2D the field with its contour, 3D its adaptive mesh shaded by ∇f (or sphere-traced).
    Render(RenderArgs),
    /// Generate DeepSDF training samples (.npz + manifest.json).
    #[command(subcommand)]
    Gen(GenCommand),
    /// Mesh a model's zero set by marching cubes (2D: marching squares) to OBJ.
    Mesh(MeshArgs),
    /// Compare two meshes: Chamfer distance, normal consistency, volumetric IoU.
    Metrics(MetricsArgs),
    /// Train a SIREN DeepSDF auto-decoder on a dataset directory.
    Train(TrainArgs),
    /// Draw a training run's loss.png from its train_log.csv (training redraws it at each checkpoint).
    Plot(PlotArgs),
    /// Fit a latent code to an unseen shape's samples with frozen weights.
    Reconstruct(ReconstructArgs),
    /// IoU (2D) or Chamfer distance (3D) of decoded shapes, training and held out.
    Eval(crate::eval::EvalArgs),
    /// Shapes along the straight line between two latent codes, and how smooth the path is.
    Interpolate(crate::eval::InterpolateArgs),
    /// Value, gradient, Hessian, normal and curvatures of a field at points.
    Probe(crate::edit::ProbeArgs),
    /// Write a checkpoint's effective decoder weights and latent table for other tools
    /// (.safetensors with the architecture in its metadata, or .npz).
    Export(ExportArgs),
    /// Edit a shape by drag constraints (edit file), writing report, result and images.
    Edit(crate::edit::EditArgs),
    /// Run an edit with the baseline (level set only) and the full method, side by side.
    Compare(crate::edit::CompareArgs),
    /// The shipped example edits (the paper's figures and more): `--run DIR` writes their comparisons, `--write DIR` the files.
    Examples(crate::examples::ExamplesArgs),
    /// The interactive editor in the browser: click a point of the shape, drag it.
    Studio(crate::studio::StudioArgs),
    /// The README's main job: the paper's letter edits on the shipped glyph checkpoint and a 3D edit.
    Demo(crate::edit::DemoArgs),
    /// The burn backends this build has and the GPU adapters it finds.
    Devices(crate::devices::DevicesArgs),
    /// Speed figures: mesh distance and marching cubes, the reference edit, training steps.
    #[command(subcommand)]
    Bench(crate::bench::BenchCommand),
}

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// The run directory (from `idrag train`; e.g. checkpoints/tables).
    pub run: PathBuf,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset directory (from `idrag gen`).
    #[arg(long)]
    pub data: PathBuf,
    /// Run directory: config, checkpoints, train_log.csv, loss.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Training config JSON (docs/training.md); default: the settings there for the data's dimension.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Total epochs (overrides the config; with --resume, extends the run).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Seed (overrides the config).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// What computes the gradients of a new run (default: the config's, fused for
    /// new configs); a resumed run keeps the engine of its config.json.
    #[arg(long, value_enum, conflicts_with = "resume")]
    pub engine: Option<crate::choices::TrainEngine>,
    #[command(flatten)]
    pub device: DeviceArg,
    /// Train on several devices at once (`wgpu:0,wgpu:1`, any list): each batch's
    /// shapes are split across them (burn engine). The first holds the model.
    #[arg(long, value_delimiter = ',', value_parser = device_spec, conflicts_with = "device")]
    pub devices: Vec<DeviceSpec>,
}

/// Where burn computes.
#[derive(Args, Debug, Clone)]
pub struct DeviceArg {
    /// The burn device: flex (the CPU, default), ndarray, wgpu[:N], vulkan[:N] or
    /// cuda[:N]; GPU backends need their cargo feature (`idrag devices` lists what
    /// this build has and finds).
    #[arg(long, default_value = "flex", value_parser = device_spec)]
    pub device: DeviceSpec,
}

pub(crate) fn device_spec(text: &str) -> Result<DeviceSpec, String> {
    text.parse().map_err(|e: idrag_app::AppError| e.to_string())
}

#[derive(Args, Debug)]
pub struct ReconstructArgs {
    /// Run directory of a trained decoder (e.g. checkpoints/glyphs).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// DeepSDF samples of the shape (.npz with pos and neg).
    #[arg(long, required_unless_present = "data", conflicts_with = "data")]
    pub samples: Option<PathBuf>,
    /// A dataset directory instead: every shape (or, with --shard, one part of them),
    /// each into OUT/NAME/.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// With --data: fit only part I of N (0-based) of the shapes, for a job array
    /// (default: all of them).
    #[arg(long, value_name = "I/N", requires = "data")]
    pub shard: Option<idrag_datasets_gen::Shard>,
    /// Output directory: latent.json, shape.png, shape.obj (3D).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub fit: FitArgs,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// (`--device`: where `--solver adam` computes; Levenberg–Marquardt runs on the CPU kernel.)
    #[command(flatten)]
    pub device: DeviceArg,
}

/// How a latent code is fitted to a shape's samples (`reconstruct`, `eval --data`).
#[derive(Args, Debug, Clone)]
pub struct FitArgs {
    /// Levenberg–Marquardt on the decoder kernel, or DeepSDF's Adam.
    #[arg(long, value_enum, default_value_t = crate::choices::FitSolver::Lm)]
    pub solver: crate::choices::FitSolver,
    /// Fit iterations (default: 50 for lm, at most; 800 for adam).
    #[arg(long, value_parser = within(ITERATIONS))]
    pub iterations: Option<usize>,
}

impl FitArgs {
    /// The solver's defaults with the iterations given.
    pub fn config(&self) -> idrag_train::ReconstructConfig {
        let mut c = idrag_train::ReconstructConfig::of(self.solver.into());
        if let Some(n) = self.iterations {
            c.iterations = n;
        }
        c
    }
}

/// Where and how many samples.
#[derive(Args, Debug, Clone)]
pub struct GenOutput {
    /// Output directory (created; a rerun resumes, skipping finished shapes).
    #[arg(long)]
    pub out: PathBuf,
    /// Samples per shape (DeepSDF: 500000).
    #[arg(long, default_value_t = 500_000)]
    pub samples: usize,
    /// Random seed: the same seed gives the same files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Marching-cubes resolution for re-distancing procedural 3D shapes (2D: 4x).
    #[arg(long, default_value_t = idrag_datasets_gen::DEFAULT_RESOLUTION)]
    pub resolution: usize,
    /// Make only part I of N (0-based) of the shapes, for a job array; join the parts
    /// with `idrag gen merge`.
    #[arg(long, default_value = "0/1", value_name = "I/N")]
    pub shard: idrag_datasets_gen::Shard,
    /// Add these shapes to the dataset in --out even though it holds another family's
    /// (a dataset of procedural glyphs and font outlines); the manifest records the
    /// command.
    #[arg(long)]
    pub add: bool,
}

#[derive(Subcommand, Debug)]
pub enum GenCommand {
    /// Random tables (12 continuous parameters).
    Table(GenFamily),
    /// Random vases (23 continuous parameters).
    Vase(GenFamily),
    /// Random procedural letters "a" (2D).
    Glyph(GenFamily),
    /// Random instances of any procedural model (built-in name or model JSON).
    Model(GenModel),
    /// One 2D shape per font file: the outline of one character.
    Font(GenFont),
    /// One shape per OBJ mesh (files, or directories of .obj files).
    Mesh(GenMesh),
    /// Join the parts made with `--shard I/N` into the dataset one run would write.
    Merge(GenMerge),
}

#[derive(Args, Debug)]
pub struct GenMerge {
    /// The parts' output directories (every I of one N).
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The merged dataset's directory (new).
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args, Debug)]
pub struct GenFamily {
    /// Number of shapes.
    #[arg(long)]
    pub count: usize,
    #[command(flatten)]
    pub output: GenOutput,
}

#[derive(Args, Debug)]
pub struct GenModel {
    /// A built-in model name or a model JSON file.
    #[arg(long)]
    pub model: String,
    #[arg(long)]
    pub count: usize,
    #[command(flatten)]
    pub output: GenOutput,
}

#[derive(Args, Debug)]
pub struct GenFont {
    /// A directory searched recursively for .ttf/.otf files, or one font file.
    #[arg(long)]
    pub fonts: PathBuf,
    /// The character to take from each font.
    #[arg(long = "char", default_value = "a")]
    pub ch: char,
    #[command(flatten)]
    pub output: GenOutput,
}

#[derive(Args, Debug)]
pub struct GenMesh {
    /// OBJ files or directories of them.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    #[command(flatten)]
    pub output: GenOutput,
}

#[derive(Args, Debug)]
pub struct MeshArgs {
    #[command(flatten)]
    pub model: crate::fields::FieldArgs,
    /// Output OBJ file (2D: an OBJ polyline of `l` lines).
    #[arg(long)]
    pub out: PathBuf,
    /// Grid cells per side over the domain.
    #[arg(long, default_value_t = 128)]
    pub resolution: usize,
    /// `adaptive` evaluates the field only near its zero set; `dense` every grid point.
    #[arg(long, value_enum, default_value_t = crate::choices::MeshMethod::Adaptive)]
    pub method: crate::choices::MeshMethod,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    /// Checkpoint directory (e.g. checkpoints/tables).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Output file: `.safetensors` or `.npz`.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace `--out` if it exists.
    #[arg(long)]
    pub force: bool,
}

fn export(a: ExportArgs) -> Result<()> {
    let exported = idrag_app::export::export_checkpoint(&a.checkpoint, &a.out, a.force)?;
    println!(
        "wrote {} ({} tensors: {} layers and {} latent codes of {})",
        a.out.display(),
        exported.tensors.len(),
        exported.metadata["layers"],
        exported.metadata["shapes"],
        exported.metadata["latent"]
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct MetricsArgs {
    /// First mesh (OBJ).
    pub a: PathBuf,
    /// Second mesh (OBJ).
    pub b: PathBuf,
    /// Surface samples per mesh.
    #[arg(long, default_value_t = 100_000, value_parser = within(GEN_SAMPLES))]
    pub samples: usize,
    /// Random points for the volumetric IoU.
    #[arg(long, default_value_t = 200_000, value_parser = within(GEN_SAMPLES))]
    pub iou_points: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ModelsArgs {
    /// Show one model's parameters.
    pub name: Option<String>,
    /// Print JSON: name, dimension, parameters with default, min, max and meaning.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub model: crate::fields::FieldArgs,
    /// Output PNG file.
    #[arg(long)]
    pub out: PathBuf,
    /// Image size, WxH.
    #[arg(long, default_value = "512x512")]
    pub size: String,
    /// Camera orbit (degrees about the vertical axis), 3D only.
    #[arg(long, default_value_t = 35.0)]
    pub orbit: f32,
    /// Camera elevation (degrees), 3D only.
    #[arg(long, default_value_t = 20.0)]
    pub elevation: f32,
    /// Camera distance from the centre, 3D only.
    #[arg(long, default_value_t = 3.2)]
    pub distance: f32,
    /// 3D: `mesh` rasterises the adaptive mesh and shades it with ∇f; `trace` sphere-traces
    /// the field (the slow reference).
    #[arg(long, value_enum, default_value_t = crate::choices::Renderer::Mesh)]
    pub renderer: crate::choices::Renderer,
    /// 3D, `mesh`: the mesh's resolution (default: a cell is about four pixels, and
    /// twice as fine where the mesh misses walls thinner than a cell).
    #[arg(long, value_parser = within(GRID_RESOLUTION))]
    pub resolution: Option<usize>,
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Models(a) => models(a),
        Command::Render(a) => render(a),
        Command::Gen(g) => crate::geometry::gen_command(g),
        Command::Mesh(a) => crate::geometry::mesh(a),
        Command::Metrics(a) => crate::geometry::metrics(a),
        Command::Train(a) => crate::train::train(a),
        Command::Plot(a) => {
            let path = idrag_app::data::plot_loss(&a.run)
                .with_context(|| format!("plotting the run `{}`", a.run.display()))?;
            println!("wrote {}", path.display());
            Ok(())
        }
        Command::Devices(a) => crate::devices::devices(a),
        Command::Reconstruct(a) => crate::train::reconstruct(a),
        Command::Eval(a) => crate::eval::eval(a),
        Command::Interpolate(a) => crate::eval::interpolate(a),
        Command::Probe(a) => crate::edit::probe(a),
        Command::Export(a) => export(a),
        Command::Edit(a) => crate::edit::edit(a),
        Command::Compare(a) => crate::edit::compare(a),
        Command::Demo(a) => crate::edit::demo(a),
        Command::Studio(a) => crate::studio::studio(a),
        Command::Examples(a) => crate::examples::examples(a),
        Command::Bench(c) => crate::bench::bench(c),
    }
}

pub(crate) fn parse_size(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .split_once('x')
        .with_context(|| format!("--size `{s}` is not WxH"))?;
    let w: u32 = w
        .parse()
        .with_context(|| format!("--size `{s}`: bad width"))?;
    let h: u32 = h
        .parse()
        .with_context(|| format!("--size `{s}`: bad height"))?;
    IMAGE_SIZE.check("--size width", w as usize)?;
    IMAGE_SIZE.check("--size height", h as usize)?;
    Ok((w, h))
}

/// A clap value parser: a whole number inside one of the toolkit's limits.
pub(crate) fn within(limit: Limit) -> impl Fn(&str) -> Result<usize, String> + Clone {
    move |s: &str| {
        let v: usize = s
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number ≥ 0"))?;
        limit.check("", v).map_err(|e| e.to_string())
    }
}

/// [`within`] for pixel sizes.
pub(crate) fn within_u32(limit: Limit) -> impl Fn(&str) -> Result<u32, String> + Clone {
    move |s: &str| within(limit)(s).map(|v| v as u32)
}

fn models(a: ModelsArgs) -> Result<()> {
    let chosen = idrag_app::source::builtin_models(a.name.as_deref())?;
    if a.json {
        let mut v: Vec<serde_json::Value> =
            chosen.iter().map(idrag_app::source::model_json).collect();
        let out = match a.name {
            Some(_) => v.remove(0),
            None => serde_json::Value::Array(v),
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    for m in &chosen {
        println!(
            "{} ({}D, {} parameters): {}",
            m.name,
            m.dim,
            m.params.len(),
            m.description
        );
        if a.name.is_some() {
            println!(
                "  {:<18} {:>9} {:>9} {:>9}  meaning",
                "parameter", "default", "min", "max"
            );
            for p in &m.params {
                println!(
                    "  {:<18} {:>9.4} {:>9.4} {:>9.4}  {}",
                    p.name, p.default, p.min, p.max, p.meaning
                );
            }
        }
    }
    if a.name.is_none() {
        println!("\n`idrag models NAME` lists a model's parameters; `--json` for machines.");
    }
    Ok(())
}

fn render(a: RenderArgs) -> Result<()> {
    let source = a.model.source();
    idrag_app::bundle::refuse_overwriting(std::slice::from_ref(&a.out), &source.input_files())?;
    let opened = idrag_app::open(&source)?;
    let (width, height) = parse_size(&a.size)?;
    let camera = Camera {
        orbit_deg: a.orbit,
        elevation_deg: a.elevation,
        distance: a.distance,
        ..Default::default()
    };
    let o = idrag_app::view::RenderOptions {
        width,
        height,
        camera,
        renderer: a.renderer.into(),
        resolution: a.resolution,
    };
    let img = idrag_app::view::render(&opened, &o);
    idrag_app::bundle::save_png(&img, &a.out)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
