//! What the studio edits: a field with parameters θ, which it can render at any θ
//! and edit from any θ. [`ModelDocument`] implements it for every model `idrag edit` opens
//! ([`idrag_app::open_editable`]: procedural models, model files, checkpoints with a
//! shape or latent).

use idrag_app::{AppError, Editable, ModelSource, with_field};
use idrag_drag::{DragError, EditResult, EditSpec, SolveOptions};
use idrag_field::Field;
use idrag_render::Sdf;
use serde::Serialize;

/// Procedural parameters (shown as a table) or a latent code (shown by its norm).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    Procedural,
    Neural,
}

/// A model opened in the studio.
pub trait Document: Send + Sync + 'static {
    /// 2 or 3.
    fn dim(&self) -> usize;
    /// One line naming the model (`circle`, `checkpoint checkpoints/glyphs, shape 3`).
    fn describe(&self) -> String;
    /// Where the model came from (checkpoint and shape, model name or file).
    fn title(&self) -> String;
    fn kind(&self) -> ModelKind;
    /// θ's names (procedural parameters, or `z0..` for a latent code).
    fn parameter_names(&self) -> Vec<String>;
    /// What each procedural parameter means (as the model file says), else nothing.
    fn parameter_meanings(&self) -> Vec<String>;
    /// A procedural model's description (as its file says), else nothing.
    fn description(&self) -> Option<String>;
    /// θ's ranges, when the model has them.
    fn bounds(&self) -> Option<Vec<(f64, f64)>>;
    /// θ as opened.
    fn theta0(&self) -> Vec<f64>;
    /// The field at θ: rendering, picking and meshing only ask for values.
    fn sdf_at<'a>(&'a self, theta: &[f64]) -> Box<dyn Sdf + 'a>;
    /// The model itself: what a live drag runs on ([`idrag_app::live`]).
    fn editable(&self) -> &Editable;
    /// Checks an edit from θ before it is run (points, weights, frozen names):
    /// the error names the constraint.
    fn check(&self, theta: &[f64], spec: &EditSpec) -> Result<(), DragError>;
    /// Runs an edit from θ (the options carry the method, progress and cancel flag),
    /// a decoder's surface checked for parts torn loose ([`idrag_app::whole`]).
    fn solve(
        &self,
        theta: &[f64],
        spec: &EditSpec,
        options: SolveOptions<'_>,
    ) -> idrag_app::Result<EditResult>;
    /// The `idrag edit` command that replays an exported edit file `EDIT.json`
    /// (the file carries the state the edit started from).
    fn replay_command(&self) -> String;
}

/// A model opened by the application layer, with the `idrag edit` line that replays
/// an exported edit on it.
pub struct ModelDocument {
    pub model: Editable,
    pub replay: String,
    /// What the model was opened from ([`ModelSource::title`]).
    pub title: String,
}

impl ModelDocument {
    /// Opens the model a source names; a mesh is refused (it has no parameters).
    pub fn open(source: &ModelSource) -> Result<ModelDocument, AppError> {
        Ok(ModelDocument {
            model: idrag_app::open_editable(source)?,
            replay: source.replay_command(),
            title: source.title(),
        })
    }
}

impl Document for ModelDocument {
    fn dim(&self) -> usize {
        self.model.dim()
    }
    fn describe(&self) -> String {
        self.model.describe()
    }
    fn title(&self) -> String {
        self.title.clone()
    }
    fn kind(&self) -> ModelKind {
        match self.model {
            Editable::Neural(_) => ModelKind::Neural,
            Editable::Procedural(_) => ModelKind::Procedural,
        }
    }
    fn parameter_names(&self) -> Vec<String> {
        with_field!(&self.model, f => f.theta_names())
    }
    fn parameter_meanings(&self) -> Vec<String> {
        match &self.model {
            Editable::Procedural(f) => f.model.params.iter().map(|p| p.meaning.clone()).collect(),
            Editable::Neural(_) => Vec::new(),
        }
    }
    fn description(&self) -> Option<String> {
        match &self.model {
            Editable::Procedural(f) => Some(f.model.description.clone()).filter(|d| !d.is_empty()),
            Editable::Neural(_) => None,
        }
    }
    fn bounds(&self) -> Option<Vec<(f64, f64)>> {
        with_field!(&self.model, f => f.theta_bounds())
    }
    fn theta0(&self) -> Vec<f64> {
        self.model.theta()
    }
    fn sdf_at<'a>(&'a self, theta: &[f64]) -> Box<dyn Sdf + 'a> {
        self.model.sdf_at(theta)
    }
    fn editable(&self) -> &Editable {
        &self.model
    }
    fn check(&self, theta: &[f64], spec: &EditSpec) -> Result<(), DragError> {
        with_field!(&self.model.at(theta), f => idrag_drag::check(f, spec))
    }
    fn solve(
        &self,
        theta: &[f64],
        spec: &EditSpec,
        options: SolveOptions<'_>,
    ) -> idrag_app::Result<EditResult> {
        idrag_app::whole::solve(&self.model.at(theta), spec, options).map(|e| e.result)
    }
    fn replay_command(&self) -> String {
        self.replay.clone()
    }
}
