//! The live drag's HTTP side (README "Studio"): `POST live` starts a drag at its
//! source, `POST live/target` moves it, `POST live/release` ends it, and
//! `GET live/stream` sends the surfaces as server-sent events (`surface`: JSON with
//! the base64 mesh or PNG; `end`: how the job ended). The loop itself is
//! [`crate::live::run_live`].

use crate::api::Studio;
use crate::document::Document;
use crate::error::{ApiError, ApiResult, lock};
use crate::jobs::{Job, JobKind, JobState, JobStatus, checked_spec};
use crate::live::{
    Frame, LiveChannel, LiveEdit, LiveEnd, LiveEvent, LiveOptions, run_live, surface_at,
};
use crate::session::{Entry, Outcome, Session};
use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use base64::Engine;
use idrag_app::AppError;
use idrag_drag::{ConstraintSpec, EditSpec, Method, SolveOptions};
use serde::Deserialize;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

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

/// The full surface sent on release: the page's mesh resolution (3D) or image size (2D).
fn full_resolution(dim: usize) -> usize {
    if dim == 3 {
        crate::surface::DEFAULT_RESOLUTION
    } else {
        512
    }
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
    let slot = st.jobs().slot()?;
    let status = Arc::new(Mutex::new(JobStatus {
        phase: "live",
        ..st.jobs()
            .status(JobKind::Live, spec.solver.iterations() * spec.solver.steps)
    }));
    let cancel = Arc::new(AtomicBool::new(false));
    let channel = Arc::new(LiveChannel {
        control: Default::default(),
        events: tokio::sync::watch::channel(None).0,
    });
    s.job = Some(Job {
        status: status.clone(),
        cancel: cancel.clone(),
        live: Some(channel.clone()),
    });
    let first = lock(&status).clone();
    let (doc, session) = (st.doc().clone(), session.clone());
    let task = LiveTask {
        start,
        spec,
        drag: r.drag,
        with_baseline: r.with_baseline,
    };
    std::thread::spawn(move || {
        let _slot = slot;
        run_job(doc.as_ref(), &session, &status, &channel, task)
    });
    Ok((StatusCode::ACCEPTED, Json(first)))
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
    if t.len() != st.doc().dim() || !t.iter().all(|v| v.is_finite()) {
        return Err(ApiError::bad(format!(
            "target must be {} finite numbers",
            st.doc().dim()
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

pub(crate) async fn stream(
    State(st): State<Studio>,
    Path(id): Path<String>,
) -> ApiResult<Sse<impl futures_util::Stream<Item = Result<Event, std::convert::Infallible>>>> {
    let session = st.session(&id)?;
    let rx = {
        let s = lock(&session);
        s.job
            .as_ref()
            .and_then(|j| j.live.as_ref())
            .map(|c| c.events.subscribe())
            .ok_or_else(|| ApiError::conflict("no live drag in this session (POST live)"))?
    };
    // The newest event first (one sent before the page listened), then each change;
    // the stream ends with the job.
    let events = futures_util::stream::unfold((rx, true), |(mut rx, first)| async move {
        if !first && rx.changed().await.is_err() {
            return None;
        }
        let ev = rx.borrow_and_update().clone();
        Some((ev, (rx, false)))
    });
    use futures_util::StreamExt;
    let events = events.filter_map(|e| async move {
        e.map(|e| Ok(Event::default().event(e.name).data(e.data.as_str())))
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

struct LiveTask {
    start: Vec<f64>,
    spec: EditSpec,
    drag: usize,
    with_baseline: bool,
}

/// The surface event the page draws.
fn surface_event(dim: usize, version: u64, f: &Frame, last: bool) -> LiveEvent {
    let data = serde_json::json!({
        "version": version,
        "final": last,
        "iteration": f.iteration,
        "energy": f.energy,
        "resolution": f.resolution,
        "solve_ms": f.solve_ms,
        "surface_ms": f.surface_ms,
        "format": if dim == 3 { "mesh" } else { "png" },
        "theta": f.theta,
        "data": base64::engine::general_purpose::STANDARD.encode(&f.surface),
    });
    LiveEvent {
        name: "surface",
        data: Arc::new(data.to_string()),
    }
}

/// The job: the live loop, then on release the drag solved as one edit (and its
/// baseline), its full surface sent, and one history entry.
fn run_job(
    doc: &dyn Document,
    session: &Mutex<Session>,
    status: &Mutex<JobStatus>,
    channel: &LiveChannel,
    task: LiveTask,
) {
    let dim = doc.dim();
    let mut version = 0u64;
    let mut send = |f: Frame| {
        version += 1;
        {
            let mut st = lock(status);
            st.iteration = f.iteration;
            st.energy = Some(f.energy);
        }
        channel
            .events
            .send_replace(Some(surface_event(dim, version, &f, false)));
    };
    let finished = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let edit = LiveEdit {
            start: &task.start,
            spec: &task.spec,
            drag: task.drag,
            method: Method::Full,
        };
        let end = run_live(
            doc,
            &edit,
            &channel.control,
            &LiveOptions::default(),
            &mut send,
        )?;
        let LiveEnd::Released(target) = end else {
            return Ok(None);
        };
        let mut spec = task.spec.clone();
        if let ConstraintSpec::Drag { target: t, .. } = &mut spec.constraints[task.drag] {
            *t = target;
        }
        let solve = |method: Method, phase: &'static str| -> Result<Outcome, AppError> {
            lock(status).phase = phase;
            let options = SolveOptions {
                method,
                ..Default::default()
            };
            Ok(doc.solve(&task.start, &spec, options)?.into())
        };
        let released = Instant::now();
        let ours = solve(Method::Full, "ours")?;
        let solve_ms = released.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let surface = surface_at(doc, &ours.theta, full_resolution(dim))?;
        let frame = Frame {
            theta: ours.theta.clone(),
            iteration: ours.report.iterations,
            energy: ours.report.energy_after,
            resolution: full_resolution(dim),
            surface,
            solve_ms,
            surface_ms: t.elapsed().as_secs_f64() * 1e3,
        };
        let baseline = if task.with_baseline {
            Some(solve(Method::Baseline, "baseline")?)
        } else {
            None
        };
        Ok::<_, AppError>(Some((spec, ours, baseline, frame)))
    }))
    .unwrap_or_else(|_| Err(AppError::Internal("the live drag".into())));
    let mut s = lock(session);
    let mut st = lock(status);
    let end = match finished {
        Err(e) => {
            st.state = JobState::Failed;
            st.error = Some(e.to_string());
            serde_json::json!({"state": "failed", "error": e.to_string()})
        }
        Ok(None) => {
            st.state = JobState::Cancelled;
            serde_json::json!({"state": "cancelled"})
        }
        Ok(Some((spec, ours, baseline, frame))) => {
            s.push(Entry {
                start: task.start,
                spec,
                ours,
                baseline,
            });
            st.state = JobState::Done;
            // The final surface ends the stream, sent once the entry is in the history.
            channel
                .events
                .send_replace(Some(surface_event(dim, version + 1, &frame, true)));
            return;
        }
    };
    channel.events.send_replace(Some(LiveEvent {
        name: "end",
        data: Arc::new(end.to_string()),
    }));
}
