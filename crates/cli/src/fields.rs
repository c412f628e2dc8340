//! `--model` for probe, edit, compare and render: a built-in procedural model or a
//! model JSON (with `--param`/`--params` overrides), a mesh (`.obj`), or a
//! checkpoint directory (with `--shape INDEX` or `--latent FILE.json`).

use crate::models::{load_procedural, parse_params};
use anyhow::{Context, Result, bail};
use burn::tensor::Device;
use clap::Args;
use idrag_field::{Field, NeuralField, ProceduralField};
use idrag_mesh::{Mesh, MeshDistance};
use idrag_render::Sdf;
use idrag_shape::ProceduralSdf;
use std::path::{Path, PathBuf};

/// Which field, at which parameters.
#[derive(Args, Debug, Clone)]
pub struct FieldArgs {
    /// A built-in model (see `idrag models`), a model JSON file, a mesh (.obj), or a
    /// checkpoint directory (e.g. checkpoints/glyphs).
    #[arg(long)]
    pub model: String,
    /// Parameter overrides of a procedural model, NAME=VALUE (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE")]
    pub param: Vec<String>,
    /// Parameters from an earlier edit's result.json ({"params": {...}}).
    #[arg(long = "params", value_name = "RESULT.json")]
    pub params_file: Option<PathBuf>,
    /// Checkpoint: the training shape whose latent code to use.
    #[arg(long)]
    pub shape: Option<usize>,
    /// Checkpoint: a latent code file ({"latent": [...]}, e.g. an edit's result.json).
    #[arg(long)]
    pub latent: Option<PathBuf>,
}

impl FieldArgs {
    /// The files the field is read from: a model file or mesh, `--params`, `--latent`.
    pub fn input_files(&self) -> Vec<PathBuf> {
        let model = Path::new(&self.model);
        let mut files: Vec<PathBuf> = model
            .is_file()
            .then(|| model.to_path_buf())
            .into_iter()
            .collect();
        files.extend(self.params_file.iter().cloned());
        files.extend(self.latent.iter().cloned());
        files
    }
}

/// The files an edit writes into its output directory.
pub const EDIT_OUTPUTS: [&str; 5] = [
    "report.json",
    "result.json",
    "before.png",
    "after.png",
    "after.obj",
];

/// Refuses to run when one of `outputs` is one of `inputs` (through any path or link):
/// writing it would destroy what the command reads.
pub fn refuse_overwriting(outputs: &[PathBuf], inputs: &[PathBuf]) -> Result<()> {
    for o in outputs {
        if let Some(i) = inputs.iter().find(|i| idrag_sdf::same_file(o, i)) {
            anyhow::bail!(
                "the output `{}` is the input `{}`: writing it would destroy it; choose another output",
                o.display(),
                i.display()
            );
        }
    }
    Ok(())
}

/// A trained decoder with one code.
pub struct Neural {
    pub field: NeuralField,
    /// The fast value path's weights (meshing, rendering, picking).
    pub net: std::sync::Arc<idrag_model::DecoderNet>,
    pub run: PathBuf,
}

/// A mesh's signed distance.
pub struct MeshModel {
    pub path: PathBuf,
    pub distance: MeshDistance,
}

/// A loaded field.
pub enum Loaded {
    Procedural(Box<ProceduralField>),
    Neural(Box<Neural>),
    Mesh(Box<MeshModel>),
}

impl Loaded {
    pub fn load(a: &FieldArgs) -> Result<Loaded> {
        let path = Path::new(&a.model);
        if path.is_dir() {
            return load_checkpoint(a, path);
        }
        if a.shape.is_some() || a.latent.is_some() {
            bail!(
                "--shape and --latent are for checkpoints; `{}` is not a checkpoint directory",
                a.model
            );
        }
        if a.model.to_ascii_lowercase().ends_with(".obj") {
            let (mesh, _) =
                Mesh::load_obj(path).with_context(|| format!("--model `{}`", a.model))?;
            return Ok(Loaded::Mesh(Box::new(MeshModel {
                path: path.into(),
                distance: MeshDistance::new(&mesh),
            })));
        }
        let model = load_procedural(&a.model)?;
        let mut overrides = Vec::new();
        if let Some(f) = &a.params_file {
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("cannot read --params `{}`", f.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .with_context(|| format!("--params `{}` is not JSON", f.display()))?;
            let map = v
                .get("params")
                .and_then(|p| p.as_object())
                .with_context(|| {
                    format!(
                        "--params `{}`: expected {{\"params\": {{\"NAME\": value, ...}}}}",
                        f.display()
                    )
                })?;
            for (k, val) in map {
                let x = val.as_f64().with_context(|| {
                    format!("--params `{}`: `{k}` is not a number", f.display())
                })?;
                overrides.push((k.clone(), x));
            }
        }
        overrides.extend(parse_params(&a.param)?);
        let theta = model.with_overrides(&overrides)?;
        Ok(Loaded::Procedural(Box::new(ProceduralField::new(
            model, theta,
        ))))
    }

    /// Moves the field to the state an edit file's `start` names (see
    /// [`idrag_drag::Start`]); `what` names the file in errors.
    pub fn apply_start(&mut self, start: &idrag_drag::Start, what: &str) -> Result<()> {
        match (self, start) {
            (Loaded::Procedural(f), idrag_drag::Start::Params { params }) => {
                let overrides: Vec<(String, f64)> =
                    params.iter().map(|(k, v)| (k.clone(), *v)).collect();
                let ProceduralField { model, theta } = f.as_mut();
                model
                    .apply_overrides(theta, &overrides)
                    .with_context(|| format!("{what}: start.params"))
            }
            (Loaded::Neural(n), idrag_drag::Start::Latent { latent }) => {
                anyhow::ensure!(
                    latent.len() == n.field.code.len(),
                    "{what}: start.latent has {} numbers; the checkpoint's codes have {}",
                    latent.len(),
                    n.field.code.len()
                );
                anyhow::ensure!(
                    latent.iter().all(|v| v.is_finite()),
                    "{what}: start.latent holds a NaN or infinite number"
                );
                n.field.code = latent.clone();
                Ok(())
            }
            (Loaded::Procedural(_), _) => {
                bail!(
                    "{what}: start is a latent code, but the model is procedural (it takes start.params)"
                )
            }
            (Loaded::Neural(_), _) => {
                bail!(
                    "{what}: start names parameters, but the model is a checkpoint (it takes start.latent)"
                )
            }
            (Loaded::Mesh(_), _) => bail!("{what}: a mesh has no parameters to start from"),
        }
    }

    /// The parameters the field is at (θ₀ of an edit).
    pub fn theta(&self) -> Vec<f64> {
        crate::with_field!(self, f => f.theta0(), mesh => Vec::new())
    }

    pub fn dim(&self) -> usize {
        match self {
            Loaded::Procedural(f) => f.dim(),
            Loaded::Neural(n) => n.field.dim(),
            Loaded::Mesh(_) => 3,
        }
    }

    /// The field at parameters θ, for meshing and rendering.
    pub fn sdf_at<'a>(&'a self, theta: &[f64]) -> Box<dyn Sdf + 'a> {
        match self {
            Loaded::Procedural(f) => Box::new(ProceduralSdf {
                model: &f.model,
                theta: theta.iter().map(|&t| t as f32).collect(),
            }),
            Loaded::Neural(n) => Box::new(idrag_model::ShapeDecoder::new(
                n.net.clone(),
                &theta.iter().map(|&t| t as f32).collect::<Vec<_>>(),
            )),
            Loaded::Mesh(m) => Box::new(&m.distance),
        }
    }

    /// `result.json` for parameters θ.
    pub fn result_json(&self, theta: &[f64]) -> serde_json::Value {
        match self {
            Loaded::Procedural(f) => {
                let map: serde_json::Map<String, serde_json::Value> = f
                    .theta_names()
                    .into_iter()
                    .zip(theta)
                    .map(|(n, v)| (n, serde_json::json!(v)))
                    .collect();
                serde_json::json!({"model": f.model.name, "params": map})
            }
            Loaded::Neural(n) => serde_json::json!({"checkpoint": n.run, "latent": theta}),
            Loaded::Mesh(m) => serde_json::json!({"mesh": m.path}),
        }
    }
}

fn load_checkpoint(a: &FieldArgs, run: &Path) -> Result<Loaded> {
    if !a.param.is_empty() || a.params_file.is_some() {
        bail!("--param/--params are for procedural models; a checkpoint takes --shape or --latent");
    }
    let ck = idrag_model::Checkpoint::load(run, &Device::flex())
        .with_context(|| format!("--model `{}`", run.display()))?;
    let code: Vec<f32> = match (a.shape, &a.latent) {
        (Some(_), Some(_)) => bail!("give --shape or --latent, not both"),
        (Some(i), None) => ck.code(i)?,
        (None, Some(f)) => idrag_model::read_latent(f, ck.config.latent)?,
        (None, None) => {
            bail!(
                "`{}` is a checkpoint of {} shapes: choose one with --shape INDEX (0..{}) or --latent FILE.json",
                run.display(),
                ck.latents.len(),
                ck.latents.len()
            )
        }
    };
    let plain = ck.decoder.to_plain();
    let net = std::sync::Arc::new(idrag_model::DecoderNet::from_plain(&plain));
    let field = NeuralField::new(plain, code.iter().map(|&v| v as f64).collect());
    Ok(Loaded::Neural(Box::new(Neural {
        field,
        net,
        run: run.into(),
    })))
}

/// Runs `$body` with `$f` bound to the loaded tensor field (procedural or neural).
#[macro_export]
macro_rules! with_field {
    ($loaded:expr, $f:ident => $body:expr, mesh => $mesh:expr) => {
        match $loaded {
            $crate::fields::Loaded::Procedural(p) => {
                let $f = p.as_ref();
                $body
            }
            $crate::fields::Loaded::Neural(n) => {
                let $f = &n.field;
                $body
            }
            $crate::fields::Loaded::Mesh(_) => $mesh,
        }
    };
}
