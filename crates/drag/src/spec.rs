//! The edit file (docs/edit-files.md): constraints, solver settings, frozen
//! parameters. Unknown fields are errors that name them.

use crate::DragError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A whole edit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EditSpec {
    pub constraints: Vec<ConstraintSpec>,
    #[serde(default)]
    pub solver: SolverSpec,
    /// Parameter names (procedural) that the edit must not change.
    #[serde(default)]
    pub freeze: Vec<String>,
    /// Where the edit starts, when not at the model as loaded: an edit exported by
    /// `idrag studio` after earlier edits carries the state it started from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Start>,
    /// A decoder's latent prior (checkpoints only): `w Σ ((z − c) / σ)²` added to
    /// the energy, σ the training codes' spread, so that the code moves along the
    /// directions the training shapes vary in (docs/edit-files.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latent_prior: Option<LatentPriorSpec>,
}

/// The latent prior's weight and centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatentPriorSpec {
    pub weight: f64,
    /// `start` (the code the edit starts from: a cost on the change, which leaves
    /// unconstrained directions where they are) or `mean` (the training codes'
    /// mean: DeepSDF's Gaussian prior on codes).
    #[serde(default)]
    pub centre: PriorCentre,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PriorCentre {
    #[default]
    Start,
    Mean,
}

/// The state an edit starts from: parameters by name (procedural models; the ones
/// not named keep their loaded values) or a whole latent code (checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum Start {
    Params { params: BTreeMap<String, f64> },
    Latent { latent: Vec<f64> },
}

/// One constraint, tagged by `kind`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ConstraintSpec {
    /// Move the surface point `source` to `target`.
    Drag {
        source: Vec<f64>,
        target: Vec<f64>,
        /// Project `source` onto the surface along this direction (else along ∇f).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        direction: Option<Vec<f64>>,
        #[serde(default)]
        terms: TermsSpec,
    },
    /// Keep the surface point `point` where it is (a drag with `q = p`).
    Pin {
        point: Vec<f64>,
        #[serde(default)]
        terms: TermsSpec,
    },
    /// Keep orientation and/or curvature at a point that moves freely.
    Floating {
        point: Vec<f64>,
        #[serde(default)]
        terms: TermsSpec,
    },
}

impl ConstraintSpec {
    /// The constraint's terms, whatever its kind.
    pub fn terms(&self) -> &TermsSpec {
        match self {
            ConstraintSpec::Drag { terms, .. }
            | ConstraintSpec::Pin { terms, .. }
            | ConstraintSpec::Floating { terms, .. } => terms,
        }
    }
}

/// The energy terms of a constraint; a term given as a number is its weight.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermsSpec {
    /// Weight of `E_L`; default 1.0 on drags and pins, absent on floating points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_set: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curvature: Option<CurvatureSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt: Option<TiltSpec>,
}

/// `E_Curv` with target scale α: a number (weight, α = 1) or
/// `{weight, alpha, relative}`; `alpha` is a number or `"offset"` ([`Alpha`]).
/// With `relative`, the residual `κ − ακ⁰` is divided by
/// the source's curvature scale `s = max(max |κ⁰ᵢ|, 1)`, i.e. the weight by `s²`, so
/// that a sharp feature (a petal tip with κ = 204) does not swamp every other term;
/// the floor 1 (a radius of the domain's size) leaves flat points as they are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, try_from = "serde_json::Value")]
pub enum CurvatureSpec {
    Weight(f64),
    Full {
        weight: f64,
        alpha: Alpha,
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        relative: bool,
    },
}

/// The fields of a [`CurvatureSpec::Full`] as an edit file writes them, read
/// before they are checked (so that a wrong `alpha` or an unknown field is named,
/// not "did not match any variant").
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CurvatureFields {
    weight: f64,
    #[serde(default)]
    alpha: Option<AlphaText>,
    #[serde(default)]
    relative: bool,
}

impl TryFrom<serde_json::Value> for CurvatureSpec {
    type Error = String;
    fn try_from(v: serde_json::Value) -> Result<CurvatureSpec, String> {
        if let Some(w) = v.as_f64() {
            return Ok(CurvatureSpec::Weight(w));
        }
        if !v.is_object() {
            return Err(format!(
                "curvature must be a weight or {{\"weight\", \"alpha\", \"relative\"}}, not {v}"
            ));
        }
        let f: CurvatureFields =
            serde_json::from_value(v).map_err(|e| format!("curvature: {e}"))?;
        Ok(CurvatureSpec::Full {
            weight: f.weight,
            alpha: f.alpha.map_or(Ok(Alpha::default()), Alpha::try_from)?,
            relative: f.relative,
        })
    }
}

/// The curvature target of `E_Curv` (paper, eq. 5: `κ(θ, q) ≈ α κ(θ₀, p)`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Alpha {
    /// Every principal curvature scaled by this number (1: keep the curvature).
    Scale(f64),
    /// The curvatures the surface would have at the target had it moved by the
    /// drag's normal distance `d = (q − p)·n₀` as an offset surface:
    /// `κᵢ / (1 + κᵢ d)` (a sphere of radius r dragged out by d keeps its shape:
    /// radius r + d): what a drag that changes a local size asks for, not one that
    /// moves a feature (docs/edit-files.md has the measurements).
    Rule(AlphaRule),
}

/// The named rules of [`Alpha`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaRule {
    Offset,
}

/// How an edit file writes [`Alpha`], read before it is checked.
#[derive(Deserialize)]
#[serde(untagged)]
enum AlphaText {
    Number(f64),
    Name(String),
}

impl TryFrom<AlphaText> for Alpha {
    type Error = String;
    fn try_from(t: AlphaText) -> Result<Alpha, String> {
        match t {
            AlphaText::Number(a) => Alpha::scale(a),
            AlphaText::Name(n) => Alpha::named(&n),
        }
    }
}

/// `alpha` as a command line gives it: a finite number or a rule's name.
impl std::str::FromStr for Alpha {
    type Err = String;
    fn from_str(s: &str) -> Result<Alpha, String> {
        match s.parse::<f64>() {
            Ok(a) => Alpha::scale(a),
            Err(_) => Alpha::named(s),
        }
    }
}

impl Default for Alpha {
    fn default() -> Self {
        Alpha::Scale(1.0)
    }
}

impl Alpha {
    /// The largest |α| an edit may ask for: ten times the source's curvature (or
    /// its mirror image) is already a crease or a bubble; beyond it a floating
    /// point is pushed arbitrarily far to meet it (α = −1e5 moved one 259,519
    /// units away).
    pub const MAX_SCALE: f64 = 10.0;

    /// A scale α, refused outside ±[`MAX_SCALE`](Self::MAX_SCALE).
    pub fn scale(a: f64) -> Result<Alpha, String> {
        if a.is_finite() && a.abs() <= Self::MAX_SCALE {
            Ok(Alpha::Scale(a))
        } else {
            Err(format!(
                "alpha {} is outside -{m}..={m}: it scales the source's curvature, and beyond {m} times it there is no surface to keep (a crease or a bubble)",
                idrag_limits::show(a),
                m = Self::MAX_SCALE
            ))
        }
    }

    /// The rule of this name (`offset`).
    fn named(name: &str) -> Result<Alpha, String> {
        match name {
            "offset" => Ok(Alpha::Rule(AlphaRule::Offset)),
            _ => Err(format!(
                "alpha `{name}` is neither a number (the scale of the source's curvature) nor `offset`"
            )),
        }
    }

    /// How much `1 + κd` may shrink: past the centre of curvature the offset surface
    /// has a cusp, so the target curvature grows at most this many times.
    pub const OFFSET_FLOOR: f64 = 0.2;

    /// The target curvatures for source curvatures `k0` and normal drag distance `d`.
    pub fn target(self, k0: &[f64], d: f64) -> Vec<f64> {
        match self {
            Alpha::Scale(a) => k0.iter().map(|k| a * k).collect(),
            Alpha::Rule(AlphaRule::Offset) => k0
                .iter()
                .map(|k| k / (1.0 + k * d).max(Self::OFFSET_FLOOR))
                .collect(),
        }
    }

    /// Whether [`target`](Self::target) held a curvature at `1/OFFSET_FLOOR` times
    /// the source's: the drag `d` passes the centre of curvature (`1 + κd` below the
    /// floor), where the offset surface has a cusp.
    pub fn clamped(self, k0: &[f64], d: f64) -> bool {
        matches!(self, Alpha::Rule(AlphaRule::Offset))
            && k0.iter().any(|k| 1.0 + k * d < Self::OFFSET_FLOOR)
    }

    /// As the edit file spells it.
    pub fn describe(self) -> String {
        match self {
            Alpha::Scale(a) => format!("α {a}"),
            Alpha::Rule(AlphaRule::Offset) => "α offset".into(),
        }
    }
}

impl CurvatureSpec {
    pub fn weight(&self) -> f64 {
        match self {
            CurvatureSpec::Weight(w) | CurvatureSpec::Full { weight: w, .. } => *w,
        }
    }
    pub fn alpha(&self) -> Alpha {
        match self {
            CurvatureSpec::Weight(_) => Alpha::default(),
            CurvatureSpec::Full { alpha, .. } => *alpha,
        }
    }
    pub fn relative(&self) -> bool {
        matches!(self, CurvatureSpec::Full { relative: true, .. })
    }
}

/// `E_Tilt`: the source normal rotated by `angle_deg` (about `axis` in 3D).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltSpec {
    pub weight: f64,
    pub angle_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<Vec<f64>>,
}

/// The optimiser: Levenberg–Marquardt with continuation by default, or the paper's
/// Adam (docs/method.md: 2000 iterations, no stopping rule).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSpec {
    pub method: Optimizer,
    /// Iterations per step (default: Adam 2000, LM [`LM_ITERATIONS`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    /// Adam's step size (LM has none). Like the other settings that one method
    /// reads, written out only where it is not the default, so that an exported LM
    /// edit carries no Adam setting (which reading it back would refuse).
    #[serde(skip_serializing_if = "is_default_learning_rate")]
    pub learning_rate: f64,
    /// Move the targets in at least this many increments, each solved from the last.
    pub steps: usize,
    /// `auto` (LM's default): more increments where a drag is long, so that no step
    /// moves a target by more than `continuation_length`; `off` (Adam's default):
    /// `steps` increments.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub continuation: Option<Continuation>,
    /// The longest target move of one increment under `continuation: auto`.
    pub continuation_length: f64,
    /// Stop when the energy changes by less than this, relatively, over `stop_window` iterations.
    pub stop_tolerance: Option<f64>,
    #[serde(skip_serializing_if = "is_default_stop_window")]
    pub stop_window: usize,
    /// Stop when the energy is at most this (absolute): a relative tolerance never
    /// fires while E keeps shrinking geometrically towards 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stop_energy: Option<f64>,
    /// Stop when no parameter moves by more than this in an iteration, as a fraction of
    /// its range (parameters without a range, latent codes: absolute). Adam's steps stay
    /// near `learning_rate` until the gradients vanish, so this fires late for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stop_step: Option<f64>,
    /// How derivatives are computed (docs/method.md, "Derivatives").
    pub path: DerivativePath,
    /// Float precision of the energy and its gradients.
    pub precision: Precision,
    /// LM on a decoder's latent: the units its steps are measured in (see
    /// [`LatentScale`]).
    #[serde(skip_serializing_if = "LatentScale::is_unit")]
    pub latent_scale: LatentScale,
    /// LM on a decoder's latent: the metric its step is the least change in (see
    /// [`StepMetric`]); `None`: [`StepMetric::DEFAULT`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metric: Option<StepMetric>,
    /// LM's trust region: θ moves at most this far (Euclidean, in the step's units:
    /// [`LatentScale`] on a latent, each parameter's range on a procedural model)
    /// within one continuation increment. None (default): no region.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trust_radius: Option<f64>,
}

/// The units of LM's minimum-norm step in a decoder's latent: `unit` (each entry as
/// it is) or `spread` (each entry in units of the training codes' deviation σ_k, so
/// that of the steps meeting the constraints LM takes the one that moves the code
/// least as the training codes vary: along the directions the training shapes
/// differ in, where the decoder knows its shapes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatentScale {
    #[default]
    Unit,
    Spread,
}

/// The metric of LM's step on a decoder's latent: of the steps that meet the
/// linearised constraints, LM takes the least `|Δz|_G² = Δzᵀ G Δz` (docs/method.md,
/// "Solvers"), `G` a blend `w_l I + w_c Ĝ_codes + w_s Ĝ_surface` of three
/// metrics, each scaled to a mean diagonal of 1:
/// - `latent`: `G = I`, the Euclidean step, which moves the code as little as possible
///   in every coordinate alike;
/// - `codes`: `G = (Σ + ρI)⁻¹` with `Σ` the training codes' covariance (scaled to a mean
///   variance of 1, `ρ` = [`CODES_RIDGE`]): DeepSDF's Gaussian prior on codes as the
///   step's metric, so that the step goes along the directions the training shapes vary
///   in together (a table raised keeps its legs);
/// - `surface`: `G = Σᵥ aᵥ Jᵥ Jᵥᵀ / |gᵥ|²` over the current surface's vertices farther
///   than [`SURFACE_RADIUS`] from every dragged point (`Jᵥ = ∂f/∂z`, `gᵥ = ∇ₓf`, `aᵥ` the
///   vertex's area): `|Δz|²_G` is the area-weighted squared normal motion of the surface
///   away from the handles (boundary sensitivity, Berzins et al. 2023), so the step
///   changes the shape where it is dragged.
///
/// An edit file names one (`"metric": "codes"`) or a blend (`"metric": {"codes": 0.7,
/// "surface": 0.3}`). A procedural model's parameters are measured in their ranges
/// under every metric.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MetricText", into = "MetricText")]
pub struct StepMetric {
    pub latent: f64,
    pub codes: f64,
    pub surface: f64,
}

/// How an edit file writes a [`StepMetric`]: a name, or an object of the blend's
/// weights (read through a JSON value so that a wrong one is named as such).
#[derive(Serialize, Deserialize)]
#[serde(transparent)]
struct MetricText(serde_json::Value);

impl TryFrom<MetricText> for StepMetric {
    type Error = String;
    fn try_from(t: MetricText) -> Result<StepMetric, String> {
        let wrong = || {
            format!(
                "metric {} is neither a name (`latent`, `codes`, `surface`) nor the weights of a blend such as {{\"codes\": 0.7, \"surface\": 0.3}}",
                t.0
            )
        };
        match &t.0 {
            serde_json::Value::String(name) => name.parse(),
            serde_json::Value::Object(weights) => {
                let mut w = [0.0; 3];
                for (name, value) in weights {
                    w[StepMetric::index(name).ok_or_else(wrong)?] =
                        value.as_f64().ok_or_else(wrong)?;
                }
                StepMetric::from_weights(w)
            }
            _ => Err(wrong()),
        }
    }
}

impl From<StepMetric> for MetricText {
    fn from(m: StepMetric) -> MetricText {
        MetricText(match m.pure() {
            Some(name) => name.into(),
            None => {
                let weights: serde_json::Map<String, serde_json::Value> = (METRICS.iter())
                    .zip(m.weights())
                    .filter(|(_, w)| *w != 0.0)
                    .map(|(n, w)| (n.to_string(), w.into()))
                    .collect();
                weights.into()
            }
        })
    }
}

impl StepMetric {
    pub const LATENT: StepMetric = StepMetric {
        latent: 1.0,
        codes: 0.0,
        surface: 0.0,
    };
    pub const CODES: StepMetric = StepMetric {
        latent: 0.0,
        codes: 1.0,
        surface: 0.0,
    };
    pub const SURFACE: StepMetric = StepMetric {
        latent: 0.0,
        codes: 0.0,
        surface: 1.0,
    };
    /// The metric an edit file that names none gets.
    pub const DEFAULT: StepMetric = StepMetric::LATENT;

    /// A blend of the three; its weights are numbers ≥ 0, not all 0, and are kept
    /// as given (only their ratios matter).
    pub fn blend(latent: f64, codes: f64, surface: f64) -> Result<StepMetric, String> {
        StepMetric::from_weights([latent, codes, surface])
    }

    /// The blend of weights in the order of [`METRICS`].
    fn from_weights(w: [f64; 3]) -> Result<StepMetric, String> {
        if w.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || w.iter().sum::<f64>() <= 0.0 {
            return Err(format!(
                "a blend's weights are numbers ≥ 0, not all 0; got latent {}, codes {}, surface {}",
                w[0], w[1], w[2]
            ));
        }
        let [latent, codes, surface] = w;
        Ok(StepMetric {
            latent,
            codes,
            surface,
        })
    }

    /// The weights in the order of [`METRICS`].
    fn weights(self) -> [f64; 3] {
        [self.latent, self.codes, self.surface]
    }

    /// The place of a metric's name in [`METRICS`].
    fn index(name: &str) -> Option<usize> {
        METRICS.iter().position(|n| *n == name)
    }

    /// The name of a metric that is one of the three alone.
    fn pure(self) -> Option<&'static str> {
        let mut given = (METRICS.iter())
            .zip(self.weights())
            .filter(|(_, w)| *w > 0.0);
        match (given.next(), given.next()) {
            (Some((name, _)), None) => Some(name),
            _ => None,
        }
    }

    /// `latent`, `codes`, `surface`, or a blend as `codes=0.7,surface=0.3` (what
    /// [`FromStr`](std::str::FromStr) reads).
    pub fn name(self) -> String {
        if let Some(name) = self.pure() {
            return name.into();
        }
        let total: f64 = self.weights().iter().sum();
        (METRICS.iter())
            .zip(self.weights())
            .filter(|(_, w)| *w > 0.0)
            .map(|(n, w)| format!("{n}={}", idrag_limits::show(w / total)))
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// The three metrics a [`StepMetric`] blends, by name.
const METRICS: [&str; 3] = ["latent", "codes", "surface"];

impl std::str::FromStr for StepMetric {
    type Err = String;
    fn from_str(s: &str) -> Result<StepMetric, String> {
        if let Some(k) = StepMetric::index(s) {
            let mut w = [0.0; 3];
            w[k] = 1.0;
            return StepMetric::from_weights(w);
        }
        let unknown = || {
            format!(
                "metric `{s}` is none of `latent`, `codes`, `surface` or a blend such as `codes=0.7,surface=0.3`"
            )
        };
        let mut w = [0.0; 3];
        for part in s.split(',') {
            let (name, weight) = part.split_once('=').ok_or_else(unknown)?;
            w[StepMetric::index(name.trim()).ok_or_else(unknown)?] =
                weight.trim().parse().map_err(|_| unknown())?;
        }
        StepMetric::from_weights(w)
    }
}

/// The surface metric leaves out the vertices this close to a dragged point (the
/// handle's neighbourhood, which the drag is there to move; the JAX reference's 0.1).
pub const SURFACE_RADIUS: f64 = 0.1;

/// The ridge `ρ` of the codes metric `(Σ + ρI)⁻¹`: directions the training codes
/// never vary in still cost a finite amount (the JAX reference's value).
pub const CODES_RIDGE: f64 = 1e-3;

/// `auto` (default): `f32` on the kernel path (decoders: their weights are trained
/// in f32, and the paper's JAX stack runs f32), `f64` on the burn paths (procedural
/// models); or either explicitly.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    #[default]
    Auto,
    F64,
    F32,
}

/// `reference`: stacked burn autodiff (every field); `fast`: forward-mode jets on
/// burn tensors (decoders); `kernel`: the hand-written fast path (decoders: the
/// jets kernel; procedural models: the tree evaluated on forward-mode jets);
/// `auto` (default): the kernel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DerivativePath {
    #[default]
    Auto,
    Reference,
    Fast,
    Kernel,
}

/// Which optimiser moves θ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Optimizer {
    /// Levenberg–Marquardt on the residuals (`lm.rs`), the default.
    #[default]
    Lm,
    /// Adam on the energy (the paper's optimiser).
    Adam,
}

impl Optimizer {
    pub fn name(self) -> &'static str {
        match self {
            Optimizer::Lm => "lm",
            Optimizer::Adam => "adam",
        }
    }
}

/// How a drag is split into increments (see [`SolverSpec::continuation`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Continuation {
    Auto,
    Off,
}

/// LM's iterations per step by default: the reference converges in 2–10 per
/// increment.
pub const LM_ITERATIONS: usize = 60;
/// Adam's iterations per step by default (the paper's 2000).
pub const ADAM_ITERATIONS: usize = 2000;
/// The longest target move of one increment under `continuation: auto`, chosen by
/// `idrag bench neural-drag` (docs/edit-files.md).
pub const CONTINUATION_LENGTH: f64 = 0.005;

const DEFAULT_LEARNING_RATE: f64 = 1e-3;
const DEFAULT_STOP_WINDOW: usize = 50;

fn is_default_learning_rate(v: &f64) -> bool {
    *v == DEFAULT_LEARNING_RATE
}

fn is_default_stop_window(v: &usize) -> bool {
    *v == DEFAULT_STOP_WINDOW
}

impl LatentScale {
    fn is_unit(&self) -> bool {
        *self == LatentScale::Unit
    }
}

/// The solver settings that only one method reads.
const LM_ONLY: [&str; 3] = ["trust_radius", "latent_scale", "metric"];
const ADAM_ONLY: [&str; 2] = ["learning_rate", "stop_window"];

impl SolverSpec {
    /// Refuses a setting, among those an edit file gives (`given`), that the
    /// chosen method does not read: it would be ignored without a word.
    fn refuse_others_settings<'k>(
        &self,
        given: impl Iterator<Item = &'k String>,
    ) -> Result<(), DragError> {
        let (others, other) = match self.method {
            Optimizer::Lm => (&ADAM_ONLY[..], Optimizer::Adam),
            Optimizer::Adam => (&LM_ONLY[..], Optimizer::Lm),
        };
        for key in given {
            if others.contains(&key.as_str()) {
                return Err(DragError::Solver {
                    at: format!("solver.{key}"),
                    message: format!(
                        "is read by the {} method only, and this edit runs {}; remove it, or set \"method\": \"{}\"",
                        other.name(),
                        self.method.name(),
                        other.name()
                    ),
                });
            }
        }
        Ok(())
    }

    /// Refuses settings no solve can run with, naming the field (`solver.steps`).
    pub fn validate(&self) -> Result<(), DragError> {
        let s = self;
        let bad = |at: &str, message: String| DragError::Solver {
            at: format!("solver.{at}"),
            message,
        };
        idrag_limits::ITERATIONS
            .check("iterations", s.iterations())
            .map_err(|e| bad("iterations", e.to_string()))?;
        idrag_limits::STEPS
            .check("steps", s.steps)
            .map_err(|e| bad("steps", e.to_string()))?;
        if s.iterations() * s.steps > idrag_limits::ITERATIONS.max as usize {
            return Err(bad(
                "steps",
                format!(
                    "iterations × steps = {} is more than {}, the limit on the {}",
                    s.iterations() * s.steps,
                    idrag_limits::ITERATIONS.max,
                    idrag_limits::ITERATIONS.what
                ),
            ));
        }
        for (name, v) in [
            ("stop_tolerance", s.stop_tolerance),
            ("stop_energy", s.stop_energy),
            ("stop_step", s.stop_step),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v >= 0.0)
            {
                return Err(bad(name, format!("must be a number ≥ 0, not {v}")));
            }
        }
        if let Some(r) = s.trust_radius
            && !(r > 0.0 && r.is_finite())
        {
            return Err(bad(
                "trust_radius",
                format!("must be a positive number, not {r}"),
            ));
        }
        if s.metric.is_some_and(|m| m != StepMetric::LATENT)
            && s.latent_scale == LatentScale::Spread
        {
            return Err(bad(
                "latent_scale",
                "and solver.metric both set the units of the step: `metric` other than `latent` measures it in the training codes' covariance or the surface's motion; give one".into(),
            ));
        }
        if !(s.continuation_length > 0.0 && s.continuation_length.is_finite()) {
            return Err(bad(
                "continuation_length",
                format!("must be a positive number, not {}", s.continuation_length),
            ));
        }
        if !(s.learning_rate > 0.0 && s.learning_rate.is_finite()) {
            return Err(bad(
                "learning_rate",
                format!("must be a positive number, not {}", s.learning_rate),
            ));
        }
        Ok(())
    }

    /// The metric LM's step is measured in (the default when none is given); Adam's
    /// steps have none, and a latent prior under Adam is measured as under `latent`.
    pub fn step_metric(&self) -> StepMetric {
        match self.method {
            Optimizer::Lm => self.metric.unwrap_or(StepMetric::DEFAULT),
            Optimizer::Adam => StepMetric::LATENT,
        }
    }

    /// Iterations per step, the method's default when not given.
    pub fn iterations(&self) -> usize {
        self.iterations.unwrap_or(match self.method {
            Optimizer::Lm => LM_ITERATIONS,
            Optimizer::Adam => ADAM_ITERATIONS,
        })
    }
    /// The continuation in force: as given, else `auto` for LM and `off` for Adam.
    pub fn continuation(&self) -> Continuation {
        self.continuation.unwrap_or(match self.method {
            Optimizer::Lm => Continuation::Auto,
            Optimizer::Adam => Continuation::Off,
        })
    }
    /// How many increments a drag whose longest target move is `longest` takes.
    pub fn steps_for(&self, longest: f64) -> usize {
        match self.continuation() {
            Continuation::Off => self.steps,
            Continuation::Auto => {
                let auto = (longest / self.continuation_length).ceil();
                let cap = idrag_limits::STEPS.max as f64;
                self.steps.max(auto.min(cap) as usize).max(1)
            }
        }
    }
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: Optimizer::default(),
            iterations: None,
            learning_rate: DEFAULT_LEARNING_RATE,
            steps: 1,
            continuation: None,
            continuation_length: CONTINUATION_LENGTH,
            stop_tolerance: None,
            stop_window: DEFAULT_STOP_WINDOW,
            stop_energy: None,
            latent_scale: LatentScale::default(),
            trust_radius: None,
            metric: None,
            stop_step: None,
            path: DerivativePath::Auto,
            precision: Precision::Auto,
        }
    }
}

impl EditSpec {
    /// Parses an edit file's text; errors give the line, column and field.
    pub fn from_json(text: &str) -> Result<EditSpec, crate::DragError> {
        let spec: EditSpec = serde_json::from_str(text).map_err(|e| crate::DragError::Spec {
            at: format!("line {}, column {}", e.line(), e.column()),
            message: e.to_string(),
        })?;
        // What the typed parse lets through: a settings object written as a list
        // (serde reads `[1e-5]` as a struct's first field), and settings that the
        // chosen method does not read.
        let raw: serde_json::Value = serde_json::from_str(text).unwrap_or_default();
        let list_for_object = |at: String| crate::DragError::Spec {
            message: format!("{at} must be an object of named fields, not a list"),
            at,
        };
        for field in ["solver", "latent_prior", "start"] {
            if raw[field].is_array() {
                return Err(list_for_object(field.into()));
            }
        }
        for (i, c) in raw["constraints"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            if c["terms"].is_array() {
                return Err(list_for_object(format!("constraints[{i}].terms")));
            }
            if c["terms"]["tilt"].is_array() {
                return Err(list_for_object(format!("constraints[{i}].terms.tilt")));
            }
        }
        if let Some(given) = raw["solver"].as_object() {
            spec.solver.refuse_others_settings(given.keys())?;
        }
        Ok(spec)
    }
}
