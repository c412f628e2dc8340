//! The live drag's HTTP side (docs/studio.md): `POST live` starts a drag at its
//! source, `POST live/target` moves it, `POST live/release` ends it, and
//! `GET live/stream` sends the surfaces as server-sent events (`surface`: JSON with
//! the base64 mesh or PNG; `end`: how the job ended). The loop itself is
//! [`crate::live::run_live`].

use crate::api::Studio;
use crate::document::Document;
use crate::error::{ApiError, ApiResult, lock};
use crate::jobs::{
    Finished, JobContext, JobKind, JobState, JobStatus, NewJob, Phase, checked_spec,
};
use crate::live::{Frame, LiveControl, LiveEdit, LiveEnd, LiveOptions, Picture, run_live};
use crate::session::Entry;
use crate::stream::{LiveChannel, LiveEvent, MeshRef};
use crate::surface::FrameBase;
use axum::Json;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use idrag_app::AppError;
use idrag_drag::{ConstraintSpec, EditSpec, Method, SolveOptions};
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LiveRequest {
    /// The edit with the drag at its source (its target is the source, or where the
    /// mouse is already).
    spec: EditSpec,
    /// Which constraint the mouse moves (default the first).
    #[serde(default)]
    drag: usize,
    #[serde(default)]
    with_baseline: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TargetRequest {
    target: Vec<f64>,
}

pub(crate) async fn start(
    State(st): State<Studio>,
    Path(id): Path<String>,
    body: Result<Json<LiveRequest>, JsonRejection>,
) -> ApiResult<(StatusCode, Json<JobStatus>)> {
    let Json(r) = body?;
    let spec = checked_spec(r.spec)?;
    if !matches!(
        spec.constraints.get(r.drag),
        Some(ConstraintSpec::Drag { .. })
    ) {
        return Err(ApiError::bad(format!(
            "constraint {} is not a drag: `drag` names the constraint the mouse moves",
            r.drag
        )));
    }
    let session = st.session(&id)?;
    let start = st.checked_start(&session, &spec).await?;
    let mut s = lock(&session);
    Studio::unchanged(&s, &start)?;
    // The exact mesh the page has, if it was meshed at this θ: the drag carries
    // it (the first refresh only linearises it, when that has not run yet).
    let shown = s.shown_mesh(&start);
    let cancel = Arc::new(AtomicBool::new(false));
    let channel = Arc::new(LiveChannel {
        control: LiveControl::with_cancel(cancel.clone()),
        events: tokio::sync::watch::channel(None).0,
        page_mesh: shown.as_ref().map(|p| p.token),
    });
    let job = NewJob {
        kind: JobKind::Live,
        total: spec.solver.iterations() * spec.solver.steps,
        cancel,
        live: Some(channel.clone()),
    };
    let last = Arc::new(Mutex::new(Sent::from_page(shown.as_ref())));
    let task = LiveTask {
        start,
        spec,
        drag: r.drag,
        with_baseline: r.with_baseline,
        shown,
    };
    let doc = st.doc().clone();
    let (work_doc, work_channel, work_last) = (doc.clone(), channel.clone(), last.clone());
    let shown_in = session.clone();
    let status = st.jobs().spawn(
        &session,
        &mut s,
        job,
        move |ctx| run_job(work_doc.as_ref(), ctx, &work_channel, task, &work_last),
        move |status| {
            let mut sent = lock(&last);
            // The release's exact mesh is what the page shows next: the next drag
            // starts from it, linearised behind.
            let show =
                |token, theta, mesh, bytes| lock(&shown_in).show(&doc, token, theta, mesh, bytes);
            ended(&channel, status, &mut sent, show)
        },
    )?;
    Ok((StatusCode::ACCEPTED, Json(status)))
}

/// The live drag running in a session.
fn channel(st: &Studio, id: &str) -> ApiResult<Arc<LiveChannel>> {
    let session = st.session(id)?;
    let s = lock(&session);
    s.job
        .as_ref()
        .filter(|j| lock(&j.status).state == JobState::Running)
        .and_then(|j| j.live.clone())
        .ok_or_else(|| ApiError::conflict("no live drag is running in this session (POST live)"))
}

fn checked_target(st: &Studio, t: Vec<f64>) -> ApiResult<Vec<f64>> {
    let dim = st.doc().dim();
    idrag_app::live::check_target(dim, &t)?;
    // The surfaces are meshed in [-1, 1]^d: a target outside could not be shown.
    if t.iter().any(|v| v.abs() > 1.0) {
        return Err(ApiError::bad(format!(
            "target {t:?} is outside the domain [-1, 1]^{dim} the shape is shown in"
        )));
    }
    Ok(t)
}

/// A new target for the running live drag, given to `f` (retarget or release).
fn steer(
    st: &Studio,
    id: &str,
    body: Result<Json<TargetRequest>, JsonRejection>,
    f: impl FnOnce(&crate::live::LiveControl, Vec<f64>),
) -> ApiResult<()> {
    let Json(r) = body?;
    let t = checked_target(st, r.target)?;
    f(&channel(st, id)?.control, t);
    Ok(())
}

pub(crate) async fn target(
    State(st): State<Studio>,
    Path(id): Path<String>,
    body: Result<Json<TargetRequest>, JsonRejection>,
) -> ApiResult<StatusCode> {
    steer(&st, &id, body, |c, t| c.retarget(t))?;
    Ok(StatusCode::NO_CONTENT)
}

pub(crate) async fn release(
    State(st): State<Studio>,
    Path(id): Path<String>,
    body: Result<Json<TargetRequest>, JsonRejection>,
) -> ApiResult<StatusCode> {
    steer(&st, &id, body, |c, t| c.release(t))?;
    Ok(StatusCode::ACCEPTED)
}

/// `GET live/stream`: the events as server-sent events, each surface's payload in
/// base64 (what an `EventSource` or `curl` reads).
pub(crate) async fn stream(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<StreamQuery>, QueryRejection>,
) -> ApiResult<Sse<impl futures_util::Stream<Item = Result<Event, std::convert::Infallible>>>> {
    use futures_util::StreamExt;
    let events = drawable_events(&st, &id, q?.0)?
        .map(|e| Ok(Event::default().event(e.name).data(e.sse_data())));
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// `GET live/frames`: the same events as one binary stream of messages
/// ([`LiveEvent::binary`]; the page reads it with `fetch`): no base64, and an
/// offsets frame is 2 bytes a vertex.
pub(crate) async fn frames(
    State(st): State<Studio>,
    Path(id): Path<String>,
    q: Result<Query<StreamQuery>, QueryRejection>,
) -> ApiResult<axum::response::Response> {
    use futures_util::StreamExt;
    let events = drawable_events(&st, &id, q?.0)?
        .map(|e| Ok::<_, std::convert::Infallible>(axum::body::Bytes::from(e.binary())));
    axum::response::Response::builder()
        .header(axum::http::header::CONTENT_TYPE, "application/octet-stream")
        .header(axum::http::header::CACHE_CONTROL, "no-store")
        .body(axum::body::Body::from_stream(events))
        .map_err(|e| ApiError::bad(format!("the live stream: {e}")))
}

/// A live stream's query: `mesh`, the token of the mesh the page has (`GET mesh`'s
/// `x-idrag-mesh`, a final surface's `page_mesh`): when the drag starts from it,
/// the stream does not send it again.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct StreamQuery {
    mesh: Option<u64>,
}

/// The live drag's events for one listener: the newest first (one sent before it
/// listened), then each change, every one drawable on what this listener got.
fn drawable_events(
    st: &Studio,
    id: &str,
    q: StreamQuery,
) -> ApiResult<impl futures_util::Stream<Item = Arc<LiveEvent>> + use<>> {
    let session = st.session(id)?;
    let (rx, slots, has_page_mesh) = {
        let s = lock(&session);
        let channel = s
            .job
            .as_ref()
            .and_then(|j| j.live.as_ref())
            .ok_or_else(|| ApiError::conflict("no live drag in this session (POST live)"))?;
        let rx = channel.events.subscribe();
        let has_page_mesh = q.mesh.is_some() && q.mesh == channel.page_mesh;
        let limit = |l: idrag_limits::Limit, whose: &str| {
            ApiError::new(
                StatusCode::TOO_MANY_REQUESTS,
                format!(
                    "{whose} has {} live streams open already, the most it serves: close one (an ended drag's stream closes by itself)",
                    l.max
                ),
            )
        };
        // An ended drag's stream sends its last event and closes at once: it holds
        // no slot, so any number of late listeners are answered.
        if rx.borrow().as_ref().is_some_and(|e| e.last) {
            (rx, None, has_page_mesh)
        } else {
            let session_slot = s
                .streams
                .take(idrag_limits::STUDIO_STREAMS_PER_SESSION.max as usize)
                .ok_or_else(|| limit(idrag_limits::STUDIO_STREAMS_PER_SESSION, "this session"))?;
            let studio_slot = st
                .streams()
                .take(idrag_limits::STUDIO_STREAMS.max as usize)
                .ok_or_else(|| limit(idrag_limits::STUDIO_STREAMS, "the studio"))?;
            (rx, Some([session_slot, studio_slot]), has_page_mesh)
        }
    };
    // The newest event first (one sent before the page listened), then each change;
    // the stream ends with the job's last event (a late listener gets just that one).
    // An offsets frame whose mesh this stream has not delivered comes after that
    // mesh frame, so that every frame the page gets can be drawn (the page's own
    // mesh, version 0, counts as delivered when the page names it).
    // The slots go with the stream's state: freed when it ends or its client leaves.
    let events = futures_util::stream::unfold(
        (rx, true, false, has_page_mesh.then_some(0), slots),
        |(mut rx, first, ended, delivered, slots)| async move {
            if ended || (!first && rx.changed().await.is_err()) {
                return None;
            }
            let ev = rx.borrow_and_update().clone();
            let last = ev.as_ref().is_some_and(|e| e.last);
            let out = ev.map(|e| e.drawable_after(delivered)).unwrap_or_default();
            let delivered = out
                .iter()
                .rev()
                .find_map(|e| e.mesh_version())
                .or(delivered);
            Some((out, (rx, false, last, delivered, slots)))
        },
    );
    use futures_util::StreamExt;
    Ok(events.map(futures_util::stream::iter).flatten())
}

/// Live streams open at once, counted (per session and per studio).
#[derive(Clone, Default)]
pub(crate) struct OpenStreams(Arc<AtomicUsize>);

/// One open stream's place in an [`OpenStreams`], given back when dropped.
pub(crate) struct StreamSlot(Arc<AtomicUsize>);

impl OpenStreams {
    /// A slot, unless `max` streams are open.
    pub(crate) fn take(&self, max: usize) -> Option<StreamSlot> {
        self.0
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < max).then_some(n + 1)
            })
            .ok()
            .map(|_| StreamSlot(self.0.clone()))
    }
}

impl Drop for StreamSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

struct LiveTask {
    start: Vec<f64>,
    spec: EditSpec,
    drag: usize,
    with_baseline: bool,
    shown: Option<crate::session::PageMesh>,
}

/// The surface event the page draws: the frame's figures as a JSON header and its
/// surface as the payload (`format`: `mesh` or `offsets` in [`crate::surface`]'s
/// binaries, `png`); an offsets frame names the version of the mesh frame it moves
/// (`mesh`) and is encoded along that frame's normals (`base`).
fn surface_event(
    version: u64,
    f: &Frame,
    last: bool,
    moves: Option<(u64, &FrameBase)>,
) -> (
    serde_json::Map<String, serde_json::Value>,
    Vec<u8>,
    Option<FrameBase>,
) {
    let (format, bytes, base) = match &f.picture {
        Picture::Mesh(m) => {
            let (bytes, base) = FrameBase::encode(m);
            ("mesh", bytes, Some(base))
        }
        Picture::Positions(p) => {
            match moves.and_then(|(_, b)| crate::surface::encode_offsets(b, p)) {
                Some(bytes) => ("offsets", bytes, None),
                // Positions for no mesh this stream sent: nothing to draw them on.
                None => ("none", Vec::new(), None),
            }
        }
        Picture::Png(png) => ("png", png.clone(), None),
    };
    let header = serde_json::json!({
        "version": version,
        "final": last,
        "kind": f.kind,
        "iteration": f.iteration,
        "energy": f.energy,
        "resolution": f.resolution,
        "vertices": f.vertices,
        "faces": f.faces,
        "error": f.error,
        "note": f.note,
        "solve_ms": f.solve_ms,
        "surface_ms": f.surface_ms,
        "refresh_ms": f.refresh_ms,
        "format": format,
        "mesh": moves.map(|(v, _)| v),
        "theta": f.theta,
    });
    let serde_json::Value::Object(header) = header else {
        unreachable!("a JSON object")
    };
    (header, bytes, base)
}

/// The job: the live loop, then on release the drag solved as one edit (and its
/// baseline) and its exact surface kept for [`ended`] to send once the entry is in
/// the history.
fn run_job(
    doc: &dyn Document,
    ctx: &JobContext,
    channel: &LiveChannel,
    task: LiveTask,
    sent: &Mutex<Sent>,
) -> Result<Option<Finished>, AppError> {
    let mut send = |f: Frame| {
        let event = lock(sent).event(&f, false, None);
        let total = lock(&ctx.status).total;
        ctx.progress(f.iteration, total, f.energy);
        channel.events.send_replace(Some(event));
    };
    let edit = LiveEdit {
        start: &task.start,
        spec: &task.spec,
        drag: task.drag,
        method: Method::Full,
        shown: task.shown.as_ref().map(|p| p.shown.clone()),
    };
    let end = run_live(
        doc.editable(),
        &edit,
        &channel.control,
        &LiveOptions::default(),
        &mut send,
    )?;
    let LiveEnd::Released(at) = end else {
        return Ok(None);
    };
    ctx.phase(Phase::Ours);
    let mut progress = |i: usize, n: usize, e: f64| {
        if i.is_multiple_of(5) {
            ctx.progress(i, n, e);
        }
    };
    let options = SolveOptions {
        method: Method::Full,
        progress: Some(&mut progress),
        cancel: Some(&ctx.cancel),
    };
    let Some(released) = crate::live::release(doc.editable(), &edit, at, options, &mut send)?
    else {
        return Ok(None);
    };
    let frame = released.frame;
    let baseline = if task.with_baseline {
        ctx.solve(doc, &task.start, &released.spec, Method::Baseline)?
    } else {
        None
    };
    lock(sent).last = Some(frame);
    Ok(Some(Finished::Edit(Box::new(Entry {
        start: task.start,
        spec: released.spec,
        ours: released.result.into(),
        baseline,
    }))))
}

/// The surfaces a live job has streamed (the last mesh frame among them, which
/// the offsets frames after it move: at first the page's own mesh, version 0), and
/// its exact surface after release.
#[derive(Default)]
struct Sent {
    version: u64,
    mesh: Option<Arc<LiveEvent>>,
    /// The last mesh frame's vertices and normals, which the offsets after it move.
    base: Option<FrameBase>,
    last: Option<Frame>,
}

impl Sent {
    /// What a drag from `page`, the mesh the page has, has sent: that mesh, as the
    /// mesh event of version 0 (sent first to a stream whose page lacks it).
    fn from_page(page: Option<&crate::session::PageMesh>) -> Sent {
        let Some(page) = page else {
            return Sent::default();
        };
        let m = &page.shown.mesh;
        let header = serde_json::json!({
            "version": 0,
            "final": false,
            "kind": crate::live::FrameKind::Exact,
            "format": "mesh",
            "vertices": m.vertices.len(),
            "faces": m.faces.len(),
            "resolution": crate::surface::DEFAULT_RESOLUTION,
            "theta": page.shown.theta,
        });
        let serde_json::Value::Object(header) = header else {
            unreachable!("a JSON object")
        };
        let event = LiveEvent {
            name: "surface",
            header: Arc::new(header),
            payload: page.bytes.clone(),
            last: false,
            mesh: Some(MeshRef::Is(0)),
        };
        Sent {
            version: 0,
            mesh: Some(Arc::new(event)),
            base: Some(FrameBase {
                vertices: m.vertices.clone(),
                normals: m.normals.clone().unwrap_or_default(),
            }),
            last: None,
        }
    }

    /// The next surface event, numbered and tied to the mesh it is drawn on; a
    /// mesh frame the page keeps once the drag is over (the final one) names the
    /// token the page names it by afterwards (`page_mesh`).
    fn event(&mut self, f: &Frame, last: bool, token: Option<u64>) -> Arc<LiveEvent> {
        self.version += 1;
        let moves = match f.picture {
            Picture::Positions(_) => self.mesh.clone(),
            _ => None,
        };
        let against = moves
            .as_ref()
            .and_then(|m| m.mesh_version())
            .zip(self.base.as_ref());
        let (mut header, payload, base) = surface_event(self.version, f, last, against);
        if let Some(token) = token {
            header.insert("page_mesh".into(), token.into());
        }
        let event = Arc::new(LiveEvent {
            name: "surface",
            header: Arc::new(header),
            payload: Arc::new(payload),
            last,
            mesh: match (&f.picture, moves) {
                (Picture::Mesh(_), _) => Some(MeshRef::Is(self.version)),
                (_, Some(m)) => Some(MeshRef::Moves(m)),
                _ => None,
            },
        });
        if let Picture::Mesh(_) = f.picture {
            self.mesh = Some(event.clone());
            self.base = base;
        }
        event
    }
}

/// The stream's last event: the exact surface of the edit (once it is in the
/// history; `show` makes it the page's mesh under a token), or how the job ended.
fn ended(
    channel: &LiveChannel,
    status: &JobStatus,
    sent: &mut Sent,
    show: impl FnOnce(u64, Vec<f64>, idrag_mesh::Mesh, Arc<Vec<u8>>),
) {
    let event = match (status.state, sent.last.take()) {
        (JobState::Done, Some(frame)) => match &frame.picture {
            Picture::Mesh(m) => {
                let token = crate::session::new_token();
                let event = sent.event(&frame, true, Some(token));
                // The page's mesh is what it decodes from the frame's bytes.
                if let Some(base) = sent.base.clone() {
                    let mesh = base.mesh(m.faces.clone());
                    show(token, frame.theta.clone(), mesh, event.payload.clone());
                }
                event
            }
            _ => sent.event(&frame, true, None),
        },
        (state, _) => {
            let data = serde_json::json!({"state": state, "error": status.error});
            let serde_json::Value::Object(header) = data else {
                unreachable!("a JSON object")
            };
            Arc::new(LiveEvent {
                name: "end",
                header: Arc::new(header),
                payload: Arc::default(),
                last: true,
                mesh: None,
            })
        }
    };
    channel.events.send_replace(Some(event));
}
