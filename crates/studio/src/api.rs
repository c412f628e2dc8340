//! The HTTP API (README "Studio"): JSON in and out, PNG and OBJ for pictures and
//! meshes. Every refusal is a 4xx with `{"error": "..."}` naming what was wrong.

use crate::document::{Document, ModelKind};
use crate::live_job;
use crate::pick::{Picked, pick_3d, snap_2d, snap_3d};
use crate::server::blocking;
use crate::session::{Entry, Job, JobKind, JobState, JobStatus, Outcome, Session, export_spec};
use crate::surface;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use idrag_drag::{EditSpec, Method, SolveOptions, StopReason};
use idrag_render::{Camera, FieldStyle};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

const INDEX: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const VIEWER_JS: &str = include_str!("../assets/viewer.js");
const STYLE: &str = include_str!("../assets/style.css");

/// Sessions kept at once ([`idrag_limits::STUDIO_SESSIONS`]): a new one replaces the
/// least recently used session that runs no edit and has been left alone for
/// [`EVICT_AFTER`]; when there is none, creating a session is a 503.
const MAX_SESSIONS: usize = idrag_limits::STUDIO_SESSIONS.max as usize;
/// How long a session must be idle before a new session may replace it, so that
/// someone creating sessions in a loop cannot close a person's open page.
const EVICT_AFTER: std::time::Duration = std::time::Duration::from_secs(120);
/// Edits solved at once across all sessions ([`idrag_limits::STUDIO_JOBS`]); more is a 503.
const MAX_JOBS: usize = idrag_limits::STUDIO_JOBS.max as usize;
/// The most solver iterations (× steps) one edit may ask for.
pub const MAX_ITERATIONS: usize = idrag_limits::STUDIO_ITERATIONS.max as usize;
const MAX_CONSTRAINTS: usize = idrag_limits::STUDIO_CONSTRAINTS.max as usize;

/// The studio's shared state: the opened model and the sessions.
#[derive(Clone)]
pub struct Studio {
    inner: Arc<Inner>,
}

struct Inner {
    doc: Arc<dyn Document>,
    sessions: Mutex<HashMap<String, Arc<Mutex<Session>>>>,
    next_job: AtomicU64,
    /// Edit jobs running now, across sessions.
    jobs: Arc<std::sync::atomic::AtomicUsize>,
}

/// A slot among the [`MAX_JOBS`] running edits, given back when the job ends (also
/// when it panics).
pub(crate) struct JobSlot(Arc<std::sync::atomic::AtomicUsize>);

impl JobSlot {
    fn take(jobs: &Arc<std::sync::atomic::AtomicUsize>) -> Option<JobSlot> {
        jobs.fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n < MAX_JOBS).then_some(n + 1)
        })
        .ok()
        .map(|_| JobSlot(jobs.clone()))
    }
}

impl Drop for JobSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A refusal: the status and a message for the page.
#[derive(Debug)]
pub(crate) struct ApiError {
    pub(crate) status: StatusCode,
    pub(crate) message: String,
}

impl ApiError {
    pub(crate) fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
        }
    }
    pub(crate) fn bad(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, message)
    }
    pub(crate) fn conflict(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::CONFLICT, message)
    }
    fn busy(message: impl Into<String>) -> ApiError {
        ApiError::new(StatusCode::SERVICE_UNAVAILABLE, message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.status,
            Json(serde_json::json!({"error": self.message})),
        )
            .into_response()
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> ApiError {
        ApiError::new(r.status(), format!("request body: {}", r.body_text()))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> ApiError {
        ApiError::new(r.status(), format!("query: {}", r.body_text()))
    }
}

pub(crate) type ApiResult<T> = Result<T, ApiError>;

/// A poisoned lock only means a panic elsewhere; the data is still consistent
/// (every update is a single assignment), so go on rather than fail every request.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The model, as the page needs it.
#[derive(Serialize)]
struct ModelInfo {
    /// Where the model came from: `checkpoints/tables, shape 3`, `flower`.
    title: String,
    describe: String,
    dim: usize,
    kind: ModelKind,
    parameter_names: Vec<String>,
    bounds: Option<Vec<(f64, f64)>>,
    /// 2D views show `[-extent, extent]²`.
    extent: f32,
    /// The 3D view's camera when opened (orbit and elevation in degrees).
    camera: CameraSpec,
}

#[derive(Clone, Copy, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct CameraSpec {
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
    fn camera(self) -> ApiResult<Camera> {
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
struct ParameterRow {
    name: String,
    value: f64,
    opened: f64,
    min: Option<f64>,
    max: Option<f64>,
}

#[derive(Serialize)]
struct EditView {
    spec: EditSpec,
    report: idrag_drag::Report,
    baseline: Option<idrag_drag::Report>,
}

/// A session's state, as the page shows it.
#[derive(Serialize)]
struct StateView {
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

impl Studio {
    pub fn new(doc: Arc<dyn Document>) -> Studio {
        Studio {
            inner: Arc::new(Inner {
                doc,
                sessions: Mutex::new(HashMap::new()),
                next_job: AtomicU64::new(1),
                jobs: Default::default(),
            }),
        }
    }

    /// The page and the API.
    pub fn router(&self) -> Router {
        Router::new()
            .route("/", get(|| async { Html(INDEX) }))
            .route(
                "/app.js",
                get(|| async { ([(header::CONTENT_TYPE, "text/javascript")], APP_JS) }),
            )
            .route(
                "/viewer.js",
                get(|| async { ([(header::CONTENT_TYPE, "text/javascript")], VIEWER_JS) }),
            )
            .route(
                "/style.css",
                get(|| async { ([(header::CONTENT_TYPE, "text/css")], STYLE) }),
            )
            .route("/api/model", get(model_info))
            .route("/api/sessions", post(new_session))
            .route("/api/sessions/{id}", get(state))
            .route("/api/sessions/{id}/view", get(view))
            .route("/api/sessions/{id}/mesh", get(surface_mesh))
            .route("/api/sessions/{id}/pick", post(pick))
            .route("/api/sessions/{id}/edit", post(edit))
            .route("/api/sessions/{id}/baseline", post(baseline))
            .route("/api/sessions/{id}/job", get(job).delete(cancel))
            .route("/api/sessions/{id}/live", post(live_job::start))
            .route("/api/sessions/{id}/live/target", post(live_job::target))
            .route("/api/sessions/{id}/live/release", post(live_job::release))
            .route("/api/sessions/{id}/live/stream", get(live_job::stream))
            .route("/api/sessions/{id}/undo", post(undo))
            .route("/api/sessions/{id}/redo", post(redo))
            .route("/api/sessions/{id}/reset", post(reset))
            .route("/api/sessions/{id}/export/shape.obj", get(export_obj))
            .route("/api/sessions/{id}/export/shape.png", get(export_png))
            .route("/api/sessions/{id}/export/edit.json", get(export_edit))
            .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such page or API call") })
            .method_not_allowed_fallback(crate::server::method_not_allowed)
            .layer(axum::middleware::from_fn(crate::server::guard))
            .with_state(self.clone())
    }

    pub(crate) fn doc(&self) -> &Arc<dyn Document> {
        &self.inner.doc
    }

    pub(crate) fn session(&self, id: &str) -> ApiResult<Arc<Mutex<Session>>> {
        let s = lock(&self.inner.sessions).get(id).cloned().ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no session `{id}` (it may have expired: reload the page)"),
            )
        })?;
        lock(&s).last_used = std::time::Instant::now();
        Ok(s)
    }

    fn state_of(&self, id: &str, s: &Session) -> StateView {
        let doc = self.doc();
        let theta = s.theta().to_vec();
        let procedural = doc.kind() == ModelKind::Procedural;
        let bounds = doc.bounds();
        let parameters = if procedural {
            doc.parameter_names()
                .into_iter()
                .enumerate()
                .map(|(i, name)| ParameterRow {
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

    /// A running job's status before its first iteration, with a fresh id.
    pub(crate) fn new_job(&self, kind: JobKind, total: usize) -> JobStatus {
        JobStatus {
            id: self.inner.next_job.fetch_add(1, Ordering::Relaxed),
            kind,
            state: JobState::Running,
            phase: match kind {
                JobKind::Edit => "ours",
                JobKind::Baseline => "baseline",
                JobKind::Live => "live",
            },
            iteration: 0,
            total,
            energy: None,
            error: None,
        }
    }

    /// One of the [`MAX_JOBS`] slots for a running edit, or a 503.
    pub(crate) fn job_slot(&self) -> ApiResult<JobSlot> {
        JobSlot::take(&self.inner.jobs).ok_or_else(|| {
            ApiError::busy(format!(
                "{MAX_JOBS} edits are running in the studio, the most it solves at once; try again when one has finished"
            ))
        })
    }

    /// An edit a page may run: no `start` of its own, a sane number of constraints
    /// and iterations.
    pub(crate) fn checked_spec(&self, spec: EditSpec) -> ApiResult<EditSpec> {
        if spec.start.is_some() {
            return Err(ApiError::bad(
                "`spec.start` is set by the studio (the edit starts at the shape shown)",
            ));
        }
        if spec.constraints.is_empty() || spec.constraints.len() > MAX_CONSTRAINTS {
            return Err(ApiError::bad(format!(
                "an edit needs 1..={MAX_CONSTRAINTS} constraints, not {}",
                spec.constraints.len()
            )));
        }
        if spec.solver.iterations().saturating_mul(spec.solver.steps) > MAX_ITERATIONS {
            return Err(ApiError::bad(format!(
                "iterations × steps must be at most {MAX_ITERATIONS}"
            )));
        }
        Ok(spec)
    }

    /// θ of a session that runs no edit (else a 409), with the edit checked from
    /// there now, so that a point off the surface is a 422 here rather than a failed
    /// job. The caller locks the session again and starts the job if it is
    /// [`unchanged`](Self::unchanged).
    pub(crate) async fn checked_start(
        &self,
        session: &Mutex<Session>,
        spec: &EditSpec,
    ) -> ApiResult<Vec<f64>> {
        let start = {
            let s = lock(session);
            if s.running() {
                return Err(ApiError::conflict(
                    "an edit is running in this session: wait for it or cancel it",
                ));
            }
            s.theta().to_vec()
        };
        let (doc, th, sp) = (self.doc().clone(), start.clone(), spec.clone());
        blocking(move |_| doc.check(&th, &sp))
            .await?
            .map_err(|e| ApiError::bad(e.to_string()))?;
        Ok(start)
    }

    /// A 409 when the session started an edit or moved off `start` meanwhile.
    pub(crate) fn unchanged(s: &Session, start: &[f64]) -> ApiResult<()> {
        if s.running() || s.theta() != start {
            return Err(ApiError::conflict(
                "the session changed while the edit was checked: try again",
            ));
        }
        Ok(())
    }

    /// Starts a job on its own thread; the session must have none running, and a 503
    /// when [`MAX_JOBS`] edits are running already.
    fn start_job(
        &self,
        session: &Arc<Mutex<Session>>,
        s: &mut Session,
        kind: JobKind,
        task: Task,
        with_baseline: bool,
    ) -> ApiResult<JobStatus> {
        let slot = self.job_slot()?;
        let status = Arc::new(Mutex::new(
            self.new_job(kind, task.spec.solver.iterations() * task.spec.solver.steps),
        ));
        let cancel = Arc::new(AtomicBool::new(false));
        s.job = Some(Job {
            status: status.clone(),
            cancel: cancel.clone(),
            live: None,
        });
        let first = lock(&status).clone();
        let (doc, session) = (self.doc().clone(), session.clone());
        std::thread::spawn(move || {
            let _slot = slot;
            run_job(
                doc.as_ref(),
                &session,
                &status,
                &cancel,
                kind,
                task,
                with_baseline,
            )
        });
        Ok(first)
    }
}

/// What a job solves: an edit file from a state.
struct Task {
    start: Vec<f64>,
    spec: EditSpec,
}

/// The job's body: solve, then apply the result to the session (or report why not).
fn run_job(
    doc: &dyn Document,
    session: &Mutex<Session>,
    status: &Mutex<JobStatus>,
    cancel: &AtomicBool,
    kind: JobKind,
    task: Task,
    with_baseline: bool,
) {
    let solve = |method: Method| -> Result<Option<Outcome>, String> {
        lock(status).phase = match method {
            Method::Baseline => "baseline",
            Method::Full => "ours",
        };
        let mut progress = |i: usize, n: usize, e: f64| {
            if i.is_multiple_of(5) {
                let mut st = lock(status);
                st.iteration = i;
                st.total = n;
                st.energy = Some(e);
            }
        };
        // A bug in a model must fail this job, not leave the session waiting forever.
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let options = SolveOptions {
                method,
                progress: Some(&mut progress),
                cancel: Some(cancel),
            };
            doc.solve(&task.start, &task.spec, options)
        }))
        .map_err(|_| {
            "the solver stopped on an internal error (a bug: please report it)".to_string()
        })?
        .map_err(|e| e.to_string())?;
        Ok((r.report.stop_reason != StopReason::Cancelled).then(|| r.into()))
    };
    let finished = match kind {
        // (A live drag runs its own job, `live_job::run_job`.)
        JobKind::Edit | JobKind::Live => solve(Method::Full).and_then(|ours| match ours {
            // A cancelled baseline still leaves the edit itself applied.
            Some(ours) => Ok(Some(Finished::Edit {
                ours,
                baseline: if with_baseline {
                    solve(Method::Baseline)?.map(Box::new)
                } else {
                    None
                },
            })),
            None => Ok(None),
        }),
        JobKind::Baseline => solve(Method::Baseline).map(|b| b.map(Finished::Baseline)),
    };
    let mut s = lock(session);
    let mut st = lock(status);
    match finished {
        Err(e) => {
            st.state = JobState::Failed;
            st.error = Some(e);
        }
        Ok(None) => st.state = JobState::Cancelled,
        Ok(Some(f)) => {
            match f {
                Finished::Edit { ours, baseline } => s.push(Entry {
                    start: task.start,
                    spec: task.spec,
                    ours,
                    baseline: baseline.map(|b| *b),
                }),
                Finished::Baseline(b) => {
                    if let Some(i) = s.cursor.checked_sub(1) {
                        s.entries[i].baseline = Some(b);
                    }
                }
            }
            st.state = if cancel.load(Ordering::Relaxed) {
                JobState::Cancelled
            } else {
                JobState::Done
            };
        }
    }
}

/// What a job that ran to the end adds to the session.
enum Finished {
    /// A new entry, with its baseline if one was asked for and not cancelled.
    Edit {
        ours: Outcome,
        baseline: Option<Box<Outcome>>,
    },
    /// The baseline of the current entry.
    Baseline(Outcome),
}

async fn model_info(State(st): State<Studio>) -> Json<ModelInfo> {
    let d = st.doc();
    Json(ModelInfo {
        title: d.title(),
        describe: d.describe(),
        dim: d.dim(),
        kind: d.kind(),
        parameter_names: d.parameter_names(),
        bounds: d.bounds(),
        extent: FieldStyle::default().extent,
        camera: CameraSpec::default(),
    })
}

async fn new_session(State(st): State<Studio>) -> ApiResult<Json<StateView>> {
    let id = format!("{:016x}", rand::random::<u64>());
    let session = Arc::new(Mutex::new(Session::new(st.doc().theta0())));
    {
        let mut all = lock(&st.inner.sessions);
        while all.len() >= MAX_SESSIONS {
            let oldest = all
                .iter()
                .filter(|(_, s)| {
                    let s = lock(s);
                    !s.running() && s.last_used.elapsed() >= EVICT_AFTER
                })
                .min_by_key(|(_, s)| lock(s).last_used)
                .map(|(k, _)| k.clone());
            match oldest {
                Some(k) => all.remove(&k),
                None => {
                    return Err(ApiError::busy(format!(
                        "the studio has {MAX_SESSIONS} sessions open, all used in the last {} s; try again later",
                        EVICT_AFTER.as_secs()
                    )));
                }
            };
        }
        all.insert(id.clone(), session.clone());
    }
    let s = lock(&session);
    Ok(Json(st.state_of(&id, &s)))
}

async fn state(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<StateView>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    Ok(Json(st.state_of(&id, &s)))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ViewQuery {
    #[serde(default = "default_size")]
    size: u32,
    /// `current` (default), `before` (where the current edit started) or `baseline`.
    #[serde(default)]
    variant: Variant,
    orbit: Option<f32>,
    elevation: Option<f32>,
    distance: Option<f32>,
    resolution: Option<usize>,
}

fn default_size() -> u32 {
    384
}

#[derive(Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum Variant {
    #[default]
    Current,
    Before,
    Baseline,
}

impl ViewQuery {
    fn camera(&self) -> ApiResult<Camera> {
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
fn variant_theta(s: &Session, v: Variant) -> ApiResult<Vec<f64>> {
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

fn png(img: &image::RgbImage) -> ApiResult<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(bytes)
}

async fn render(st: &Studio, id: &str, q: &ViewQuery) -> ApiResult<Vec<u8>> {
    if !(16..=1024).contains(&q.size) {
        return Err(ApiError::bad(format!(
            "size must be 16..=1024 pixels, not {}",
            q.size
        )));
    }
    let cam = q.camera()?;
    let theta = variant_theta(&lock(st.session(id)?.as_ref()), q.variant)?;
    let (doc, size) = (st.doc().clone(), q.size);
    let img = blocking(move |_| {
        let sdf = doc.sdf_at(&theta);
        idrag_render::picture(sdf.as_ref(), &cam, size, size)
    })
    .await?;
    png(&img)
}

async fn view(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<ViewQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let bytes = render(&st, &id, &q?.0).await?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/png"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PickRequest {
    /// 2D: the clicked point in field coordinates.
    point: Option<Vec<f64>>,
    /// 2D: how far from the click the surface may be (default 0.1).
    radius: Option<f64>,
    /// 3D: where the page's ray met its mesh; the server moves it onto the surface.
    hit: Option<[f32; 3]>,
    /// 3D, without a mesh: the clicked pixel of a `size` view seen through `camera`.
    pixel: Option<[f32; 2]>,
    size: Option<u32>,
    camera: Option<CameraSpec>,
}

async fn pick(
    State(st): State<Studio>,
    Path(id): Path<String>,
    body: Result<Json<PickRequest>, JsonRejection>,
) -> ApiResult<Json<Picked>> {
    let Json(r) = body?;
    let theta = lock(st.session(&id)?.as_ref()).theta().to_vec();
    let doc = st.doc().clone();
    let found = if doc.dim() == 2 {
        let p = r
            .point
            .ok_or_else(|| ApiError::bad("a 2D pick needs `point`: [x, y]"))?;
        if p.len() != 2 || !p.iter().all(|v| v.is_finite()) {
            return Err(ApiError::bad(format!(
                "`point` must be two finite numbers, not {p:?}"
            )));
        }
        let radius = r.radius.unwrap_or(0.1);
        if !(radius > 0.0 && radius <= 2.0) {
            return Err(ApiError::bad("`radius` must be in (0, 2]"));
        }
        blocking(move |_| snap_2d(doc.sdf_at(&theta).as_ref(), [p[0], p[1]], radius)).await?
    } else if let Some(hit) = r.hit {
        if !hit.iter().all(|v| v.is_finite()) {
            return Err(ApiError::bad(format!(
                "`hit` must be three finite numbers, not {hit:?}"
            )));
        }
        blocking(move |_| snap_3d(doc.sdf_at(&theta).as_ref(), hit)).await?
    } else {
        let (px, size) = match (r.pixel, r.size) {
            (Some(px), Some(size)) => (px, size),
            _ => {
                return Err(ApiError::bad(
                    "a 3D pick needs `hit`: [x, y, z] (a point on the view's mesh), or `pixel`: [x, y], `size` and `camera`",
                ));
            }
        };
        if !(16..=4096).contains(&size) || !px.iter().all(|v| v.is_finite()) {
            return Err(ApiError::bad("`size` must be 16..=4096 and `pixel` finite"));
        }
        let cam = r.camera.unwrap_or_default().camera()?;
        blocking(move |_| pick_3d(doc.sdf_at(&theta).as_ref(), &cam, px[0], px[1], size, size))
            .await?
    };
    found
        .map(Json)
        .ok_or_else(|| ApiError::bad("no surface there: click on the shape's outline"))
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EditRequest {
    spec: EditSpec,
    /// Also run the level-set-only baseline of the same drag.
    #[serde(default)]
    with_baseline: bool,
}

async fn edit(
    State(st): State<Studio>,
    Path(id): Path<String>,
    body: Result<Json<EditRequest>, JsonRejection>,
) -> ApiResult<(StatusCode, Json<JobStatus>)> {
    let Json(r) = body?;
    let spec = st.checked_spec(r.spec)?;
    let session = st.session(&id)?;
    let start = st.checked_start(&session, &spec).await?;
    let mut s = lock(&session);
    Studio::unchanged(&s, &start)?;
    let status = st.start_job(
        &session,
        &mut s,
        JobKind::Edit,
        Task { start, spec },
        r.with_baseline,
    )?;
    Ok((StatusCode::ACCEPTED, Json(status)))
}

async fn baseline(
    State(st): State<Studio>,
    Path(id): Path<String>,
) -> ApiResult<(StatusCode, Json<JobStatus>)> {
    let session = st.session(&id)?;
    let mut s = lock(&session);
    if s.running() {
        return Err(ApiError::conflict("an edit is running in this session"));
    }
    let entry = s
        .current()
        .cloned()
        .ok_or_else(|| ApiError::conflict("no edit yet: the baseline is of the current edit"))?;
    if entry.baseline.is_some() {
        let done = JobStatus {
            state: JobState::Done,
            ..st.new_job(JobKind::Baseline, 0)
        };
        return Ok((StatusCode::OK, Json(done)));
    }
    let task = Task {
        start: entry.start,
        spec: entry.spec,
    };
    let status = st.start_job(&session, &mut s, JobKind::Baseline, task, false)?;
    Ok((StatusCode::ACCEPTED, Json(status)))
}

async fn job(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<JobStatus>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    s.job
        .as_ref()
        .map(|j| Json(lock(&j.status).clone()))
        .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, "no edit has run in this session"))
}

async fn cancel(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<JobStatus>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    let j = s
        .job
        .as_ref()
        .ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, "no edit has run in this session"))?;
    j.cancel.store(true, Ordering::Relaxed);
    if let Some(live) = &j.live {
        live.control.cancel();
    }
    Ok(Json(lock(&j.status).clone()))
}

fn history_step(
    st: &Studio,
    id: &str,
    what: &str,
    f: impl FnOnce(&mut Session) -> bool,
) -> ApiResult<Json<StateView>> {
    let session = st.session(id)?;
    let mut s = lock(&session);
    if s.running() {
        return Err(ApiError::conflict(format!(
            "an edit is running: cancel it before {what}"
        )));
    }
    if !f(&mut s) {
        return Err(ApiError::conflict(format!("nothing to {what}")));
    }
    Ok(Json(st.state_of(id, &s)))
}

async fn undo(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<StateView>> {
    history_step(&st, &id, "undo", Session::undo)
}

async fn redo(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<StateView>> {
    history_step(&st, &id, "redo", Session::redo)
}

async fn reset(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<StateView>> {
    history_step(&st, &id, "reset", |s| {
        s.reset();
        true
    })
}

/// A response the browser saves as the file `name`.
fn download(content_type: &'static str, name: &str, body: impl IntoResponse) -> Response {
    let disposition = format!("attachment; filename=\"{name}\"");
    (
        [
            (header::CONTENT_TYPE, content_type.to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    )
        .into_response()
}

async fn export_obj(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<ViewQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let obj = meshed(&st, &id, q?.0, |_, m| m.to_obj()).await?;
    Ok(download("model/obj", "shape.obj", obj))
}

/// The 3D shape of the asked-for variant at the asked-for resolution, handed to `f`
/// with its field (on a blocking thread).
async fn meshed<T: Send + 'static>(
    st: &Studio,
    id: &str,
    q: ViewQuery,
    f: impl FnOnce(&dyn idrag_render::Sdf, &idrag_mesh::Mesh) -> T + Send + 'static,
) -> ApiResult<T> {
    if st.doc().dim() != 3 {
        return Err(ApiError::bad(
            "a 2D model has no surface mesh: its picture is GET view or export/shape.png",
        ));
    }
    let res = q.resolution.unwrap_or(surface::DEFAULT_RESOLUTION);
    if !surface::RESOLUTIONS.contains(&res) {
        return Err(ApiError::bad(format!(
            "resolution must be {}..={}, not {res}",
            surface::RESOLUTIONS.start(),
            surface::RESOLUTIONS.end()
        )));
    }
    let theta = variant_theta(&lock(st.session(id)?.as_ref()), q.variant)?;
    let doc = st.doc().clone();
    blocking(move |cancel| {
        let sdf = doc.sdf_at(&theta);
        let opts = idrag_mesh::MeshOptions::at(res);
        match idrag_mesh::mesh_zero_set(sdf.as_ref(), &opts, &mut |_| cancel.check()) {
            Ok(idrag_mesh::Meshed {
                zero_set: idrag_mesh::ZeroSet::Surface(m),
                ..
            }) => Ok(f(sdf.as_ref(), &m)),
            Ok(_) => Err("a 2D field has no surface mesh".to_string()),
            Err(e) => Err(e.to_string()),
        }
    })
    .await?
    .map_err(ApiError::bad)
}

/// The 3D shape for the page's WebGL view ([`surface::encode`]'s binary).
async fn surface_mesh(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<ViewQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let bytes = meshed(&st, &id, q?.0, surface::encode).await?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes,
    )
        .into_response())
}

async fn export_png(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<ViewQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let bytes = render(&st, &id, &q?.0).await?;
    Ok(download("image/png", "shape.png", bytes))
}

async fn export_edit(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Response> {
    let session = st.session(&id)?;
    let s = lock(&session);
    let e = s
        .current()
        .ok_or_else(|| ApiError::conflict("no edit yet: drag a point first"))?;
    let doc = st.doc();
    let spec = export_spec(
        e,
        &doc.parameter_names(),
        doc.kind() == ModelKind::Procedural,
    );
    let text = serde_json::to_string_pretty(&spec)
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    Ok(download("application/json", "edit.json", text))
}
