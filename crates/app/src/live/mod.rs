//! Live dragging: while the mouse moves, the drag's target is retargeted on one
//! steerable [`Solver`] that goes on from the last θ, a few iterations per update,
//! and each new θ is shown at once ([`run_live`], one loop for 2D and 3D): a 2D
//! model as its field image, at a size that keeps the update rate; a 3D model as
//! the last exact mesh **carried** to it (`docs/studio.md`, "Live previews"):
//!
//! - every vertex of the last exact mesh keeps `f`, `∇ₓf` and `∂f/∂θ` from the θ it
//!   was made exact at ([`Editable::sensitivities`]), and moves along its line (the
//!   normal it was meshed with, `d`) by the first-order change of `f`,
//!   `−(f + ∂f/∂θ·Δθ)/(∇ₓf·d)` ([`CarriedMesh`], a few multiply-adds per vertex);
//! - each update, a round-robin share of the vertices is evaluated exactly at the
//!   new θ where it was carried to, and re-based there (a chord Newton step,
//!   [`CarriedMesh::correct`]): the median `|f|` of that share is the frame's
//!   measured error;
//! - behind it a worker refreshes the mesh whenever its last refresh is done
//!   (`refresh`, on a thread pool of its own so that updates keep their core): it
//!   **projects** the mesh shown onto the surface at the θ the drag is predicted
//!   to reach when the refresh is done (`LiveOptions::refresh_lead`) along the
//!   vertices' lines and linearises it there, keeping its faces, so the page only
//!   ever gets one number a vertex; every `topology_check` it **remeshes** (traced
//!   from the surface shown, or adaptive under the slope bound measured at the
//!   drag's start), and the new faces replace the page's only when their topology
//!   (parts, Euler characteristic) differs — a part separating or joining, the
//!   surface vanishing — or when the projection left the mesh off the surface
//!   (vertices whose surface turned away from their line, stretched faces whose
//!   middles left it).
//!
//! Frames say what they are ([`FrameKind`]): `exact` when the mesh is the refresh of
//! the θ shown, `advected` when it was carried there. A frame carries the whole mesh
//! when its faces are new and only the vertex positions otherwise.
//!
//! On release the drag is solved once more from where it started, as one edit with
//! the released target (the same [`crate::whole::solve`] `idrag edit` runs), so
//! the history entry replays exactly from its exported edit file; its exact surface
//! is the last frame ([`release`]).
//!
//! [`run_live`] is the loop without HTTP: the studio's live job runs it with the
//! page's targets, `idrag bench live` with a scripted mouse path, and Python's
//! `model.live(spec)` with the script's.

use crate::{AppError, Editable};
use idrag_files::lock;

mod drag;
mod preview;
mod refresh;
pub use drag::{LiveDrag, LiveSurface};
use idrag_drag::{
    ConstraintSpec, DragError, EditResult, EditSpec, Method, SolveOptions, Solver, StopReason,
};
use idrag_mesh::{CarriedMesh, Mesh};
pub use preview::{HEAVY_PAGE_MESH, exact_frame};
use preview::{ImagePreview, MeshPreview, Preview, mesh_frame};
use refresh::Refresher;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The resolution of a live drag's exact surfaces (the one shown before the drag
/// and the release's): the studio page's mesh, `idrag edit`'s after.obj.
pub const EXACT_RESOLUTION: usize = 128;

/// `mesh`'s unit normals from the field's gradient at its vertices; where a
/// gradient vanishes or is not finite, the mesh's own normal stands in (what the
/// studio's page and a live drag's exact frames draw).
pub fn field_normals(sdf: &dyn idrag_render::Sdf, mesh: &Mesh) -> Vec<[f32; 3]> {
    let n = mesh.vertices.len();
    let (mut v, mut g) = (vec![0.0; n], vec![[0.0f32; 3]; n]);
    sdf.gradient_batch(&mesh.vertices, &mut v, &mut g);
    unit_normals(&g, mesh.normals.as_deref())
}

/// Unit normals from gradients; where a gradient vanishes or is not finite, the
/// facets' normal (`fallback`) stands in.
fn unit_normals(gradients: &[[f32; 3]], fallback: Option<&[[f32; 3]]>) -> Vec<[f32; 3]> {
    gradients
        .iter()
        .enumerate()
        .map(|(i, grad)| {
            let len = grad.iter().map(|x| x * x).sum::<f32>().sqrt();
            if len.is_finite() && len > 1e-12 {
                grad.map(|x| x / len)
            } else {
                fallback.map_or([0.0, 0.0, 1.0], |ns| ns[i])
            }
        })
        .collect()
}

/// Checks a drag's new target: `dim` finite numbers.
pub fn check_target(dim: usize, target: &[f64]) -> crate::Result<()> {
    if target.len() != dim || !target.iter().all(|v| v.is_finite()) {
        return Err(AppError::Invalid(format!(
            "target must be {dim} finite numbers, not {target:?}"
        )));
    }
    Ok(())
}

/// Runs `drive` on a steerable solver of `edit` from its start.
fn steer_solver(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    drive: &mut dyn FnMut(&mut Solver<'_>) -> Result<(), DragError>,
) -> Result<(), DragError> {
    crate::with_field!(&doc.at(edit.start), f => drive(&mut Solver::from_spec(f, edit.spec, edit.method)?))
}

/// What the page (or a script) tells a live drag, latest value wins.
#[derive(Default)]
pub struct LiveControl {
    state: Mutex<Control>,
    wake: Condvar,
    /// Set by [`cancel`](Self::cancel) (and by the job's `DELETE`): the loop, the
    /// refresh worker and the solve after release all read it.
    cancelled: Arc<AtomicBool>,
}

#[derive(Default)]
struct Control {
    target: Option<Vec<f64>>,
    release: Option<Vec<f64>>,
}

impl LiveControl {
    /// A control whose cancel flag is `cancelled` (the job's).
    pub fn with_cancel(cancelled: Arc<AtomicBool>) -> LiveControl {
        LiveControl {
            cancelled,
            ..Default::default()
        }
    }
    fn update(&self, f: impl FnOnce(&mut Control)) {
        let mut c = lock(&self.state);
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
        self.cancelled.store(true, Ordering::Relaxed);
        self.update(|_| {});
    }
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
    /// The flag [`cancel`](Self::cancel) sets.
    pub fn cancel_flag(&self) -> &AtomicBool {
        &self.cancelled
    }
    /// Waits up to `timeout` for news.
    fn wait(&self, timeout: Duration) {
        let c = lock(&self.state);
        if c.target.is_none() && c.release.is_none() && !self.is_cancelled() {
            let _ = self.wake.wait_timeout(c, timeout);
        }
    }
    fn take(&self) -> (Option<Vec<f64>>, Option<Vec<f64>>) {
        let mut c = lock(&self.state);
        (c.target.take(), c.release.clone())
    }
}

/// How a live drag spends its time.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// Solver iterations per update stop after this (or when the solver is done).
    pub solve_budget: Duration,
    /// Exact values per update for the carried mesh's corrections stop after about
    /// this. They compete with the refreshes for the cores: with another process
    /// busy on one of two, 4 ms a frame (against 10) brought the refreshes from
    /// 160–270 ms to 130–210 and the largest Chamfer of the tables' and vases'
    /// frames from 0.0042–0.0091 to 0.0030–0.0061 (`idrag bench live`, four runs
    /// each), the same on a quiet machine.
    pub correct_budget: Duration,
    /// The exact refreshes' mesh resolution while the mouse moves, where it starts
    /// and its range: it follows `refresh_target` (the release's surface is at the
    /// page's, [`EXACT_RESOLUTION`]).
    pub resolution: usize,
    pub resolutions: (usize, usize),
    /// The fewest faces a refresh should have (the resolution goes no lower). A
    /// remesh's faces follow the surface's area as the drag changes it: at 21,000
    /// the vases' frames came down to 18,400 once, so 23,000 leaves a margin over
    /// 20,000.
    pub min_faces: usize,
    /// How long a refresh should take: a preview's distance from the exact surface
    /// grows with the time since the last refresh, a refresh's cost with the square
    /// of its resolution.
    pub refresh_target: Duration,
    /// After a refresh the worker rests this share of its time before the next:
    /// the cores it leaves idle are a browser's on the same machine (0.25: a
    /// fifth of the time). It does not rest while the frames' measured error is
    /// over a quarter of `error_bound` (the refreshes are behind).
    pub refresh_rest: f64,
    /// A refresh is made at the θ predicted this many refresh times ahead (θ's
    /// velocity over the last frames, the refresh time its recent average): it is
    /// carried from when it is done until the next one is, and the carry's error
    /// grows with the square of the distance from where it was made. With another
    /// process busy on one of two cores, 0.5 brought the largest Chamfer of the
    /// tables' and vases' frames from 0.0016–0.0034 and 0.0026–0.0034 (0: at the θ
    /// shown) to 0.0015–0.0022 and 0.0021–0.0027, and their median `|f|` from
    /// 0.0003–0.0006 to 0.0002–0.0003 (`idrag bench live --checked 12`, three and
    /// six runs); 1 overshot more often (0.0033–0.0037 in two of four runs).
    pub refresh_lead: f64,
    /// The farthest a carry moves a vertex from where it was last exact or corrected.
    pub max_step: f32,
    /// Threads of the refresh worker's pool.
    pub refresh_threads: usize,
    /// How often a refresh remeshes the surface to see whether its topology
    /// changed (the others keep the page's faces); of these checks, every
    /// `full_check_every`th meshes the whole domain (a part appearing away from the
    /// surface shows then), the others trace from the surface shown.
    pub topology_check: Duration,
    pub full_check_every: usize,
    /// A projection that leaves more than this share of the mesh (its vertices,
    /// and the area of stretched faces whose middles are) more than `error_bound`
    /// off the surface is followed by a remesh.
    pub max_off: f64,
    /// Frames come at most this often (the page draws no faster; the time left is
    /// the refreshes').
    pub frame_interval: Duration,
    /// 2D: the field image's size while moving, where it starts and its range (it
    /// follows the update rate).
    pub image_size: u32,
    pub image_sizes: (u32, u32),
    /// 2D: one update (solve and image) should take at most this.
    pub image_budget: Duration,
    /// A drag that hears nothing (no target, no release) for this long is cancelled,
    /// so that a closed page does not hold a solver slot.
    pub idle: Duration,
    /// A carried frame whose measured error (the median `|f|` of the vertices it
    /// evaluated, about their distance from the exact surface) exceeds this says so
    /// in its note.
    pub error_bound: f64,
}

impl Default for LiveOptions {
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        LiveOptions {
            solve_budget: Duration::from_millis(12),
            correct_budget: Duration::from_millis(4),
            // (Measured with `idrag bench live`, docs/studio.md.)
            resolution: 108,
            resolutions: (80, 112),
            min_faces: 23_000,
            refresh_target: Duration::from_millis(120),
            refresh_rest: 0.25,
            refresh_lead: 0.5,
            max_step: 0.04,
            refresh_threads: cores,
            topology_check: Duration::from_millis(500),
            full_check_every: 2,
            max_off: 0.003,
            frame_interval: Duration::from_millis(28),
            image_size: 192,
            image_sizes: (96, 512),
            image_budget: Duration::from_millis(28),
            idle: Duration::from_secs(60),
            error_bound: 0.003,
        }
    }
}

/// What a frame's surface is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameKind {
    /// Meshed (or imaged) exactly at the frame's θ.
    Exact,
    /// The last exact mesh carried to the frame's θ.
    Advected,
}

/// A frame's surface as sent.
#[derive(Clone, Debug)]
pub enum Picture {
    /// A mesh with new faces (its normals, unit length, are the field's: the
    /// lines its vertices move along).
    Mesh(Mesh),
    /// New positions for the vertices of the last [`Picture::Mesh`] (before the
    /// first, of the edit's [`LiveEdit::shown`] mesh): each on its vertex's line.
    Positions(Vec<[f32; 3]>),
    /// 2D: the field image as PNG.
    Png(Vec<u8>),
}

/// One surface of a live drag.
#[derive(Clone, Debug)]
pub struct Frame {
    pub kind: FrameKind,
    pub theta: Vec<f64>,
    /// Iterations so far and the energy at the last one.
    pub iteration: usize,
    pub energy: f64,
    /// Mesh resolution of the exact mesh (3D) or image size (2D).
    pub resolution: usize,
    pub vertices: usize,
    pub faces: usize,
    /// The median `|f|` at θ over the vertices evaluated for this frame, before
    /// they were corrected (`None` where none were: 2D images).
    pub error: Option<f64>,
    pub picture: Picture,
    /// Why the surface is not what one would expect (none found at θ, a refresh
    /// that failed).
    pub note: Option<String>,
    pub solve_ms: f64,
    pub surface_ms: f64,
    /// How long the exact mesh shown (or carried) took to mesh and linearise.
    pub refresh_ms: Option<f64>,
}

pub(super) const NO_SURFACE: &str = "no surface at this θ inside the domain";

/// How a live drag ended.
pub enum LiveEnd {
    Released(ReleasedAt),
    Cancelled,
}

/// A live drag released at `target`, what [`release`] solves: `bound` is the slope
/// bound the refreshes used, and `carried` the last mesh shown (3D), from which the
/// release's exact mesh is traced.
pub struct ReleasedAt {
    pub target: Vec<f64>,
    pub bound: Option<f32>,
    pub carried: Option<Box<CarriedMesh>>,
}

/// What a live drag edits: an edit from θ = `start` whose constraint `drag` the
/// mouse moves, by `method`; `shown` is the exact mesh the page shows at `start`, if
/// it has one (linearised already, the drag's first frame needs no field values).
pub struct LiveEdit<'a> {
    pub start: &'a [f64],
    pub spec: &'a EditSpec,
    pub drag: usize,
    pub method: Method,
    pub shown: Option<Arc<ShownMesh>>,
}

/// The exact mesh a page shows at θ, and once [`linearise`](Self::linearise) has
/// run (the studio runs it behind the mesh's request), its linearisation: a live
/// drag from θ starts carrying it at once. When `mesh.normals` are given (the
/// normals the page was sent), its vertices move along them, so that a carried
/// frame is one offset a vertex along the normals the page has.
pub struct ShownMesh {
    pub theta: Vec<f64>,
    pub mesh: Arc<Mesh>,
    linearised: std::sync::OnceLock<Arc<CarriedMesh>>,
}

/// `mesh`, exact at θ, linearised there: its vertices move along `mesh.normals`
/// when it has them (the normals a page was sent), else along the field's.
fn linearise(
    doc: &Editable,
    mesh: &Mesh,
    theta: &[f64],
    max_step: f32,
) -> Result<CarriedMesh, idrag_mesh::MeshError> {
    let s = doc.sensitivities(theta, &mesh.vertices);
    match mesh.normals.as_deref() {
        Some(normals) => CarriedMesh::along(mesh, theta, &s, normals, max_step),
        None => CarriedMesh::new(mesh, theta, &s, max_step),
    }
}

impl ShownMesh {
    pub fn new(theta: Vec<f64>, mesh: Mesh) -> Arc<ShownMesh> {
        Arc::new(ShownMesh {
            theta,
            mesh: Arc::new(mesh),
            linearised: Default::default(),
        })
    }
    /// Computes the sensitivities at the mesh's vertices (once).
    pub fn linearise(&self, doc: &Editable, options: &LiveOptions) {
        if self.linearised.get().is_some() || doc.dim() != 3 {
            return;
        }
        if let Ok(c) = linearise(doc, &self.mesh, &self.theta, options.max_step) {
            let _ = self.linearised.set(Arc::new(c));
        }
    }
    pub fn linearised(&self) -> Option<Arc<CarriedMesh>> {
        self.linearised.get().cloned()
    }
}

/// The median of `|v|` ([`crate::metrics::median`]).
pub(super) fn median_abs(v: &[f32]) -> Option<f64> {
    crate::metrics::median(v.iter().map(|x| f64::from(x.abs())))
}

/// Runs a live drag until the control releases or cancels it; `send` gets every new
/// surface.
pub fn run_live(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    control: &LiveControl,
    options: &LiveOptions,
    send: &mut dyn FnMut(Frame),
) -> crate::Result<LiveEnd> {
    if doc.dim() != 3 {
        let released = drive(
            doc,
            edit,
            control,
            options,
            &mut ImagePreview::new(doc, options),
            send,
        )?;
        return Ok(match released {
            Some(target) => LiveEnd::Released(ReleasedAt {
                target,
                bound: None,
                carried: None,
            }),
            None => LiveEnd::Cancelled,
        });
    }
    let bound = refresh::slope_bound(doc.sdf_at(edit.start).as_ref());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.refresh_threads.max(1))
        .thread_name(|i| format!("idrag-refresh-{i}"))
        .build()
        .map_err(|e| AppError::Internal(format!("the refresh worker's threads: {e}")))?;
    let refresher = Refresher::default();
    let shown = edit.shown.as_ref().filter(|s| s.theta == edit.start);
    let linearised = shown.and_then(|s| s.linearised());
    if linearised.is_none() {
        refresher.start_from(
            edit.start,
            shown.map(|s| s.mesh.clone()),
            options.resolution,
        );
    }
    let linearised = linearised.map(|c| ((*c).clone(), edit.start.to_vec()));
    let mut preview = MeshPreview::new(doc, options, &refresher, linearised, shown.is_some());
    let released = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            refresher.run(doc, &pool, bound, options, control.cancel_flag());
        });
        let released = drive(doc, edit, control, options, &mut preview, send);
        refresher.stop();
        let _ = worker.join();
        released
    })?;
    Ok(match released {
        Some(target) => LiveEnd::Released(ReleasedAt {
            target,
            bound: Some(bound),
            carried: preview.into_carried().map(Box::new),
        }),
        None => LiveEnd::Cancelled,
    })
}

/// The loop of a live drag, 2D and 3D alike: the control's news steer the solver,
/// a few iterations run, and the preview's frame of the θ reached is sent, no
/// faster than `frame_interval` (the page draws no faster; the time left is the
/// refreshes'). The released target, or `None` when cancelled.
fn drive(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    control: &LiveControl,
    options: &LiveOptions,
    preview: &mut dyn Preview,
    send: &mut dyn FnMut(Frame),
) -> crate::Result<Option<Vec<f64>>> {
    let (mut released, mut failed) = (None, None);
    steer_solver(doc, edit, &mut |solver| {
        let mut heard = Instant::now();
        let mut sent_at = None::<Instant>;
        loop {
            if let Some(end) = steer(solver, control, edit.drag, &mut heard, options.idle)? {
                released = end;
                return Ok(());
            }
            let (status, solve_ms) = iterate(solver, options.solve_budget)?;
            let theta = solver.theta().to_vec();
            let mut frame = match preview.frame(&theta, solve_ms) {
                Ok(Some(frame)) => frame,
                Ok(None) => {
                    control.wait(Duration::from_millis(10));
                    continue;
                }
                Err(e) => {
                    failed = Some(e);
                    return Ok(());
                }
            };
            frame.iteration = status.iteration;
            frame.energy = status.energy;
            frame.solve_ms = solve_ms;
            if let Some(left) =
                sent_at.and_then(|t| options.frame_interval.checked_sub(t.elapsed()))
            {
                std::thread::sleep(left);
            }
            send(frame);
            preview.shown(&theta);
            sent_at = Some(Instant::now());
        }
    })?;
    match failed {
        Some(e) => Err(e),
        None => Ok(released),
    }
}

/// Control news for the solver: `Some(end)` when the drag is over.
fn steer(
    solver: &mut Solver<'_>,
    control: &LiveControl,
    drag: usize,
    heard: &mut Instant,
    idle: Duration,
) -> Result<Option<Option<Vec<f64>>>, DragError> {
    let (target, release) = control.take();
    if control.is_cancelled() || heard.elapsed() > idle {
        return Ok(Some(None));
    }
    if let Some(t) = release {
        return Ok(Some(Some(t)));
    }
    if let Some(t) = target {
        *heard = Instant::now();
        let mut targets: Vec<Vec<f64>> = solver
            .constraints()
            .iter()
            .map(|c| c.target.clone())
            .collect();
        targets[drag] = t;
        solver.retarget(&targets)?;
    }
    Ok(None)
}

/// Solver steps until done or `budget`; the last status.
fn iterate(
    solver: &mut Solver<'_>,
    budget: Duration,
) -> Result<(idrag_drag::Status, f64), DragError> {
    let began = Instant::now();
    let status = loop {
        let s = solver.step()?;
        if s.done || began.elapsed() >= budget {
            break s;
        }
    };
    Ok((status, began.elapsed().as_secs_f64() * 1e3))
}

/// A released drag: the edit file with the released target, the edit solved from
/// the drag's start, and the exact frame of its result.
pub struct Released {
    pub spec: EditSpec,
    pub result: EditResult,
    pub frame: Frame,
    pub solve_ms: f64,
}

/// The drag released at `at.target`, solved as one edit from its start (what
/// `idrag edit` replays) with `options` (progress, cancel), and its exact surface at
/// the page's resolution (3D, traced from `at.carried`, the last mesh shown, carried
/// to the result) or image size (2D); `None` when the solve was cancelled (no
/// surface is made for a result nobody keeps). A decoder's result is checked for
/// parts on a mesh of its whole domain, which takes most of the release's time:
/// `exact` gets the traced exact frame of the solve's result before that check (the
/// released frame is the check's mesh, the same surface unless the check solved
/// again).
pub fn release(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    at: ReleasedAt,
    options: SolveOptions<'_>,
    exact: &mut dyn FnMut(Frame),
) -> crate::Result<Option<Released>> {
    let mut spec = edit.spec.clone();
    if let Some(ConstraintSpec::Drag { target: t, .. }) = spec.constraints.get_mut(edit.drag) {
        *t = at.target;
    }
    let full = if doc.dim() == 3 {
        EXACT_RESOLUTION
    } else {
        512
    };
    let traced = |theta: &[f64]| {
        let seeds = at
            .carried
            .as_deref()
            .filter(|c| !c.is_empty())
            .map(|c| c.positions(theta));
        exact_frame(doc, theta, full, at.bound, seeds.as_deref())
    };
    let began = Instant::now();
    let mut show_before_check = |r: &idrag_drag::EditResult| {
        // A mesh that fails here fails the check's too, which reports it.
        if let Ok(mut frame) = traced(&r.theta) {
            frame.iteration = r.report.iterations;
            frame.energy = r.report.energy_after;
            frame.solve_ms = began.elapsed().as_secs_f64() * 1e3 - frame.surface_ms;
            exact(frame);
        }
    };
    let edited =
        crate::whole::solve_then(&doc.at(edit.start), &spec, options, &mut show_before_check)?;
    if edited.result.report.stop_reason == StopReason::Cancelled {
        return Ok(None);
    }
    let solve_ms = began.elapsed().as_secs_f64() * 1e3;
    let result = &edited.result;
    let mut frame = match edited.checked_surface() {
        // A decoder's edit was meshed whole by its parts check: that is the surface.
        Some(mesh) if full == crate::whole::PARTS_RESOLUTION => {
            mesh_frame(doc, &result.theta, full, mesh.clone(), Instant::now())
        }
        // Else traced from the last mesh shown carried to the result, when there is one.
        _ => traced(&result.theta)?,
    };
    let result = edited.result;
    frame.iteration = result.report.iterations;
    frame.energy = result.report.energy_after;
    frame.solve_ms = solve_ms;
    Ok(Some(Released {
        spec,
        result,
        frame,
        solve_ms,
    }))
}
