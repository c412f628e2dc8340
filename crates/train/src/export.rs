//! A checkpoint's decoder as other tools load it: the effective weights (Lipschitz
//! clipping applied and ω₀ folded into the first layer, exactly what idrag evaluates)
//! and the latent table, as `.safetensors` (architecture in its metadata) or `.npz`.
//!
//! With `u = [z, x]` and weights shaped `(out, in)` as in the reference problems' files (docs/method.md):
//! `h₀ = u`; for each layer `i`, `hᵢ₊₁ = sin(Wᵢ hᵢ + bᵢ)` (the last layer linear),
//! where the layer named by `latent_in` takes `[hᵢ, u]`. The README's numpy function
//! evaluates it; a test checks it against `idrag probe`.

use crate::{TrainError, io};
use idrag_dataset::Array;
use idrag_model::Checkpoint;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// The exported numbers and their description.
#[derive(Clone, Debug)]
pub struct ExportedDecoder {
    /// `layers.{i}.weight` `(out, in)`, `layers.{i}.bias` `(out,)`, `latents`
    /// `(shapes, latent)`.
    pub tensors: BTreeMap<String, Array>,
    /// The architecture, as strings (safetensors' `__metadata__`).
    pub metadata: BTreeMap<String, String>,
}

/// The formats [`ExportedDecoder::write`] takes, by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    Safetensors,
    Npz,
}

impl ExportFormat {
    /// `.safetensors` or `.npz`.
    pub fn of(path: &Path) -> Option<ExportFormat> {
        match path.extension()?.to_str()? {
            "safetensors" => Some(ExportFormat::Safetensors),
            "npz" => Some(ExportFormat::Npz),
            _ => None,
        }
    }
}

impl ExportedDecoder {
    pub fn of(ck: &Checkpoint) -> ExportedDecoder {
        let plain = ck.decoder.to_plain();
        let mut tensors = BTreeMap::new();
        for (i, l) in plain.layers.iter().enumerate() {
            let w = l.w.iter().map(|&v| v as f32).collect();
            tensors.insert(
                format!("layers.{i}.weight"),
                Array::new(vec![l.fan_out, l.fan_in], w),
            );
            let b = l.b.iter().map(|&v| v as f32).collect();
            tensors.insert(format!("layers.{i}.bias"), Array::new(vec![l.fan_out], b));
        }
        let shapes = ck.latents.len();
        let codes: Vec<f32> = (0..shapes)
            .flat_map(|s| ck.code(s).expect("index in range"))
            .collect();
        tensors.insert(
            "latents".into(),
            Array::new(vec![shapes, plain.latent], codes),
        );
        let c = &ck.config;
        let metadata = BTreeMap::from([
            ("format".into(), "implicit-drag SIREN auto-decoder, effective weights".into()),
            ("input".into(), "u = [z, x]: the latent code, then the point".into()),
            (
                "forward".into(),
                "h = u; for layer i: h = [h, u] if i == latent_in; a = W h + b; h = sin(a) except on the last layer; f = h".into(),
            ),
            ("dim".into(), c.dim.to_string()),
            ("latent".into(), c.latent.to_string()),
            ("layers".into(), plain.layers.len().to_string()),
            ("hidden".into(), c.hidden.to_string()),
            (
                "latent_in".into(),
                plain.latent_in.map_or("none".into(), |k| k.to_string()),
            ),
            (
                "omega0".into(),
                format!("{} (folded into layers.0)", c.omega0),
            ),
            ("shapes".into(), shapes.to_string()),
        ]);
        ExportedDecoder { tensors, metadata }
    }

    /// Writes `path` in the format its extension names.
    pub fn write(&self, path: &Path) -> Result<(), TrainError> {
        let format = ExportFormat::of(path).ok_or_else(|| TrainError::Input {
            path: path.into(),
            message: "the export's file name must end in .safetensors or .npz".into(),
        })?;
        match format {
            ExportFormat::Npz => {
                // npz holds arrays only: the architecture's numbers ride along as scalars.
                let mut extra = Vec::new();
                for key in ["dim", "latent"] {
                    let v: f32 = self.metadata[key].parse().expect("a number");
                    extra.push((key.to_string(), Array::new(vec![], vec![v])));
                }
                let latent_in = self.metadata["latent_in"].parse::<f32>().unwrap_or(-1.0);
                extra.push(("latent_in".into(), Array::new(vec![], vec![latent_in])));
                let all: Vec<(&str, &Array)> = self
                    .tensors
                    .iter()
                    .map(|(k, a)| (k.as_str(), a))
                    .chain(extra.iter().map(|(k, a)| (k.as_str(), a)))
                    .collect();
                idrag_dataset::write_npz(path, &all)?;
            }
            ExportFormat::Safetensors => {
                let bytes: Vec<(String, Vec<u8>, Vec<usize>)> = self
                    .tensors
                    .iter()
                    .map(|(k, a)| {
                        let b = a.data.iter().flat_map(|v| v.to_le_bytes()).collect();
                        (k.clone(), b, a.shape.clone())
                    })
                    .collect();
                let views = bytes
                    .iter()
                    .map(|(k, b, shape)| {
                        safetensors::tensor::TensorView::new(
                            safetensors::Dtype::F32,
                            shape.clone(),
                            b,
                        )
                        .map(|v| (k.clone(), v))
                    })
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(|e| TrainError::Config(format!("safetensors: {e}")))?;
                let meta: HashMap<String, String> = self.metadata.clone().into_iter().collect();
                let data = safetensors::tensor::serialize(views, Some(meta))
                    .map_err(|e| TrainError::Config(format!("safetensors: {e}")))?;
                idrag_files::write_atomic(path, &data).map_err(io(path))?;
            }
        }
        Ok(())
    }
}
