//! The HTTP API (docs/studio.md): JSON in and out, PNG and OBJ for pictures and
//! meshes. Every refusal is a 4xx with `{"error": "..."}` naming what was wrong
//! ([`crate::error`]); the handlers read the request, call the session, job and
//! view code, and answer.

use crate::document::{Document, ModelKind};
use crate::error::{ApiError, ApiResult, lock};
use crate::jobs::{JobKind, JobState, JobStatus, Jobs, Task, checked_spec};
use crate::live_job;
use crate::pick::{Picked, pick_3d, snap_2d, snap_3d};
use crate::server::blocking;
use crate::session::{Session, export_spec};
use crate::sessions::Sessions;
use crate::surface;
use crate::views::{ModelInfo, StateView, Variant, ViewQuery, state_view, variant_theta};
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use idrag_app::AppError;
use idrag_drag::EditSpec;
use serde::Deserialize;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};

const INDEX: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const VIEWER_JS: &str = include_str!("../assets/viewer.js");
const STYLE: &str = include_str!("../assets/style.css");

/// The studio's shared state: the opened model and the sessions.
#[derive(Clone)]
pub struct Studio {
    inner: Arc<Inner>,
}

struct Inner {
    doc: Arc<dyn Document>,
    sessions: Sessions,
    jobs: Jobs,
    /// The live streams open across sessions.
    streams: live_job::OpenStreams,
}

impl Studio {
    pub fn new(doc: Arc<dyn Document>) -> Studio {
        Studio {
            inner: Arc::new(Inner {
                doc,
                sessions: Sessions::default(),
                jobs: Jobs::default(),
                streams: Default::default(),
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
            .route("/api/sessions/{id}/live/frames", get(live_job::frames))
            .route("/api/sessions/{id}/undo", post(undo))
            .route("/api/sessions/{id}/redo", post(redo))
            .route("/api/sessions/{id}/reset", post(reset))
            .route("/api/sessions/{id}/export/shape.obj", get(export_obj))
            .route("/api/sessions/{id}/export/shape.png", get(export_png))
            .route("/api/sessions/{id}/export/edit.json", get(export_edit))
            .fallback(|| async { ApiError::not_found("no such page or API call") })
            .method_not_allowed_fallback(crate::server::method_not_allowed)
            .layer(axum::middleware::from_fn(crate::server::guard))
            .with_state(self.clone())
    }

    pub(crate) fn doc(&self) -> &Arc<dyn Document> {
        &self.inner.doc
    }

    pub(crate) fn session(&self, id: &str) -> ApiResult<Arc<Mutex<Session>>> {
        self.inner.sessions.get(id)
    }

    /// Whether session `id`'s page mesh has been linearised, so that a live drag
    /// starts by moving it (`false` for an unknown session or before `GET mesh`).
    pub fn page_mesh_linearised(&self, id: &str) -> bool {
        self.session(id).is_ok_and(|s| {
            crate::error::lock(&s)
                .shown
                .as_ref()
                .is_some_and(|m| m.shown.linearised().is_some())
        })
    }

    pub(crate) fn jobs(&self) -> &Jobs {
        &self.inner.jobs
    }

    pub(crate) fn streams(&self) -> &live_job::OpenStreams {
        &self.inner.streams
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
        blocking(move |_| doc.check(&th, &sp)).await??;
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

    fn state_of(&self, id: &str, s: &Session) -> Json<StateView> {
        Json(state_view(self.doc().as_ref(), id, s))
    }
}

async fn model_info(State(st): State<Studio>) -> Json<ModelInfo> {
    Json(ModelInfo::of(st.doc().as_ref()))
}

async fn new_session(State(st): State<Studio>) -> ApiResult<Json<StateView>> {
    let (id, session) = st.inner.sessions.create(st.doc().theta0())?;
    let s = lock(&session);
    Ok(st.state_of(&id, &s))
}

async fn state(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<StateView>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    Ok(st.state_of(&id, &s))
}

async fn render(st: &Studio, id: &str, q: &ViewQuery) -> ApiResult<Vec<u8>> {
    idrag_limits::STUDIO_IMAGE_SIZE.check("size", q.size as usize)?;
    let cam = q.camera()?;
    let theta = variant_theta(&lock(st.session(id)?.as_ref()), q.variant)?;
    let (doc, size) = (st.doc().clone(), q.size);
    let img = blocking(move |_| {
        let sdf = doc.sdf_at(&theta);
        idrag_render::picture(sdf.as_ref(), &cam, size, size)
    })
    .await?;
    Ok(idrag_app::bundle::png_bytes(&img)?)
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
    camera: Option<crate::views::CameraSpec>,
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
        idrag_limits::IMAGE_SIZE.check("size", size as usize)?;
        if !px.iter().all(|v| v.is_finite()) {
            return Err(ApiError::bad("`pixel` must be finite"));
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
    let spec = checked_spec(r.spec)?;
    let session = st.session(&id)?;
    let start = st.checked_start(&session, &spec).await?;
    let mut s = lock(&session);
    Studio::unchanged(&s, &start)?;
    let task = Task {
        start,
        spec,
        with_baseline: r.with_baseline,
    };
    let status = st
        .jobs()
        .start(st.doc(), &session, &mut s, JobKind::Edit, task)?;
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
            ..st.jobs().status(JobKind::Baseline, 0)
        };
        return Ok((StatusCode::OK, Json(done)));
    }
    let task = Task {
        start: entry.start,
        spec: entry.spec,
        with_baseline: false,
    };
    let status = st
        .jobs()
        .start(st.doc(), &session, &mut s, JobKind::Baseline, task)?;
    Ok((StatusCode::ACCEPTED, Json(status)))
}

async fn job(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<JobStatus>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    s.job
        .as_ref()
        .map(|j| Json(lock(&j.status).clone()))
        .ok_or_else(|| ApiError::not_found("no edit has run in this session"))
}

async fn cancel(State(st): State<Studio>, Path(id): Path<String>) -> ApiResult<Json<JobStatus>> {
    let session = st.session(&id)?;
    let s = lock(&session);
    let j = s
        .job
        .as_ref()
        .ok_or_else(|| ApiError::not_found("no edit has run in this session"))?;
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
    Ok(st.state_of(id, &s))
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
    let (obj, _) = meshed(&st, &id, q?.0, |_, m| m.to_obj()).await?;
    Ok(download("model/obj", "shape.obj", obj))
}

/// The 3D shape of the asked-for variant at the asked-for resolution, handed to `f`
/// with its field (on a blocking thread), and the θ it is at.
async fn meshed<T: Send + 'static>(
    st: &Studio,
    id: &str,
    q: ViewQuery,
    f: impl FnOnce(&dyn idrag_render::Sdf, &idrag_mesh::Mesh) -> T + Send + 'static,
) -> ApiResult<(T, Vec<f64>)> {
    if st.doc().dim() != 3 {
        return Err(ApiError::bad(
            "a 2D model has no surface mesh: its picture is GET view or export/shape.png",
        ));
    }
    let res = q.resolution.unwrap_or(surface::DEFAULT_RESOLUTION);
    idrag_limits::STUDIO_MESH_RESOLUTION.check("resolution", res)?;
    let theta = variant_theta(&lock(st.session(id)?.as_ref()), q.variant)?;
    let doc = st.doc().clone();
    let at = theta.clone();
    let made = blocking(move |cancel| {
        let sdf = doc.sdf_at(&theta);
        let opts = idrag_mesh::MeshOptions::at(res);
        match idrag_mesh::mesh_zero_set(sdf.as_ref(), &opts, &mut |_| cancel.check()) {
            Ok(idrag_mesh::Meshed {
                zero_set: idrag_mesh::ZeroSet::Surface(m),
                ..
            }) => Ok(f(sdf.as_ref(), &m)),
            Ok(_) => Err(AppError::Invalid("a 2D field has no surface mesh".into())),
            Err(e) => Err(e.into()),
        }
    })
    .await??;
    Ok((made, at))
}

/// The response header naming the mesh a page was sent, when a live drag can
/// start from it (`GET live/frames?mesh=` then sends no mesh the page has).
pub const MESH_TOKEN: &str = "x-idrag-mesh";

/// The 3D shape for the page's WebGL view ([`surface::encode`]'s binary).
async fn surface_mesh(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<ViewQuery>, QueryRejection>,
) -> ApiResult<Response> {
    let q = q?.0;
    let keep = q.variant == Variant::Current
        && q.resolution.unwrap_or(surface::DEFAULT_RESOLUTION) == surface::DEFAULT_RESOLUTION;
    let ((bytes, mesh), theta) = meshed(&st, &id, q, surface::encode).await?;
    let bytes = std::sync::Arc::new(bytes);
    // The mesh the page now shows: a live drag from this θ starts from it,
    // linearised behind this response, and its stream names it by the token.
    let token = keep.then(crate::session::new_token);
    if let Some(token) = token {
        lock(st.session(&id)?.as_ref()).show(st.doc(), token, theta, mesh, bytes.clone());
    }
    let mut response = (
        [
            (header::CONTENT_TYPE, "application/octet-stream"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        bytes.as_ref().clone(),
    )
        .into_response();
    if let Some(token) = token {
        response
            .headers_mut()
            .insert(MESH_TOKEN, header::HeaderValue::from(token));
    }
    Ok(response)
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
