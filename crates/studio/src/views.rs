//! What the page is sent and sends: the model, a session's state, the camera and
//! the view a request asks for, each checked where it is read.

use crate::document::{Document, ModelKind};
use crate::error::{ApiError, ApiResult, lock};
use crate::jobs::JobStatus;
use crate::session::Session;
use idrag_drag::EditSpec;
use idrag_render::{Camera, FieldStyle};
use serde::{Deserialize, Serialize};

/// The model, as the page needs it.
#[derive(Serialize)]
pub(crate) struct ModelInfo {
    /// Where the model came from: `checkpoints/tables, shape 3`, `flower`.
    title: String,
    describe: String,
    /// A procedural model's description, from its file.
    description: Option<String>,
    dim: usize,
    kind: ModelKind,
    parameter_names: Vec<String>,
    bounds: Option<Vec<(f64, f64)>>,
    /// 2D views show `[-extent, extent]²`.
    extent: f32,
    /// The 3D view's camera when opened (orbit and elevation in degrees).
    camera: CameraSpec,
}

impl ModelInfo {
    pub(crate) fn of(d: &dyn Document) -> ModelInfo {
        ModelInfo {
            title: d.title(),
            describe: d.describe(),
            description: d.description(),
            dim: d.dim(),
            kind: d.kind(),
            parameter_names: d.parameter_names(),
            bounds: d.bounds(),
            extent: FieldStyle::default().extent,
            camera: CameraSpec::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraSpec {
    orbit: f32,
    elevation: f32,
    distance: f32,
    fov: f32,
}

impl Default for CameraSpec {
    fn default() -> Self {
        let c = Camera::default();
        CameraSpec {
            orbit: c.orbit_deg,
            elevation: c.elevation_deg,
            distance: c.distance,
            fov: c.fov_deg,
        }
    }
}

impl CameraSpec {
    pub(crate) fn camera(self) -> ApiResult<Camera> {
        if ![self.orbit, self.elevation, self.distance, self.fov]
            .iter()
            .all(|v| v.is_finite())
            || !(1.2..=20.0).contains(&self.distance)
            || !(5.0..=120.0).contains(&self.fov)
            || self.elevation.abs() > 89.0
        {
            return Err(ApiError::bad(
                "camera: distance must be in [1.2, 20], fov in [5, 120] degrees, |elevation| ≤ 89",
            ));
        }
        Ok(Camera {
            orbit_deg: self.orbit,
            elevation_deg: self.elevation,
            distance: self.distance,
            target: [0.0; 3],
            fov_deg: self.fov,
        })
    }
}

#[derive(Serialize)]
pub(crate) struct ParameterRow {
    name: String,
    value: f64,
    opened: f64,
    min: Option<f64>,
    max: Option<f64>,
    meaning: Option<String>,
}

#[derive(Serialize)]
pub(crate) struct EditView {
    spec: EditSpec,
    report: idrag_drag::Report,
    baseline: Option<idrag_drag::Report>,
}

/// A session's state, as the page shows it.
#[derive(Serialize)]
pub(crate) struct StateView {
    session: String,
    theta: Vec<f64>,
    /// Procedural models: one row per parameter.
    parameters: Vec<ParameterRow>,
    /// Checkpoints: |z| and |z − z_opened|.
    latent_norm: Option<f64>,
    latent_change: Option<f64>,
    position: usize,
    length: usize,
    can_undo: bool,
    can_redo: bool,
    /// The current edit (the last applied), with its report.
    edit: Option<EditView>,
    job: Option<JobStatus>,
    replay_command: String,
}

/// A session's state as the page shows it.
pub(crate) fn state_view(doc: &dyn Document, id: &str, s: &Session) -> StateView {
    let theta = s.theta().to_vec();
    let procedural = doc.kind() == ModelKind::Procedural;
    let bounds = doc.bounds();
    let meanings = doc.parameter_meanings();
    let parameters = if procedural {
        doc.parameter_names()
            .into_iter()
            .enumerate()
            .map(|(i, name)| ParameterRow {
                meaning: meanings.get(i).filter(|m| !m.is_empty()).cloned(),
                name,
                value: theta[i],
                opened: s.theta0[i],
                min: bounds.as_ref().map(|b| b[i].0),
                max: bounds.as_ref().map(|b| b[i].1),
            })
            .collect()
    } else {
        Vec::new()
    };
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let change: Vec<f64> = theta.iter().zip(&s.theta0).map(|(a, b)| a - b).collect();
    StateView {
        session: id.to_string(),
        parameters,
        latent_norm: (!procedural).then(|| norm(&theta)),
        latent_change: (!procedural).then(|| norm(&change)),
        theta,
        position: s.cursor,
        length: s.entries.len(),
        can_undo: s.cursor > 0,
        can_redo: s.cursor < s.entries.len(),
        edit: s.current().map(|e| EditView {
            spec: e.spec.clone(),
            report: e.ours.report.clone(),
            baseline: e.baseline.as_ref().map(|b| b.report.clone()),
        }),
        job: s.job.as_ref().map(|j| lock(&j.status).clone()),
        replay_command: doc.replay_command(),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ViewQuery {
    #[serde(default = "default_size")]
    pub(crate) size: u32,
    /// `current` (default), `before` (where the current edit started) or `baseline`.
    #[serde(default)]
    pub(crate) variant: Variant,
    orbit: Option<f32>,
    elevation: Option<f32>,
    distance: Option<f32>,
    pub(crate) resolution: Option<usize>,
}

fn default_size() -> u32 {
    384
}

#[derive(Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Variant {
    #[default]
    Current,
    Before,
    Baseline,
}

impl ViewQuery {
    pub(crate) fn camera(&self) -> ApiResult<Camera> {
        let d = CameraSpec::default();
        CameraSpec {
            orbit: self.orbit.unwrap_or(d.orbit),
            elevation: self.elevation.unwrap_or(d.elevation),
            distance: self.distance.unwrap_or(d.distance),
            fov: d.fov,
        }
        .camera()
    }
}

/// θ of the asked-for variant.
pub(crate) fn variant_theta(s: &Session, v: Variant) -> ApiResult<Vec<f64>> {
    Ok(match v {
        Variant::Current => s.theta().to_vec(),
        Variant::Before => s.current().map_or(s.theta0.clone(), |e| e.start.clone()),
        Variant::Baseline => s
            .current()
            .and_then(|e| e.baseline.as_ref())
            .map(|b| b.theta.clone())
            .ok_or_else(|| {
                ApiError::conflict("the current edit has no baseline result yet (POST baseline)")
            })?,
    })
}
