//! Turning a `--model` argument into a field: a built-in name, a model JSON file.

use anyhow::{Context, Result, bail};
use idrag_shape::Model;
use std::path::Path;

/// Parses `NAME=VALUE` pairs of `--param`.
pub fn parse_params(raw: &[String]) -> Result<Vec<(String, f64)>> {
    let mut out: Vec<(String, f64)> = Vec::new();
    for s in raw {
        let (n, v) = s
            .split_once('=')
            .with_context(|| format!("--param `{s}` is not of the form NAME=VALUE"))?;
        let v: f64 = v
            .trim()
            .parse()
            .with_context(|| format!("--param `{s}`: `{v}` is not a number"))?;
        let n = n.trim().to_string();
        if let Some((_, old)) = out.iter().find(|(m, _)| *m == n) {
            bail!("--param `{n}` is given twice ({old} and {v}); give it once");
        }
        out.push((n, v));
    }
    Ok(out)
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
