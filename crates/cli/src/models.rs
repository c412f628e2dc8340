//! Turning a `--model` argument into a field: a built-in name, a model JSON file.

use anyhow::{Context, Result, bail};
use idrag_shape::Model;
use rayon::prelude::*;
use std::path::Path;

/// Parses `NAME=VALUE` pairs of `--param`.
pub fn parse_params(raw: &[String]) -> Result<Vec<(String, f64)>> {
    raw.iter()
        .map(|s| {
            let (n, v) = s
                .split_once('=')
                .with_context(|| format!("--param `{s}` is not of the form NAME=VALUE"))?;
            let v: f64 = v
                .trim()
                .parse()
                .with_context(|| format!("--param `{s}`: `{v}` is not a number"))?;
            Ok((n.trim().to_string(), v))
        })
        .collect()
}

/// A built-in model by name, or a model file (`.json`).
pub fn load_procedural(spec: &str) -> Result<Model> {
    if spec.ends_with(".json") || Path::new(spec).is_file() {
        let text = std::fs::read_to_string(spec)
            .with_context(|| format!("cannot read model file `{spec}`"))?;
        return Model::from_json(&text).with_context(|| format!("model file `{spec}`"));
    }
    if spec.ends_with(".obj") {
        bail!("`{spec}` is a mesh; this command takes a procedural model");
    }
    Ok(idrag_shape::families::builtin(spec)?)
}

/// A procedural model at fixed parameters, as the renderer and mesher see it.
pub struct ProceduralSdf<'a> {
    pub model: &'a Model,
    pub theta: Vec<f32>,
}

impl idrag_render::Sdf for ProceduralSdf<'_> {
    fn dim(&self) -> u8 {
        self.model.dim
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        out.par_iter_mut()
            .zip(points.par_iter())
            .with_min_len(256)
            .for_each(|(o, p)| *o = self.model.eval_f32(&self.theta, *p));
    }
}
