//! Opening a model from a source: a built-in procedural model or a model JSON file
//! (with parameter overrides), a mesh (`.obj`, values only), or a checkpoint
//! directory with a training shape or a latent file.
//!
//! What can be edited ([`Editable`]: procedural or neural, both a [`Field`]) and
//! what can only be looked at ([`MeshModel`]) are different types, so no edit path
//! has a mesh case to refuse.

use crate::result_file::ResultFile;
use crate::{Context, Result, invalid, refuse};
use burn::tensor::Device;
use idrag_field::{Field, NeuralField, ProceduralField};
use idrag_mesh::{Mesh, MeshDistance};
use idrag_sdf::Sdf;
use idrag_shape::{Model, ProceduralSdf};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where a model comes from, as `--model`, `--param`, `--params`, `--shape` and
/// `--latent` name it.
#[derive(Clone, Debug, Default)]
pub struct ModelSource {
    /// A built-in model name, a model JSON file, a mesh (`.obj`) or a checkpoint directory.
    pub model: String,
    /// Procedural parameter overrides, `NAME=VALUE`.
    pub params: Vec<String>,
    /// Procedural parameters from an edit's `result.json`.
    pub params_file: Option<PathBuf>,
    /// A checkpoint's training shape.
    pub shape: Option<usize>,
    /// A checkpoint's latent code from a file.
    pub latent: Option<PathBuf>,
    /// A checkpoint's latent code as numbers (the Python package's `latent=`).
    pub code: Option<Vec<f32>>,
}

impl ModelSource {
    /// A built-in model or model file at its defaults.
    pub fn named(model: impl Into<String>) -> Self {
        ModelSource {
            model: model.into(),
            ..Default::default()
        }
    }

    /// Training shape `shape` of a checkpoint directory.
    pub fn checkpoint_shape(run: impl Into<String>, shape: usize) -> Self {
        ModelSource {
            model: run.into(),
            shape: Some(shape),
            ..Default::default()
        }
    }

    /// The files the model is read from: a model file or mesh, `--params`, `--latent`
    /// (which an output must not replace).
    pub fn input_files(&self) -> Vec<PathBuf> {
        let mut files = crate::bundle::files_of(Path::new(&self.model));
        files.extend(self.params_file.iter().cloned());
        files.extend(self.latent.iter().cloned());
        files
    }

    /// The model as a header names it: `checkpoints/tables, shape 3`, `flower`,
    /// `circle, radius=0.3`.
    pub fn title(&self) -> String {
        let mut t = self.model.clone();
        if let Some(i) = self.shape {
            t += &format!(", shape {i}");
        }
        if let Some(l) = &self.latent {
            t += &format!(", latent {}", l.display());
        }
        if self.code.is_some() {
            t += ", latent code";
        }
        for p in &self.params {
            t += &format!(", {p}");
        }
        if let Some(f) = &self.params_file {
            t += &format!(", parameters of {}", f.display());
        }
        t
    }

    /// The `idrag edit` line that replays an edit file `edit.json` on this model.
    pub fn replay_command(&self) -> String {
        let mut cmd = format!("idrag edit --model {}", shell_word(&self.model));
        if let Some(i) = self.shape {
            cmd += &format!(" --shape {i}");
        }
        if let Some(l) = &self.latent {
            cmd += &format!(" --latent {}", shell_word(&l.display().to_string()));
        }
        cmd + " --spec edit.json --out edit-out"
    }
}

/// `word` as one word of a POSIX shell command: as it is when it has nothing the
/// shell reads specially, else in single quotes (a `'` in it as `'\''`).
pub fn shell_word(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./:=,+@%".contains(c));
    if plain {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}

/// A trained decoder with one code.
pub struct Neural {
    pub field: NeuralField,
    /// The fast value path's weights (meshing, rendering, picking).
    pub net: Arc<idrag_model::DecoderNet>,
    pub run: PathBuf,
}

/// A model whose parameters an edit moves.
pub enum Editable {
    Procedural(Box<ProceduralField>),
    Neural(Box<Neural>),
}

/// A mesh's signed distance: values and finite-difference derivatives, no parameters.
pub struct MeshModel {
    pub path: PathBuf,
    pub distance: MeshDistance,
}

/// An opened model.
pub enum Opened {
    Editable(Editable),
    Mesh(Box<MeshModel>),
}

/// Runs `$body` with `$f` bound to the editable model's field (procedural or neural).
#[macro_export]
macro_rules! with_field {
    ($editable:expr, $f:ident => $body:expr) => {
        match $editable {
            $crate::Editable::Procedural(p) => {
                let $f = p.as_ref();
                $body
            }
            $crate::Editable::Neural(n) => {
                let $f = &n.field;
                $body
            }
        }
    };
}

/// Opens any model.
pub fn open(source: &ModelSource) -> Result<Opened> {
    let located = crate::shipped::locate(Path::new(&source.model))?;
    let path = located.as_path();
    if path.is_dir() {
        return Ok(Opened::Editable(open_checkpoint(source, path)?));
    }
    if source.shape.is_some() || source.latent.is_some() || source.code.is_some() {
        let message = format!(
            "is for checkpoints; `{}` is not a checkpoint directory",
            source.model
        );
        let input = ["shape", "latent"][usize::from(source.shape.is_none())];
        return Err(crate::AppError::input(input, message));
    }
    if source.model.to_ascii_lowercase().ends_with(".obj") {
        let (mesh, _) =
            Mesh::load_obj(path).with_context(|| format!("model `{}`", source.model))?;
        return Ok(Opened::Mesh(Box::new(MeshModel {
            path: path.into(),
            distance: MeshDistance::new(&mesh),
        })));
    }
    let model = load_procedural(&source.model)?;
    let mut overrides = Vec::new();
    if let Some(f) = &source.params_file {
        overrides.extend(ResultFile::read(f)?.params(f)?);
    }
    overrides.extend(parse_params(&source.params)?);
    let theta = model.with_overrides(&overrides)?;
    Ok(Opened::Editable(Editable::Procedural(Box::new(
        ProceduralField::new(model, theta),
    ))))
}

/// Opens a model an edit can move: a mesh is refused with a message that says so.
pub fn open_editable(source: &ModelSource) -> Result<Editable> {
    match open(source)? {
        Opened::Editable(e) => Ok(e),
        Opened::Mesh(m) => invalid!(
            "`{}` is a mesh: it has no parameters to edit; edit a procedural model or a checkpoint",
            m.path.display()
        ),
    }
}

fn open_checkpoint(source: &ModelSource, run: &Path) -> Result<Editable> {
    if !source.params.is_empty() || source.params_file.is_some() {
        let input = ["param", "params"][usize::from(source.params.is_empty())];
        let message =
            "is for procedural models; a checkpoint is opened at a shape or a latent code";
        return Err(crate::AppError::input(input, message));
    }
    let ck = load_checkpoint(run)?;
    let code: Vec<f32> = match (source.shape, &source.latent, &source.code) {
        (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
            return refuse!("latent", "is given with a shape; give one of them");
        }
        (None, Some(_), Some(_)) => {
            return refuse!(
                "latent",
                "is given as a file and as numbers; give one of them"
            );
        }
        (Some(i), None, None) => ck.code(i)?,
        (None, Some(f), None) => idrag_model::read_latent(f, ck.config.latent)?,
        (None, None, Some(c)) => {
            if c.len() != ck.config.latent {
                return refuse!(
                    "latent",
                    "has {} numbers; the codes of `{}` have {}",
                    c.len(),
                    run.display(),
                    ck.config.latent
                );
            }
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return refuse!("latent", "holds a NaN or infinite number at {i}");
            }
            c.clone()
        }
        (None, None, None) => {
            return refuse!(
                "shape",
                "is missing: `{}` is a checkpoint of {} shapes; choose one (0..{}) or give a latent file",
                run.display(),
                ck.latents.len(),
                ck.latents.len()
            );
        }
    };
    let editable = neural(&ck, run, &code)?;
    if source.shape.is_none()
        && let Editable::Neural(n) = &editable
        && let Some(spread) = &n.field.spread
    {
        let d = spread.distance(&n.field.code);
        let limit = idrag_limits::LATENT_DISTANCE;
        if d > limit.max as f64 || d.is_nan() {
            return refuse!(
                "latent",
                "lies {} spreads of the training codes from their mean (the farthest training code of `{}` lies {:.2}); the limit is {} ({})",
                idrag_limits::show(d),
                run.display(),
                spread.farthest,
                limit.max,
                limit.note
            );
        }
    }
    Ok(editable)
}

fn load_checkpoint(run: &Path) -> Result<idrag_model::Checkpoint> {
    idrag_model::Checkpoint::load(run, &Device::flex())
        .with_context(|| format!("model `{}`", run.display()))
}

/// The decoder of `ck` at `code`, with the spread of its training codes (the latent
/// prior's scale).
fn neural(ck: &idrag_model::Checkpoint, run: &Path, code: &[f32]) -> Result<Editable> {
    let plain = ck.decoder.to_plain();
    let net = Arc::new(idrag_model::DecoderNet::from_plain(&plain));
    let mut field = NeuralField::new(plain, code.iter().map(|&v| v as f64).collect());
    let training: Vec<Vec<f64>> = (0..ck.latents.len())
        .map(|i| ck.code(i).map(|c| c.iter().map(|&v| v as f64).collect()))
        .collect::<std::result::Result<_, _>>()?;
    field.spread = idrag_field::CodeSpread::of(&training);
    Ok(Editable::Neural(Box::new(Neural {
        field,
        net,
        run: run.into(),
    })))
}

/// Parses `NAME=VALUE` pairs of `--param`.
pub fn parse_params(raw: &[String]) -> Result<Vec<(String, f64)>> {
    let mut out: Vec<(String, f64)> = Vec::new();
    for s in raw {
        let Some((n, v)) = s.split_once('=') else {
            return refuse!("param", "`{s}` is not of the form NAME=VALUE");
        };
        let Ok(v) = v.trim().parse::<f64>() else {
            return refuse!("param", "`{s}`: `{v}` is not a number");
        };
        let n = n.trim().to_string();
        if let Some((_, old)) = out.iter().find(|(m, _)| *m == n) {
            return refuse!(
                "param",
                "`{n}` is given twice ({old} and {v}); give it once"
            );
        }
        out.push((n, v));
    }
    Ok(out)
}

/// A built-in model by name, or a model file (`.json`).
pub fn load_procedural(spec: &str) -> Result<Model> {
    if spec.ends_with(".json") || Path::new(spec).is_file() {
        let text = idrag_files::read_text(Path::new(spec))
            .with_context(|| format!("cannot read model file `{spec}`"))?;
        return Model::from_json(&text).with_context(|| format!("model file `{spec}`"));
    }
    if spec.ends_with(".obj") {
        return invalid!("`{spec}` is a mesh; this command takes a procedural model");
    }
    idrag_shape::families::builtin(spec).or_else(|unknown| {
        // Something at that path that is no model (a pipe, a device, a link that
        // loops, a missing file named by a path) is named as what it is; a bare
        // word that is no built-in name gets the list of names.
        let path = Path::new(spec);
        if std::fs::symlink_metadata(path).is_ok() || spec.contains(std::path::MAIN_SEPARATOR) {
            idrag_files::regular_file(path).with_context(|| {
                format!("model `{spec}` (a built-in name, a model file, a mesh or a checkpoint directory)")
            })?;
        }
        Err(unknown.into())
    })
}

impl Editable {
    /// Moves the model to the state an edit file's `start` names (see
    /// [`idrag_drag::Start`]); `what` names the file in errors.
    pub fn apply_start(&mut self, start: &idrag_drag::Start, what: &str) -> Result<()> {
        match (self, start) {
            (Editable::Procedural(f), idrag_drag::Start::Params { params }) => {
                let overrides: Vec<(String, f64)> =
                    params.iter().map(|(k, v)| (k.clone(), *v)).collect();
                let ProceduralField { model, theta } = f.as_mut();
                model
                    .apply_overrides(theta, &overrides)
                    .with_context(|| format!("{what}: start.params"))
            }
            (Editable::Neural(n), idrag_drag::Start::Latent { latent }) => {
                if latent.len() != n.field.code.len() {
                    return invalid!(
                        "{what}: start.latent has {} numbers; the checkpoint's codes have {}",
                        latent.len(),
                        n.field.code.len()
                    );
                }
                if !latent.iter().all(|v| v.is_finite()) {
                    return invalid!("{what}: start.latent holds a NaN or infinite number");
                }
                n.field.code = latent.clone();
                Ok(())
            }
            (Editable::Procedural(_), _) => invalid!(
                "{what}: start is a latent code, but the model is procedural (it takes start.params)"
            ),
            (Editable::Neural(_), _) => invalid!(
                "{what}: start names parameters, but the model is a checkpoint (it takes start.latent)"
            ),
        }
    }

    /// The parameters the model is at (θ₀ of an edit).
    pub fn theta(&self) -> Vec<f64> {
        with_field!(self, f => f.theta0())
    }

    pub fn dim(&self) -> usize {
        with_field!(self, f => f.dim())
    }

    pub fn describe(&self) -> String {
        with_field!(self, f => f.describe())
    }

    /// The field's value path at parameters θ, for meshing, rendering and picking.
    pub fn sdf_at<'a>(&'a self, theta: &[f64]) -> Box<dyn Sdf + 'a> {
        match self {
            Editable::Procedural(f) => Box::new(ProceduralSdf {
                model: &f.model,
                theta: theta.iter().map(|&t| t as f32).collect(),
            }),
            Editable::Neural(n) => Box::new(idrag_model::ShapeDecoder::new(
                n.net.clone(),
                &theta.iter().map(|&t| t as f32).collect::<Vec<_>>(),
            )),
        }
    }

    /// `f`, `∇ₓf` and `∂f/∂θ` at every point at parameters θ: what carrying a mesh
    /// to a nearby θ needs ([`idrag_mesh::CarriedMesh`]). A decoder takes one
    /// forward and two backward passes of its fast path; a procedural tree is
    /// evaluated in dual numbers, `x` and θ's entries as the variables, a chunk of
    /// them at a time.
    pub fn sensitivities(&self, theta: &[f64], points: &[[f32; 3]]) -> idrag_mesh::Sensitivities {
        use rayon::prelude::*;
        let n = points.len();
        let p = theta.len();
        let mut s = idrag_mesh::Sensitivities {
            values: vec![0.0; n],
            gradients: vec![[0.0; 3]; n],
            // (One column at least, so that the rows below are never empty.)
            jacobian: vec![0.0; n * p.max(1)],
            parameters: p,
        };
        match self {
            Editable::Neural(net) => {
                let code: Vec<f32> = theta.iter().map(|&t| t as f32).collect();
                idrag_model::ShapeDecoder::new(net.net.clone(), &code)
                    .values_gradients_and_code_jacobians(
                        points,
                        &mut s.values,
                        &mut s.gradients,
                        &mut s.jacobian,
                    );
            }
            Editable::Procedural(f) => {
                use idrag_field::dual::Dual;
                const N: usize = 8;
                let dim = f.model.dim as usize;
                // Variables: the point's `dim` coordinates, then θ's entries.
                let chunks = (dim + p).div_ceil(N);
                s.values
                    .par_iter_mut()
                    .zip(s.gradients.par_iter_mut())
                    .zip(s.jacobian.par_chunks_mut(p.max(1)))
                    .zip(points.par_iter())
                    .with_min_len(64)
                    .for_each(|(((v, g), j), x)| {
                        for c in 0..chunks {
                            let var = |k: usize, value: f64| match k.checked_sub(c * N) {
                                Some(slot) if slot < N => Dual::<N>::variable(value, slot),
                                _ => Dual::constant(value),
                            };
                            let th: Vec<Dual<N>> = theta
                                .iter()
                                .enumerate()
                                .map(|(k, &t)| var(dim + k, t))
                                .collect();
                            let xs: [Dual<N>; 3] = std::array::from_fn(|k| match k < dim {
                                true => var(k, x[k] as f64),
                                false => Dual::constant(0.0),
                            });
                            let r = f.model.eval(&th, &xs);
                            *v = r.v as f32;
                            for slot in 0..N {
                                let k = c * N + slot;
                                if k < dim {
                                    g[k] = r.d[slot] as f32;
                                } else if k < dim + p {
                                    j[k - dim] = r.d[slot] as f32;
                                }
                            }
                        }
                    });
            }
        }
        s.jacobian.truncate(n * p);
        s
    }

    /// A copy of the model moved to parameters θ (an edit that starts from θ).
    pub fn at(&self, theta: &[f64]) -> Editable {
        match self {
            Editable::Procedural(p) => {
                let mut f = p.as_ref().clone();
                f.theta = theta.to_vec();
                Editable::Procedural(Box::new(f))
            }
            Editable::Neural(n) => {
                let mut field = n.field.clone();
                field.code = theta.to_vec();
                Editable::Neural(Box::new(Neural {
                    field,
                    net: n.net.clone(),
                    run: n.run.clone(),
                }))
            }
        }
    }

    /// `result.json` for parameters θ.
    pub fn result_file(&self, theta: &[f64]) -> ResultFile {
        match self {
            Editable::Procedural(f) => ResultFile::Params {
                model: f.model.name.clone(),
                params: f
                    .theta_names()
                    .into_iter()
                    .zip(theta.iter().copied())
                    .collect(),
            },
            Editable::Neural(n) => ResultFile::Latent {
                checkpoint: n.run.clone(),
                latent: theta.to_vec(),
            },
        }
    }
}

impl Opened {
    pub fn dim(&self) -> usize {
        match self {
            Opened::Editable(e) => e.dim(),
            Opened::Mesh(_) => 3,
        }
    }

    /// The field's value path at the parameters it was opened with.
    pub fn sdf(&self) -> Box<dyn Sdf + '_> {
        match self {
            Opened::Editable(e) => e.sdf_at(&e.theta()),
            Opened::Mesh(m) => Box::new(&m.distance),
        }
    }
}

/// The built-in procedural models: the one named, or all of them.
pub fn builtin_models(name: Option<&str>) -> Result<Vec<Model>> {
    Ok(match name {
        Some(n) => vec![idrag_shape::families::builtin(n)?],
        None => idrag_shape::families::all()
            .iter()
            .map(|f| (f.build)())
            .collect(),
    })
}

/// A model as `idrag models --json` lists it: name, dimension, description and its
/// parameters with default, range and meaning.
pub fn model_json(m: &Model) -> serde_json::Value {
    serde_json::json!({
        "name": m.name, "dimension": m.dim, "description": m.description, "parameters": m.params,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shell reads each quoted word back as it was (the studio's replay line names
    /// model files whose paths may hold anything).
    #[test]
    fn shell_words_read_back_through_sh() {
        for word in [
            "checkpoints/tables",
            "<img src=x onerror=alert('file')>.json",
            "it's a \"dir\"/$HOME `ls` \\ x",
            "",
            "a b\tc\nd",
        ] {
            let out = std::process::Command::new("sh")
                .args(["-c", &format!("printf %s {}", shell_word(word))])
                .output()
                .unwrap();
            assert_eq!(String::from_utf8(out.stdout).unwrap(), word);
        }
        assert_eq!(shell_word("checkpoints/tables"), "checkpoints/tables");
    }

    /// A procedural tree's dual-number sensitivities match central differences of
    /// its f64 evaluation, in x and in every θ entry (more entries than one chunk).
    #[test]
    fn procedural_sensitivities_match_finite_differences() {
        for name in ["table", "flower", "vase"] {
            let source = ModelSource {
                model: name.into(),
                ..Default::default()
            };
            let ed = open_editable(&source).unwrap();
            let Editable::Procedural(f) = &ed else {
                panic!("{name} is procedural")
            };
            // Off the defaults, where a parameter may sit on a kink (the vase's
            // ovality of 1 is where the smaller of its two stretches switches).
            let theta: Vec<f64> = ed
                .theta()
                .iter()
                .zip(f.theta_bounds().unwrap())
                .map(|(t, (lo, hi))| 0.8 * t + 0.2 * (0.37 * lo + 0.63 * hi))
                .collect();
            let dim = ed.dim();
            let pts = [[0.21f32, 0.13, -0.07], [-0.3, 0.4, 0.1]];
            let s = ed.sensitivities(&theta, &pts);
            assert_eq!(s.parameters, theta.len());
            let h = 1e-6;
            for (r, x) in pts.iter().enumerate() {
                let x64: Vec<f64> = x[..dim].iter().map(|&c| c as f64).collect();
                let val = f.model.eval_f64(&theta, &x64);
                assert!((s.values[r] as f64 - val).abs() < 1e-5, "{name} value");
                for k in 0..dim {
                    let (mut a, mut b) = (x64.clone(), x64.clone());
                    a[k] += h;
                    b[k] -= h;
                    let fd =
                        (f.model.eval_f64(&theta, &a) - f.model.eval_f64(&theta, &b)) / (2.0 * h);
                    assert!(
                        (s.gradients[r][k] as f64 - fd).abs() < 1e-4,
                        "{name} ∂f/∂x{k}"
                    );
                }
                for k in 0..theta.len() {
                    let (mut a, mut b) = (theta.clone(), theta.clone());
                    a[k] += h;
                    b[k] -= h;
                    let fd = (f.model.eval_f64(&a, &x64) - f.model.eval_f64(&b, &x64)) / (2.0 * h);
                    let got = s.jacobian[r * theta.len() + k] as f64;
                    assert!((got - fd).abs() < 1e-4, "{name} ∂f/∂θ{k}: {got} vs {fd}");
                }
            }
        }
    }

    /// The surface metric's `Δzᵀ G Δz` is the area-weighted squared normal motion
    /// of the surface that `Δz` causes: measured independently by meshing the table
    /// at `z` and `z + Δz` (128³) and summing each new vertex's area times its
    /// squared distance to the old mesh.
    #[test]
    fn the_surface_metric_is_the_surfaces_squared_normal_motion() {
        let table = open_editable(&ModelSource {
            model: "checkpoints/tables".into(),
            shape: Some(0),
            ..Default::default()
        })
        .unwrap();
        let Editable::Neural(n) = &table else {
            panic!("a decoder")
        };
        let z = n.field.theta0();
        let p = z.len();
        let mut motion = idrag_drag::SurfaceMotion::of(&n.field).unwrap();
        let g = motion.metric(&z, &[], 0.1);
        let spread = n.field.spread.as_ref().unwrap();
        let mesh_at =
            |code: &[f64]| crate::bundle::surface(table.sdf_at(code).as_ref(), 128).unwrap();
        let before = idrag_mesh::Bvh::new(&mesh_at(&z));
        for (t, signs) in [(0.05, 0b1011_0110u32), (0.1, 0b0110_1101)] {
            let dz: Vec<f64> = (0..p)
                .map(|k| t * spread.std[k] * if signs >> (k % 8) & 1 == 1 { 1.0 } else { -1.0 })
                .collect();
            let predicted: f64 = (0..p)
                .map(|a| (0..p).map(|b| dz[a] * g[a * p + b] * dz[b]).sum::<f64>())
                .sum();
            let code: Vec<f64> = z.iter().zip(&dz).map(|(a, b)| a + b).collect();
            let after = mesh_at(&code);
            let mut measured = 0.0;
            for (k, f) in after.faces.iter().enumerate() {
                let c = after.face_cross(k);
                let third = (c.iter().map(|x| f64::from(x * x)).sum::<f64>()).sqrt() / 6.0;
                for &v in f {
                    let d = before.closest(after.vertices[v as usize]).unwrap().distance;
                    measured += third * f64::from(d * d);
                }
            }
            assert!(
                (measured / predicted - 1.0).abs() < 0.2,
                "Δz at {t} spreads: measured {measured:.3e}, G predicts {predicted:.3e}"
            );
        }
        // Every vertex within the radius of a handle is left out.
        let none = motion.metric(&z, &[vec![0.0; 3]], 10.0);
        assert!(none.iter().all(|&x| x == 0.0));

        // LM's first damped step under `metric: surface` is the least change in G
        // (scaled to a mean diagonal of 1, plus 10⁻⁶ I, the handle's neighbourhood
        // left out) that meets the linearised drag: Δz = −S j r / (jᵀ S j + λ₀) with
        // S = G⁻¹, j = ∂f/∂z at the target by central differences, λ₀ = 10⁻³.
        let (source, target) = ([0.0, 0.360494, 0.0], [0.0, 0.370494, 0.0]);
        let spec = idrag_drag::EditSpec::from_json(&format!(
            r#"{{"constraints": [{{"kind": "drag", "source": {source:?}, "target": {target:?}}}],
                "solver": {{"iterations": 1, "continuation": "off", "precision": "f64", "metric": "surface"}}}}"#
        ))
        .unwrap();
        let got = crate::with_field!(&table, f => idrag_drag::solve(f, &spec, idrag_drag::SolveOptions::baseline()))
            .unwrap();
        assert_eq!(got.report.metric.as_deref(), Some("surface"));
        let mut fresh = idrag_drag::SurfaceMotion::of(&n.field).unwrap();
        let mut g = fresh.metric(&z, &[target.to_vec()], idrag_drag::SURFACE_RADIUS);
        let mean_diagonal = (0..p).map(|a| g[a * p + a]).sum::<f64>() / p as f64;
        for (at, x) in g.iter_mut().enumerate() {
            *x = *x / mean_diagonal + if at / p == at % p { 1e-6 } else { 0.0 };
        }
        let r = n.field.value(&z, &target);
        let j: Vec<f64> = (0..p)
            .map(|k| {
                let (mut a, mut b) = (z.clone(), z.clone());
                a[k] += 1e-5;
                b[k] -= 1e-5;
                (n.field.value(&a, &target) - n.field.value(&b, &target)) / 2e-5
            })
            .collect();
        let sj = idrag_model::dense::cholesky_solve(&mut g, p, j.clone()).unwrap();
        let jsj: f64 = j.iter().zip(&sj).map(|(a, b)| a * b).sum();
        let want: Vec<f64> = sj.iter().map(|v| -v * r / (jsj + 1e-3)).collect();
        let scale = want.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for k in 0..p {
            let step = got.theta[k] - z[k];
            assert!(
                (step - want[k]).abs() <= 1e-3 * scale,
                "Δz[{k}] {step:e} against {:e}",
                want[k]
            );
        }
    }
}
