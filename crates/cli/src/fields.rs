//! `--model` and its companions, as every command that opens a model takes them
//! (the opening itself is [`idrag_app::open`]).

use clap::Args;
use idrag_app::ModelSource;
use std::path::PathBuf;

/// Which model, at which parameters.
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
    pub fn source(&self) -> ModelSource {
        ModelSource {
            model: self.model.clone(),
            params: self.param.clone(),
            params_file: self.params_file.clone(),
            shape: self.shape,
            latent: self.latent.clone(),
            code: None,
        }
    }
}
