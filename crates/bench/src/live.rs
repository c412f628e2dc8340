//! `idrag bench live`: the studio's live drag driven by a scripted mouse, without
//! HTTP ([`live_bench`], what it shows measured against exact remeshes) and through
//! the studio's HTTP API ([`live_bench_http`], the stream the page reads), as
//! `docs/studio.md` describes.

use idrag_app::AppError;
use idrag_app::live::{Frame, FrameKind, LiveControl, LiveEdit, LiveEnd, LiveOptions, Picture};
use idrag_app::metrics::median;
use idrag_drag::{EditSpec, Method, SolveOptions};
use idrag_mesh::Mesh;
use idrag_studio::Document;
use serde::Serialize;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A scripted drag of `length` along `direction` from the first surface crossing of
/// the ray `(origin, toward)`, the mouse moving every `interval` for `moves` moves,
/// then released; `checked` frames (spread over the drag) are compared with an
/// exact remesh at their θ.
#[derive(Clone, Debug)]
pub struct LiveBenchOptions {
    pub origin: [f64; 3],
    pub toward: [f64; 3],
    pub direction: [f64; 3],
    pub length: f64,
    pub moves: usize,
    pub interval: Duration,
    pub checked: usize,
}

impl Default for LiveBenchOptions {
    fn default() -> Self {
        LiveBenchOptions {
            origin: [0.0, 1.0, 0.0],
            toward: [0.0, -1.0, 0.0],
            direction: [0.0, 1.0, 0.0],
            length: 0.14,
            moves: 60,
            interval: Duration::from_millis(16),
            checked: 6,
        }
    }
}

impl LiveBenchOptions {
    /// Where the mouse is at `s` of the way (0 to 1) from `source`.
    fn target(&self, source: &[f64], s: f64) -> Vec<f64> {
        source
            .iter()
            .zip(self.direction)
            .map(|(p, d)| p + s * self.length * d)
            .collect()
    }
}

/// The bench's edit: one drag with its target at its source, orientation and
/// curvature kept with the paper's weight.
fn drag_spec(source: &[f64]) -> String {
    let point = serde_json::to_string(source).unwrap_or_default();
    format!(
        r#"{{"constraints": [{{"kind": "drag", "source": {point}, "target": {point}, "terms": {{"orientation": 0.01, "curvature": 0.01}}}}]}}"#
    )
}

/// One frame as the bench saw it.
#[derive(Clone, Debug, Serialize)]
pub struct FrameFigures {
    /// Milliseconds since the first mouse move.
    pub at_ms: f64,
    pub kind: FrameKind,
    pub faces: usize,
    /// Median `|f|` over the frame's evaluated vertices.
    pub error: Option<f64>,
    /// Chamfer (L1) to the exact mesh at the frame's θ, for the checked frames.
    pub chamfer: Option<f64>,
    pub solve_ms: f64,
    pub surface_ms: f64,
    pub full_mesh: bool,
    /// `|θ − θ₀|` of the frame.
    pub theta_distance: f64,
}

/// The figures of [`live_bench`].
#[derive(Clone, Debug, Serialize)]
pub struct LiveBench {
    pub model: String,
    /// Where the drag starts (the ray's first surface crossing).
    pub source: Vec<f64>,
    pub drag_length: f64,
    pub moves: usize,
    pub moving_seconds: f64,
    pub surfaces_while_moving: usize,
    pub surfaces_per_second: f64,
    pub exact_frames: usize,
    pub advected_frames: usize,
    /// Faces of the previews while moving (3D): the least.
    pub min_faces: usize,
    pub median_error: Option<f64>,
    /// Chamfer of the checked frames to exact remeshes at their θ: the largest.
    pub max_chamfer: Option<f64>,
    /// The exact refreshes behind the previews while the mouse moved (projections
    /// and remeshes): how many, and their median time.
    pub refreshes: usize,
    /// Frames that sent a new mesh whole while the mouse moved (a remesh).
    pub mesh_frames: usize,
    pub median_refresh_ms: Option<f64>,
    /// The first surface after the first mouse move.
    pub first_surface_ms: Option<f64>,
    /// Linearising the mesh shown before the drag (the studio does it behind the
    /// page's mesh request).
    pub linearise_ms: f64,
    pub median_update_ms: f64,
    /// Release to the first exact surface of the edit: the solve from the start,
    /// then the mesh traced from the last one shown (a decoder's parts check comes
    /// after it).
    pub release_to_exact_ms: f64,
    /// Release to the released surface (a decoder's: after its parts check).
    pub release_to_surface_ms: f64,
    pub release_solve_ms: f64,
    pub final_iterations: usize,
    pub final_residual: f64,
    pub frames: Vec<FrameFigures>,
}

/// Runs the scripted drag on `doc` (the studio's live loop, the mouse on a thread
/// beside it) and measures it: surfaces per second while the mouse moves, each
/// frame's kind, faces and error, the Chamfer of a sample of frames to exact
/// remeshes at their θ, and release to the exact surface (the drag solved as one
/// edit from its start, as the studio does on release). As the page does, the drag
/// starts from the exact mesh shown before it (meshed here before the clock starts).
pub fn live_bench(doc: &dyn Document, o: &LiveBenchOptions) -> idrag_app::Result<LiveBench> {
    let dim = doc.dim();
    let theta = doc.theta0();
    let options = LiveOptions::default();
    let sdf = doc.sdf_at(&theta);
    let source: Vec<f64> = {
        let hit = idrag_render::first_entry(sdf.as_ref(), o.origin, o.toward, 0.0, 2.0, 1000)
            .ok_or_else(|| AppError::Invalid("the ray misses the surface".into()))?;
        let t = hit.interpolated();
        (0..dim).map(|k| o.origin[k] + t * o.toward[k]).collect()
    };
    // The page's mesh as it decodes it (the drag moves its vertices along its normals).
    let shown = (dim == 3)
        .then(|| idrag_mesh::mesh_surface(sdf.as_ref(), idrag_app::live::EXACT_RESOLUTION))
        .transpose()?
        .map(|m| {
            idrag_app::live::ShownMesh::new(
                theta.clone(),
                idrag_studio::encode_surface(sdf.as_ref(), &m).1,
            )
        });
    let shown_faces = shown.as_ref().map(|s| s.mesh.faces.clone());
    drop(sdf);
    let t = Instant::now();
    if let Some(s) = &shown {
        s.linearise(doc.editable(), &options);
    }
    let linearise_ms = t.elapsed().as_secs_f64() * 1e3;
    let target_at = |s: f64| o.target(&source, s);
    let spec = EditSpec::from_json(&drag_spec(&source))?;
    let edit = LiveEdit {
        start: &theta,
        spec: &spec,
        drag: 0,
        method: Method::Full,
        shown,
    };
    let control = LiveControl::default();
    let mut frames: Vec<(Instant, Frame)> = Vec::new();
    let began = Instant::now();
    let (end, moved_until) = std::thread::scope(|scope| {
        let feeder = scope.spawn(|| {
            for i in 1..=o.moves {
                std::thread::sleep(o.interval);
                control.retarget(target_at(i as f64 / o.moves as f64));
            }
            let at = Instant::now();
            control.release(target_at(1.0));
            at
        });
        let end = idrag_app::live::run_live(doc.editable(), &edit, &control, &options, &mut |f| {
            frames.push((Instant::now(), f))
        });
        let moved_until = feeder.join();
        (end, moved_until)
    });
    let moved_until =
        moved_until.map_err(|_| AppError::Internal("the bench's mouse thread".into()))?;
    let LiveEnd::Released(at) = end? else {
        return Err(AppError::Invalid("the drag was not released".into()));
    };
    let released_at = Instant::now();
    let mut exact_ms = None;
    let released = idrag_app::live::release(
        doc.editable(),
        &edit,
        at,
        SolveOptions::default(),
        &mut |_| exact_ms = Some(released_at.elapsed().as_secs_f64() * 1e3),
    )?
    .ok_or_else(|| AppError::Internal("the bench's release solve".into()))?;
    let release_ms = released_at.elapsed().as_secs_f64() * 1e3;

    let moving = frames.iter().filter(|(t, _)| *t <= moved_until).count();
    let checks = Checks {
        began,
        theta0: &theta,
        moving,
        checked: o.checked,
        resolution: options.resolution,
    };
    let figures = frame_figures(doc, &frames, shown_faces, &checks)?;
    let seconds = moved_until.duration_since(began).as_secs_f64();
    // Each frame names the time of the refresh it was carried from (0 for the
    // page's mesh, linearised before the drag).
    let mut refreshes: Vec<f64> = frames[..moving]
        .iter()
        .filter_map(|(_, f)| f.refresh_ms)
        .filter(|ms| *ms > 0.0)
        .collect();
    refreshes.dedup();
    let fig = &figures[..moving];
    Ok(LiveBench {
        model: doc.describe(),
        source,
        drag_length: o.length,
        moves: o.moves,
        moving_seconds: seconds,
        surfaces_while_moving: moving,
        surfaces_per_second: moving as f64 / seconds,
        exact_frames: fig.iter().filter(|f| f.kind == FrameKind::Exact).count(),
        advected_frames: fig.iter().filter(|f| f.kind == FrameKind::Advected).count(),
        min_faces: fig.iter().map(|f| f.faces).min().unwrap_or(0),
        median_error: median(fig.iter().filter_map(|f| f.error)),
        max_chamfer: fig.iter().filter_map(|f| f.chamfer).reduce(f64::max),
        refreshes: refreshes.len(),
        mesh_frames: fig.iter().filter(|f| f.full_mesh).count(),
        median_refresh_ms: median(refreshes),
        first_surface_ms: figures.first().map(|f| f.at_ms),
        linearise_ms,
        median_update_ms: median(fig.iter().map(|f| f.solve_ms + f.surface_ms)).unwrap_or(f64::NAN),
        release_to_exact_ms: exact_ms.unwrap_or(release_ms),
        release_to_surface_ms: release_ms,
        release_solve_ms: released.solve_ms,
        final_iterations: released.result.report.iterations,
        final_residual: released.result.report.constraints[0].residual,
        frames: figures,
    })
}

/// What [`frame_figures`] measures frames against: when the drag began, its θ₀,
/// how many frames came while the mouse moved, how many of those to check and the
/// resolution of the exact remeshes they are checked against.
struct Checks<'a> {
    began: Instant,
    theta0: &'a [f64],
    moving: usize,
    checked: usize,
    resolution: usize,
}

/// Each frame's figures; `checked` of the frames while moving (spread over them)
/// with the Chamfer of their mesh (the last full mesh's faces, from `faces` on,
/// with the frame's positions) to an exact remesh at their θ.
fn frame_figures(
    doc: &dyn Document,
    frames: &[(Instant, Frame)],
    mut faces: Option<Vec<[u32; 3]>>,
    c: &Checks<'_>,
) -> idrag_app::Result<Vec<FrameFigures>> {
    let step = (c.moving / c.checked.max(1)).max(1);
    let mut figures = Vec::new();
    for (k, (t, f)) in frames.iter().enumerate() {
        let mesh = match &f.picture {
            Picture::Mesh(m) => {
                faces = Some(m.faces.clone());
                Some(m.clone())
            }
            Picture::Positions(p) => faces.clone().map(|faces| Mesh {
                vertices: p.clone(),
                faces,
                normals: None,
            }),
            Picture::Png(_) => None,
        };
        let checked = k < c.moving && k % step == step / 2;
        let chamfer = match (checked, mesh) {
            (true, Some(mesh)) if !mesh.faces.is_empty() => {
                let exact = idrag_mesh::mesh_surface(doc.sdf_at(&f.theta).as_ref(), c.resolution)?;
                Some(idrag_mesh::chamfer(&mesh, &exact, idrag_mesh::Sampling::DEFAULT).chamfer_l1)
            }
            _ => None,
        };
        figures.push(FrameFigures {
            at_ms: t.duration_since(c.began).as_secs_f64() * 1e3,
            kind: f.kind,
            faces: f.faces,
            error: f.error,
            chamfer,
            solve_ms: f.solve_ms,
            surface_ms: f.surface_ms,
            full_mesh: matches!(f.picture, Picture::Mesh(_)),
            theta_distance: f
                .theta
                .iter()
                .zip(c.theta0)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt(),
        });
    }
    Ok(figures)
}

/// The same scripted drag through the studio's HTTP API (its router in process,
/// no sockets): what the page gets.
#[derive(Clone, Debug, Serialize)]
pub struct HttpFigures {
    /// `surface` events the stream delivered while the mouse moved, per second.
    pub surfaces_per_second: f64,
    /// The mean size of a message of the binary stream (`live/frames`: the JSON
    /// header and the surface).
    pub mean_event_kb: f64,
    /// The binary stream's bytes while the mouse moved, per second.
    pub kb_per_second: f64,
    /// An offsets frame's bytes per vertex (header and JSON excluded; median).
    pub offsets_bytes_per_vertex: Option<f64>,
    /// Release to the stream's first exact surface after it.
    pub release_to_exact_ms: f64,
    /// Release to the stream's final surface.
    pub release_to_surface_ms: f64,
}

/// Runs `o`'s drag from `source` on a studio serving `doc`: the page's mesh first
/// (`GET mesh`, and its linearisation behind it, which the stream then need not
/// send), then `POST live`, a `POST
/// live/target` every `o.interval` and `POST live/release`, reading `GET
/// live/frames` (the binary stream the page reads) all along.
pub fn live_bench_http(
    doc: Arc<dyn Document>,
    o: &LiveBenchOptions,
    source: &[f64],
) -> idrag_app::Result<HttpFigures> {
    use axum::body::Body;
    use axum::http::{Method as Http, Request};
    use tower::ServiceExt;
    let fail = |what: &str, e: &dyn std::fmt::Display| AppError::Internal(format!("{what}: {e}"));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| fail("the bench's runtime", &e))?;
    let st = idrag_studio::Studio::new(doc.clone());
    let dim = doc.dim();
    let at = |s: f64| o.target(source, s);
    runtime.block_on(async {
        let call = |method: Http, uri: String, body: Option<String>| {
            let router = st.router();
            async move {
                let req = Request::builder()
                    .method(method)
                    .uri(uri)
                    .header("content-type", "application/json")
                    .body(body.map_or(Body::empty(), Body::from))
                    .map_err(|e| fail("a request", &e))?;
                router.oneshot(req).await.map_err(|e| fail("a request", &e))
            }
        };
        let body = |r: axum::response::Response| async move {
            axum::body::to_bytes(r.into_body(), 1 << 28)
                .await
                .map_err(|e| fail("a response", &e))
        };
        let r = call(Http::POST, "/api/sessions".into(), None).await?;
        let v: serde_json::Value =
            serde_json::from_slice(&body(r).await?).map_err(|e| fail("a session", &e))?;
        let id = v["session"].as_str().unwrap_or_default().to_string();
        let url = |p: &str| format!("/api/sessions/{id}/{p}");
        // The page's mesh, and the token its live stream names it by.
        let mut have = String::new();
        if dim == 3 {
            let r = call(Http::GET, url("mesh"), None).await?;
            if let Some(token) = r.headers().get(idrag_studio::MESH_TOKEN) {
                have = format!("?mesh={}", token.to_str().unwrap_or_default());
            }
            body(r).await?;
            // The page shows the mesh for a moment before the mouse goes down.
            for _ in 0..400 {
                if st.page_mesh_linearised(&id) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
        let start = format!(r#"{{"spec": {}}}"#, drag_spec(source));
        let r = call(Http::POST, url("live"), Some(start)).await?;
        if !r.status().is_success() {
            let text = String::from_utf8_lossy(&body(r).await?).to_string();
            return Err(AppError::Invalid(format!("POST live: {text}")));
        }
        let stream = call(Http::GET, url(&format!("live/frames{have}")), None).await?;
        let reader = tokio::spawn(read_messages(stream.into_body()));
        let began = Instant::now();
        for i in 1..=o.moves {
            tokio::time::sleep(o.interval).await;
            let t = serde_json::json!({ "target": at(i as f64 / o.moves as f64) });
            call(Http::POST, url("live/target"), Some(t.to_string())).await?;
        }
        let released = Instant::now();
        let t = serde_json::json!({ "target": at(1.0) });
        call(Http::POST, url("live/release"), Some(t.to_string())).await?;
        let events = tokio::time::timeout(Duration::from_secs(120), reader)
            .await
            .map_err(|e| fail("the stream", &e))?
            .map_err(|e| fail("the stream", &e))?;
        let moving: Vec<_> = events.iter().filter(|e| e.arrived <= released).collect();
        let end = events
            .iter()
            .find(|e| e.last)
            .ok_or_else(|| AppError::Invalid("the stream ended without a final surface".into()))?;
        let exact = events
            .iter()
            .find(|e| e.arrived > released && e.exact)
            .unwrap_or(end);
        let seconds = released.duration_since(began).as_secs_f64();
        let bytes: f64 = moving.iter().map(|e| e.bytes as f64).sum();
        let per_vertex: Vec<f64> = moving.iter().filter_map(|e| e.per_vertex).collect();
        let after = |e: &Message| e.arrived.duration_since(released).as_secs_f64() * 1e3;
        Ok(HttpFigures {
            surfaces_per_second: moving.len() as f64 / seconds,
            mean_event_kb: bytes / moving.len().max(1) as f64 / 1024.0,
            kb_per_second: bytes / seconds / 1024.0,
            offsets_bytes_per_vertex: median(per_vertex),
            release_to_exact_ms: after(exact),
            release_to_surface_ms: after(end),
        })
    })
}

/// One message of the binary stream as the bench's reader got it.
struct Message {
    arrived: Instant,
    /// Header and payload, with their two lengths.
    bytes: usize,
    /// The final surface (or the stream's end).
    last: bool,
    /// An offsets frame's payload bytes per vertex.
    per_vertex: Option<f64>,
    exact: bool,
}

/// Reads `GET live/frames` (messages of a `u32` header length, the JSON header, a
/// `u32` payload length and the payload) until its final surface or its end.
async fn read_messages(body: axum::body::Body) -> Vec<Message> {
    use futures_util::StreamExt;
    let mut data = body.into_data_stream();
    let (mut buffer, mut events) = (Vec::<u8>::new(), Vec::new());
    while let Some(Ok(chunk)) = data.next().await {
        buffer.extend_from_slice(&chunk);
        loop {
            let held = buffer.len();
            let Some((header, payload)) = idrag_studio::take_message(&mut buffer) else {
                break;
            };
            let per_vertex = (header["format"] == "offsets")
                .then(|| payload.len() as f64 / header["vertices"].as_f64().unwrap_or(1.0));
            let last = header["final"] == true || header["event"] == "end";
            events.push(Message {
                arrived: Instant::now(),
                bytes: held - buffer.len(),
                last,
                per_vertex,
                exact: header["kind"] == "exact",
            });
            if last {
                return events;
            }
        }
    }
    events
}
