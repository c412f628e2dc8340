//! Live dragging: while the mouse moves, the drag's target is retargeted on one
//! steerable [`Solver`] that goes on from the last θ, a few iterations per update,
//! and each new θ is sent back as a surface (3D: the adaptive mesh in
//! [`crate::surface`]'s binary; 2D: the field image as PNG) at a resolution that
//! keeps one update (solve and mesh) within [`LiveOptions::budget`]. Targets that
//! arrive while an update runs replace each other: only the latest is solved for.
//!
//! On release the drag is solved once more from where it started, as one edit with
//! the released target (the same [`crate::Document::solve`] `idrag edit` runs), so
//! the history entry replays exactly from its exported edit file; the live θ is a
//! preview on the way there.
//!
//! [`run_live`] is the loop without HTTP: the studio's live job runs it with the
//! page's targets, `idrag bench live` with a scripted mouse path.

use crate::document::Document;
use idrag_app::AppError;
use idrag_drag::{DragError, EditSpec, Method, Solver};
use serde::Serialize;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// What the page (or a script) tells a live drag, latest value wins.
#[derive(Default)]
pub struct LiveControl {
    state: Mutex<Control>,
    wake: Condvar,
}

#[derive(Default)]
struct Control {
    target: Option<Vec<f64>>,
    release: Option<Vec<f64>>,
    cancel: bool,
}

impl LiveControl {
    fn update(&self, f: impl FnOnce(&mut Control)) {
        let mut c = self.state.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut c);
        self.wake.notify_all();
    }
    /// The drag's newest target (replaces one not yet solved for).
    pub fn retarget(&self, target: Vec<f64>) {
        self.update(|c| c.target = Some(target));
    }
    /// The mouse is up at `target`: the live loop ends and the drag is solved as one edit.
    pub fn release(&self, target: Vec<f64>) {
        self.update(|c| c.release = Some(target));
    }
    pub fn cancel(&self) {
        self.update(|c| c.cancel = true);
    }
    /// Waits up to `timeout` for news.
    fn wait(&self, timeout: Duration) {
        let c = self.state.lock().unwrap_or_else(|e| e.into_inner());
        if c.target.is_none() && c.release.is_none() && !c.cancel {
            let _ = self.wake.wait_timeout(c, timeout);
        }
    }
    fn take(&self) -> (Option<Vec<f64>>, Option<Vec<f64>>, bool) {
        let mut c = self.state.lock().unwrap_or_else(|e| e.into_inner());
        (c.target.take(), c.release.clone(), c.cancel)
    }
}

/// A live drag as the server holds it: the control the page's requests write, and
/// the newest event for the page's stream (a watch: a slow page skips surfaces, it
/// never queues them).
pub struct LiveChannel {
    pub control: LiveControl,
    pub events: tokio::sync::watch::Sender<Option<LiveEvent>>,
}

/// One server-sent event: its name (`surface`, `end`) and JSON data.
#[derive(Clone, Debug)]
pub struct LiveEvent {
    pub name: &'static str,
    pub data: Arc<String>,
}

/// How a live drag spends its time.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// One update (solve, mesh) should take at most this.
    pub budget: Duration,
    /// Solver iterations per update stop after this (or when the solver is done).
    pub solve_budget: Duration,
    /// The coarse surfaces' mesh resolution: where it starts, and its range.
    pub resolution: usize,
    pub resolutions: (usize, usize),
    /// 2D: the field image's size while moving.
    pub image_size: u32,
    /// A drag that hears nothing (no target, no release) for this long is cancelled,
    /// so that a closed page does not hold a solver slot.
    pub idle: Duration,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions {
            budget: Duration::from_millis(100),
            solve_budget: Duration::from_millis(20),
            resolution: 32,
            resolutions: (16, 96),
            image_size: 256,
            idle: Duration::from_secs(60),
        }
    }
}

/// One surface of a live drag.
#[derive(Clone, Debug)]
pub struct Frame {
    pub theta: Vec<f64>,
    /// Iterations so far and the energy at the last one.
    pub iteration: usize,
    pub energy: f64,
    /// Mesh resolution (3D) or image size (2D).
    pub resolution: usize,
    /// 3D: [`crate::surface::encode`]'s binary; 2D: a PNG.
    pub surface: Vec<u8>,
    pub solve_ms: f64,
    pub surface_ms: f64,
}

/// A field with a slope bound given to the adaptive mesher as if proven: the live
/// previews of a decoder, whose bound is measured once at the drag's start (a small
/// latent move changes the slope little), so that a coarse preview refines only near
/// the surface instead of sampling the whole probe lattice every update.
struct Bounded<'a> {
    sdf: &'a dyn idrag_render::Sdf,
    bound: f32,
}

impl idrag_render::Sdf for Bounded<'_> {
    fn dim(&self) -> u8 {
        self.sdf.dim()
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        self.sdf.eval_batch(points, out)
    }
    fn gradient_batch(&self, points: &[[f32; 3]], values: &mut [f32], gradients: &mut [[f32; 3]]) {
        self.sdf.gradient_batch(points, values, gradients)
    }
    fn lipschitz(&self, _extent: f32) -> idrag_render::Lipschitz {
        idrag_render::Lipschitz::Proven(self.bound)
    }
}

/// Twice the steepest slope along the edges of a 16³ lattice over the domain, or
/// the field's own proven bound.
fn slope_bound(sdf: &dyn idrag_render::Sdf) -> f32 {
    if let idrag_render::Lipschitz::Proven(l) = sdf.lipschitz(1.0) {
        return l;
    }
    let n = 16usize;
    let h = 2.0 / n as f32;
    let at = |i: usize| -1.0 + h * i as f32;
    let pts: Vec<[f32; 3]> = (0..(n + 1).pow(3))
        .map(|k| {
            [
                at(k % (n + 1)),
                at(k / (n + 1) % (n + 1)),
                at(k / (n + 1).pow(2)),
            ]
        })
        .collect();
    let mut v = vec![0.0; pts.len()];
    sdf.eval_batch(&pts, &mut v);
    let mut slope = 0.0f32;
    for k in 0..pts.len() {
        let c = [k % (n + 1), k / (n + 1) % (n + 1), k / (n + 1).pow(2)];
        for (axis, stride) in [1, n + 1, (n + 1) * (n + 1)].into_iter().enumerate() {
            if c[axis] < n {
                slope = slope.max((v[k + stride] - v[k]).abs() / h);
            }
        }
    }
    2.0 * slope.max(1.0)
}

/// The surface at θ: 3D the mesh at `resolution` with the field's normals (with
/// `bound`, meshed adaptively under it), 2D the field image of that size.
pub fn surface_at(
    doc: &dyn Document,
    theta: &[f64],
    resolution: usize,
) -> idrag_app::Result<Vec<u8>> {
    preview_at(doc, theta, resolution, None)
}

fn preview_at(
    doc: &dyn Document,
    theta: &[f64],
    resolution: usize,
    bound: Option<f32>,
) -> idrag_app::Result<Vec<u8>> {
    let sdf = doc.sdf_at(theta);
    if doc.dim() == 3 {
        let mesh = match bound {
            Some(bound) => {
                let bounded = Bounded {
                    sdf: sdf.as_ref(),
                    bound,
                };
                idrag_mesh::mesh_surface(&bounded, resolution)
            }
            None => idrag_mesh::mesh_surface(sdf.as_ref(), resolution),
        }?;
        Ok(crate::surface::encode(sdf.as_ref(), &mesh))
    } else {
        let size = resolution as u32;
        let cam = idrag_render::Camera::default();
        crate::surface::png(&idrag_render::picture(sdf.as_ref(), &cam, size, size))
    }
}

/// How a live drag ended.
#[derive(Debug, PartialEq)]
pub enum LiveEnd {
    /// Released at this target.
    Released(Vec<f64>),
    Cancelled,
}

/// What a live drag edits: an edit from θ = `start` whose constraint `drag` the
/// mouse moves, by `method`.
pub struct LiveEdit<'a> {
    pub start: &'a [f64],
    pub spec: &'a EditSpec,
    pub drag: usize,
    pub method: Method,
}

/// Runs a live drag until the control releases or cancels it; `send` gets every new
/// surface.
pub fn run_live(
    doc: &dyn Document,
    edit: &LiveEdit<'_>,
    control: &LiveControl,
    options: &LiveOptions,
    send: &mut dyn FnMut(Frame),
) -> idrag_app::Result<LiveEnd> {
    let drag = edit.drag;
    let mut end = LiveEnd::Cancelled;
    let mut resolution = if doc.dim() == 3 {
        options.resolution
    } else {
        options.image_size as usize
    };
    let bound = (doc.dim() == 3).then(|| slope_bound(doc.sdf_at(edit.start).as_ref()));
    let drive = &mut |solver: &mut Solver<'_>| -> Result<(), DragError> {
        let mut shown: Option<Vec<f64>> = None;
        let mut heard = Instant::now();
        loop {
            let (target, release, cancel) = control.take();
            if cancel || heard.elapsed() > options.idle {
                return Ok(());
            }
            if target.is_some() {
                heard = Instant::now();
            }
            if let Some(t) = release {
                end = LiveEnd::Released(t);
                return Ok(());
            }
            if let Some(t) = target {
                let mut targets: Vec<Vec<f64>> = solver
                    .constraints()
                    .iter()
                    .map(|c| c.target.clone())
                    .collect();
                targets[drag] = t;
                solver.retarget(&targets)?;
            }
            let began = Instant::now();
            let status = loop {
                let s = solver.step()?;
                if s.done || began.elapsed() >= options.solve_budget {
                    break s;
                }
            };
            let solve_ms = began.elapsed().as_secs_f64() * 1e3;
            if shown.as_deref() == Some(solver.theta()) {
                control.wait(Duration::from_millis(50));
                continue;
            }
            let theta = solver.theta().to_vec();
            let t = Instant::now();
            let Ok(surface) = preview_at(doc, &theta, resolution, bound) else {
                // A θ whose surface cannot be meshed (it left the domain) is not shown.
                shown = Some(theta);
                continue;
            };
            let surface_ms = t.elapsed().as_secs_f64() * 1e3;
            let used = resolution;
            if doc.dim() == 3 {
                // Keep solve + mesh within the budget: the mesh's cost grows with the
                // square of its resolution (it follows the surface).
                let spent = solve_ms + surface_ms;
                // Half the budget: the page still has to decode and draw, and the
                // next target is waiting.
                let want = options.budget.as_secs_f64() * 1e3 * 0.45;
                let scale = (want / spent.max(1e-3)).sqrt().clamp(0.7, 1.25);
                resolution = ((resolution as f64 * scale).round() as usize)
                    .clamp(options.resolutions.0, options.resolutions.1);
            }
            send(Frame {
                theta: theta.clone(),
                iteration: status.iteration,
                energy: status.energy,
                resolution: used,
                surface,
                solve_ms,
                surface_ms,
            });
            shown = Some(theta);
        }
    };
    doc.live(edit.start, edit.spec, edit.method, drive)?;
    Ok(end)
}

/// What `idrag bench live` measures: a scripted drag of `length` along `direction`
/// from the first surface crossing of the ray `(origin, toward)`, the mouse moving
/// every `interval` for `moves` moves, then released.
#[derive(Clone, Debug)]
pub struct LiveBenchOptions {
    pub origin: [f64; 3],
    pub toward: [f64; 3],
    pub direction: [f64; 3],
    pub length: f64,
    pub moves: usize,
    pub interval: Duration,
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
        }
    }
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
    pub median_update_ms: f64,
    pub max_update_ms: f64,
    pub median_resolution: f64,
    pub release_to_surface_ms: f64,
    pub final_iterations: usize,
    pub final_residual: f64,
}

/// Runs the scripted drag on `doc` (the studio's live loop, on this thread's
/// neighbour) and returns its figures: surfaces per second while the mouse moves,
/// update times, and the release-to-surface time (the drag solved as one edit and
/// its full surface, as the studio does on release).
pub fn live_bench(doc: &dyn Document, o: &LiveBenchOptions) -> idrag_app::Result<LiveBench> {
    let dim = doc.dim();
    let theta = doc.theta0();
    let sdf = doc.sdf_at(&theta);
    let source: Vec<f64> = {
        let hit = idrag_render::first_entry(sdf.as_ref(), o.origin, o.toward, 0.0, 2.0, 1000)
            .ok_or_else(|| AppError::Invalid("the ray misses the surface".into()))?;
        let t = hit.interpolated();
        (0..dim).map(|k| o.origin[k] + t * o.toward[k]).collect()
    };
    drop(sdf);
    let target_at = |s: f64| -> Vec<f64> {
        (0..dim)
            .map(|k| source[k] + s * o.length * o.direction[k])
            .collect()
    };
    let point = |p: &[f64]| {
        format!(
            "[{}]",
            p.iter()
                .map(|v| format!("{v:.6}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let spec = EditSpec::from_json(&format!(
        r#"{{"constraints": [{{"kind": "drag", "source": {}, "target": {}, "terms": {{"orientation": 0.01, "curvature": 0.01}}}}]}}"#,
        point(&source),
        point(&source)
    ))?;
    let control = LiveControl::default();
    let options = LiveOptions::default();
    let mut frames: Vec<(Instant, Frame)> = Vec::new();
    let began = Instant::now();
    let mut moved_until = began;
    let end = std::thread::scope(|scope| {
        let feeder = scope.spawn(|| {
            for i in 1..=o.moves {
                std::thread::sleep(o.interval);
                control.retarget(target_at(i as f64 / o.moves as f64));
            }
            let at = Instant::now();
            control.release(target_at(1.0));
            at
        });
        let edit = LiveEdit {
            start: &theta,
            spec: &spec,
            drag: 0,
            method: Method::Full,
        };
        let end = run_live(doc, &edit, &control, &options, &mut |f| {
            frames.push((Instant::now(), f))
        });
        moved_until = feeder.join().expect("the feeder thread");
        end
    })?;
    let LiveEnd::Released(target) = end else {
        return Err(AppError::Invalid("the drag was not released".into()));
    };
    let released = Instant::now();
    let mut final_spec = spec.clone();
    if let idrag_drag::ConstraintSpec::Drag { target: t, .. } = &mut final_spec.constraints[0] {
        *t = target;
    }
    let result = doc.solve(&theta, &final_spec, idrag_drag::SolveOptions::default())?;
    let full = if dim == 3 {
        crate::surface::DEFAULT_RESOLUTION
    } else {
        512
    };
    surface_at(doc, &result.theta, full)?;
    let release_ms = released.elapsed().as_secs_f64() * 1e3;
    let moving = moved_until.duration_since(began).as_secs_f64();
    let during = frames.iter().filter(|(t, _)| *t <= moved_until).count();
    let mut update: Vec<f64> = frames
        .iter()
        .map(|(_, f)| f.solve_ms + f.surface_ms)
        .collect();
    update.sort_by(f64::total_cmp);
    let median = |v: &[f64]| v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
    let mut res: Vec<f64> = frames.iter().map(|(_, f)| f.resolution as f64).collect();
    res.sort_by(f64::total_cmp);
    Ok(LiveBench {
        model: doc.describe(),
        source,
        drag_length: o.length,
        moves: o.moves,
        moving_seconds: moving,
        surfaces_while_moving: during,
        surfaces_per_second: during as f64 / moving,
        median_update_ms: median(&update),
        max_update_ms: update.last().copied().unwrap_or(f64::NAN),
        median_resolution: median(&res),
        release_to_surface_ms: release_ms,
        final_iterations: result.report.iterations,
        final_residual: result.report.constraints[0].residual,
    })
}
