//! Live dragging: while the mouse moves, the drag's target is retargeted on one
//! steerable [`Solver`] that goes on from the last θ, a few iterations per update,
//! and each new θ is shown at once as the last exact mesh **carried** to it
//! (`docs/studio.md`, "Live previews"):
//!
//! - every vertex of the last exact mesh keeps `f`, `∇ₓf` and `∂f/∂θ` from the θ it
//!   was meshed at ([`Editable::sensitivities`]), and moves along its normal by the
//!   first-order change of `f`, `−(f + ∂f/∂θ·Δθ)/|∇ₓf|` ([`CarriedMesh`], a few
//!   multiply-adds per vertex);
//! - each update, a round-robin share of the vertices is evaluated exactly at the
//!   new θ where it was carried to, and re-based there (a chord Newton step,
//!   [`CarriedMesh::correct`]): the median `|f|` of that share is the frame's
//!   measured error;
//! - behind it a worker meshes the current θ exactly whenever its last refresh is
//!   done (the adaptive mesher under the slope bound measured at the drag's start, on
//!   a thread pool of its own so that updates keep their core) and the loop swaps
//!   the new mesh in, linearised afresh: a topology change (a part separating or
//!   joining, the surface vanishing) appears within one refresh.
//!
//! Frames say what they are ([`FrameKind`]): `exact` when the mesh is the refresh of
//! the θ shown, `advected` when it was carried there. A frame carries the whole mesh
//! when its topology is new and only the vertex positions otherwise. A 2D model shows
//! its field image, at a size that keeps the update rate.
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
pub use drag::{LiveDrag, LiveSurface};
use idrag_drag::{
    ConstraintSpec, DragError, EditResult, EditSpec, Method, SolveOptions, Solver, StopReason,
};
use idrag_mesh::{AdaptiveOptions, CarriedMesh, Mesh};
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
    /// Exact values per update for the carried mesh's corrections stop after about this.
    pub correct_budget: Duration,
    /// The exact refreshes' mesh resolution while the mouse moves, where it starts
    /// and its range: it follows `refresh_target` (the release's surface is at the
    /// page's, [`EXACT_RESOLUTION`]).
    pub resolution: usize,
    pub resolutions: (usize, usize),
    /// The fewest faces a refresh should have (the resolution goes no lower).
    pub min_faces: usize,
    /// How long a refresh should take: a preview's distance from the exact surface
    /// grows with the time since the last refresh, a refresh's cost with the square
    /// of its resolution.
    pub refresh_target: Duration,
    /// The farthest a carry moves a vertex from where it was last exact or corrected.
    pub max_step: f32,
    /// Threads of the refresh worker's pool.
    pub refresh_threads: usize,
    /// Of the refreshes, every this many is a full adaptive run; the others are
    /// traced from the surface shown.
    pub full_refresh_every: usize,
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
            correct_budget: Duration::from_millis(10),
            // (Measured with `idrag bench live`, docs/studio.md.)
            resolution: 108,
            resolutions: (80, 128),
            min_faces: 21_000,
            refresh_target: Duration::from_millis(200),
            max_step: 0.04,
            refresh_threads: cores,
            full_refresh_every: 4,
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
    /// A mesh with new topology (its normals are the field's, unit length).
    Mesh(Mesh),
    /// New positions for the vertices of the last [`Picture::Mesh`].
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

/// A field with a slope bound measured once at a live drag's start, given to the
/// adaptive mesher as what it is ([`idrag_render::Lipschitz::Measured`]): a small
/// latent move changes the slope little, so a refresh skips the probe lattice and
/// evaluates only near the surface, and the mesher still checks the bound on every
/// cell and widens it where corner values contradict it (a part that grew steeper
/// than the start's slope is not dropped).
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
        idrag_render::Lipschitz::Measured(self.bound)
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

/// The exact mesh of a 3D field at `resolution`: traced from `seeds` (points near
/// the surface, [`idrag_mesh::marching_cubes_traced`]) when given, else adaptive
/// (with `bound`, under it); possibly empty. `stop` unwinds it (see [`Stopped`]).
fn exact_mesh(
    sdf: &dyn idrag_render::Sdf,
    resolution: usize,
    bound: Option<f32>,
    seeds: Option<&[[f32; 3]]>,
    stop: &dyn Fn() -> bool,
) -> Result<Mesh, String> {
    let bounded;
    let field: &dyn idrag_render::Sdf = match bound {
        Some(bound) => {
            bounded = Bounded { sdf, bound };
            &bounded
        }
        None => sdf,
    };
    let mut progress = |_: idrag_mesh::MeshProgress| {
        if stop() {
            std::panic::resume_unwind(Box::new(Stopped));
        }
    };
    let opts = AdaptiveOptions::at(resolution);
    match seeds {
        Some(seeds) => idrag_mesh::marching_cubes_traced(field, &opts, seeds, &mut progress),
        None => idrag_mesh::marching_cubes_adaptive(field, &opts, &mut progress),
    }
    .map(|(m, _)| m)
    .map_err(|over| {
        format!(
            "the surface needs more than {} lattice values at resolution {resolution}",
            over.evaluated
        )
    })
}

/// What a stopped refresh unwinds with (caught by the worker).
struct Stopped;

fn image_at(sdf: &dyn idrag_render::Sdf, size: u32) -> crate::Result<Vec<u8>> {
    let cam = idrag_render::Camera::default();
    crate::bundle::png_bytes(&idrag_render::picture(sdf, &cam, size, size))
}

/// The exact frame at θ (release): the mesh at `resolution` (traced from `seeds`,
/// or adaptive under `bound`), normals from the field's gradient; 2D the field image.
pub fn exact_frame(
    doc: &Editable,
    theta: &[f64],
    resolution: usize,
    bound: Option<f32>,
    seeds: Option<&[[f32; 3]]>,
) -> crate::Result<Frame> {
    let t = Instant::now();
    if doc.dim() == 3 {
        let sdf = doc.sdf_at(theta);
        let mesh = exact_mesh(sdf.as_ref(), resolution, bound, seeds, &|| false)
            .map_err(AppError::Invalid)?;
        return Ok(mesh_frame(doc, theta, resolution, mesh, t));
    }
    let png = image_at(doc.sdf_at(theta).as_ref(), resolution as u32)?;
    Ok(frame_of(
        theta,
        resolution,
        Picture::Png(png),
        (0, 0),
        None,
        t,
    ))
}

/// The exact frame of `mesh`, a mesh of the 3D field at θ at `resolution`, with
/// normals from the field's gradient; `t` when its making began.
fn mesh_frame(
    doc: &Editable,
    theta: &[f64],
    resolution: usize,
    mut mesh: Mesh,
    t: Instant,
) -> Frame {
    mesh.normals = Some(field_normals(doc.sdf_at(theta).as_ref(), &mesh));
    let counts = (mesh.vertices.len(), mesh.faces.len());
    let note = (counts.1 == 0).then(|| NO_SURFACE.to_string());
    frame_of(theta, resolution, Picture::Mesh(mesh), counts, note, t)
}

fn frame_of(
    theta: &[f64],
    resolution: usize,
    picture: Picture,
    (vertices, faces): (usize, usize),
    note: Option<String>,
    t: Instant,
) -> Frame {
    Frame {
        kind: FrameKind::Exact,
        theta: theta.to_vec(),
        iteration: 0,
        energy: f64::NAN,
        resolution,
        vertices,
        faces,
        error: None,
        picture,
        note,
        solve_ms: 0.0,
        surface_ms: t.elapsed().as_secs_f64() * 1e3,
        refresh_ms: None,
    }
}

const NO_SURFACE: &str = "no surface at this θ inside the domain";

/// How a live drag ended.
pub enum LiveEnd {
    /// Released at `target`; `bound` is the slope bound the refreshes used, and
    /// `carried` the last mesh shown (3D), from which the release's exact mesh is
    /// traced.
    Released {
        target: Vec<f64>,
        bound: Option<f32>,
        carried: Option<Box<CarriedMesh>>,
    },
    Cancelled,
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
/// drag from θ starts carrying it at once.
pub struct ShownMesh {
    pub theta: Vec<f64>,
    pub mesh: Arc<Mesh>,
    linearised: std::sync::OnceLock<Arc<CarriedMesh>>,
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
        let s = doc.sensitivities(&self.theta, &self.mesh.vertices);
        if let Ok(c) = CarriedMesh::new(&self.mesh, &self.theta, &s, options.max_step) {
            let _ = self.linearised.set(Arc::new(c));
        }
    }
    pub fn linearised(&self) -> Option<Arc<CarriedMesh>> {
        self.linearised.get().cloned()
    }
}

/// The refresh worker's mailbox: the θ to mesh next (latest wins), the last
/// refresh done, whether one is running.
#[derive(Default)]
struct Refresher {
    state: Mutex<RefreshState>,
    wake: Condvar,
}

#[derive(Default)]
struct RefreshState {
    want: Option<Vec<f64>>,
    /// Points near the surface at `want` (the mesh shown, carried there) to trace
    /// the exact mesh from; `None` for a full adaptive run.
    seeds: Option<Vec<[f32; 3]>>,
    resolution: usize,
    /// The exact mesh at `want`, when it is known already (the drag's start).
    known: Option<Arc<Mesh>>,
    done: Option<Refreshed>,
    busy: bool,
    stop: bool,
    /// The θ shown last: a refresh done is corrected there before it is handed over.
    latest: Option<Vec<f64>>,
}

/// One exact refresh: the θ it was meshed at, the linearised mesh (or why there is
/// none), whether it is still exact (not corrected to a later θ) and its time.
struct Refreshed {
    theta: Vec<f64>,
    carried: Result<CarriedMesh, String>,
    exact: bool,
    /// Traced from the shown surface (the refreshes whose time steers the resolution).
    traced: bool,
    resolution: usize,
    ms: f64,
}

impl Refresher {
    fn lock(&self) -> std::sync::MutexGuard<'_, RefreshState> {
        lock(&self.state)
    }
    /// Whether a refresh would be taken now (none running or waiting).
    fn idle(&self) -> bool {
        let s = self.lock();
        !(s.busy || s.want.is_some() || s.done.is_some())
    }
    /// Asks for θ, traced from `seeds` (or a full run), unless a refresh is running
    /// or waiting.
    fn offer(&self, theta: &[f64], seeds: Option<Vec<[f32; 3]>>, resolution: usize) {
        let mut s = self.lock();
        if s.busy || s.want.is_some() || s.done.is_some() {
            return;
        }
        s.want = Some(theta.to_vec());
        s.seeds = seeds;
        s.resolution = resolution;
        self.wake.notify_all();
    }
    fn take_done(&self) -> Option<Refreshed> {
        self.lock().done.take()
    }
    /// The θ shown now.
    fn shown(&self, theta: &[f64]) {
        self.lock().latest = Some(theta.to_vec());
    }
    fn stop(&self) {
        self.lock().stop = true;
        self.wake.notify_all();
    }
    fn stopped(&self) -> bool {
        self.lock().stop
    }

    /// The worker: meshes each θ asked for on `pool` until stopped.
    fn run(
        &self,
        doc: &Editable,
        pool: &rayon::ThreadPool,
        bound: f32,
        options: &LiveOptions,
        cancelled: &AtomicBool,
    ) {
        loop {
            let (theta, known, seeds, res) = {
                let mut s = self.lock();
                while s.want.is_none() && !s.stop {
                    s = self.wake.wait(s).unwrap_or_else(|e| e.into_inner());
                }
                if s.stop {
                    return;
                }
                s.busy = true;
                (
                    s.want.take().expect("asked for"),
                    s.known.take(),
                    s.seeds.take(),
                    s.resolution.max(1),
                )
            };
            let t = Instant::now();
            let traced = known.is_none() && seeds.is_some();
            let stop = || self.stopped() || cancelled.load(Ordering::Relaxed);
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| {
                    let mesh = match known {
                        Some(m) => m,
                        None => {
                            let sdf = doc.sdf_at(&theta);
                            let traced = match seeds.as_deref() {
                                Some(seeds) => {
                                    exact_mesh(sdf.as_ref(), res, None, Some(seeds), &stop)?
                                }
                                None => Mesh::default(),
                            };
                            // A trace that found nothing proves nothing: look everywhere.
                            Arc::new(if traced.faces.is_empty() {
                                exact_mesh(sdf.as_ref(), res, Some(bound), None, &stop)?
                            } else {
                                traced
                            })
                        }
                    };
                    // The drag went on while this was meshed: linearise the mesh at
                    // the θ shown now instead, where its first carry is a Newton step
                    // onto the surface there (and its ∂f/∂θ is the newest).
                    let at = self.lock().latest.clone().unwrap_or_else(|| theta.clone());
                    let s = doc.sensitivities(&at, &mesh.vertices);
                    let c = CarriedMesh::new(&mesh, &at, &s, options.max_step)
                        .map_err(|e| e.to_string())?;
                    let exact = at == theta;
                    Ok::<_, String>((c, exact))
                })
            }));
            let (carried, exact) = match ran {
                Ok(Ok((c, exact))) => (Ok(c), exact),
                Ok(Err(e)) => (Err(e), false),
                Err(p) if p.is::<Stopped>() => return,
                Err(_) => (Err("the exact refresh failed unexpectedly".into()), false),
            };
            let mut s = self.lock();
            s.busy = false;
            s.done = Some(Refreshed {
                theta,
                carried,
                exact,
                traced,
                resolution: res,
                ms: t.elapsed().as_secs_f64() * 1e3,
            });
        }
    }
}

/// Lowers the calling thread's scheduling priority (a refresh worker's): the
/// updates, and a browser drawing them on the same machine, come first; a refresh
/// takes the cores they leave idle.
fn behind() {
    // On Linux the nice value is per thread (setpriority(2), "Bugs").
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority has no memory effects; who = 0 is the calling thread.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, 10);
    }
}

/// The median of `|v|`.
fn median_abs(v: &[f32]) -> Option<f64> {
    let mut a: Vec<f32> = v
        .iter()
        .map(|x| x.abs())
        .filter(|x| x.is_finite())
        .collect();
    if a.is_empty() {
        return None;
    }
    let mid = a.len() / 2;
    let (_, m, _) = a.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m as f64)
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
    if doc.dim() == 3 {
        run_live_3d(doc, edit, control, options, send)
    } else {
        run_live_2d(doc, edit, control, options, send)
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

fn run_live_3d(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    control: &LiveControl,
    options: &LiveOptions,
    send: &mut dyn FnMut(Frame),
) -> crate::Result<LiveEnd> {
    let bound = slope_bound(doc.sdf_at(edit.start).as_ref());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.refresh_threads.max(1))
        .thread_name(|i| format!("idrag-refresh-{i}"))
        .start_handler(|_| behind())
        .build()
        .map_err(|e| AppError::Internal(format!("the refresh worker's threads: {e}")))?;
    let refresher = Refresher::default();
    let shown = edit.shown.as_ref().filter(|s| s.theta == edit.start);
    let linearised = shown.and_then(|s| s.linearised());
    if linearised.is_none() {
        let mut s = refresher.lock();
        s.want = Some(edit.start.to_vec());
        s.known = shown.map(|s| s.mesh.clone());
        s.resolution = options.resolution;
    }
    let mut released = None;
    let mut last_carried = None;
    let ran = std::thread::scope(|scope| {
        let worker = scope.spawn(|| {
            refresher.run(doc, &pool, bound, options, control.cancel_flag());
        });
        let drive = &mut |solver: &mut Solver<'_>| -> Result<(), DragError> {
            let mut heard = Instant::now();
            // The mesh carried, the θ it is exact at (if any), its refresh's time and
            // resolution.
            let mut carried: Option<(CarriedMesh, Vec<f64>, f64, usize)> = linearised
                .as_deref()
                .map(|c| (c.clone(), edit.start.to_vec(), 0.0, EXACT_RESOLUTION));
            // The refresh whose topology the page has, and the one loaded: the first
            // frame sends its mesh whole.
            let (mut topology, mut sent_topology) = (0u64, u64::MAX);
            let mut fresh = false;
            let mut shown: Option<Vec<f64>> = None;
            let mut note: Option<String> = None;
            let (mut cursor, mut corrected) = (0usize, 0usize);
            // Milliseconds per exact value, measured on the corrections.
            let mut per_value = 0.01f64;
            let (mut refreshes, mut sent_at) = (0usize, None::<Instant>);
            let mut resolution = options.resolution;
            loop {
                if let Some(end) = steer(solver, control, edit.drag, &mut heard, options.idle)? {
                    released = end;
                    last_carried = carried.map(|(c, ..)| Box::new(c));
                    return Ok(());
                }
                let (status, solve_ms) = iterate(solver, options.solve_budget)?;
                let theta = solver.theta().to_vec();
                if let Some(r) = refresher.take_done() {
                    match r.carried {
                        Ok(c) => {
                            note = c.is_empty().then(|| NO_SURFACE.to_string());
                            // (A refresh linearised at a later θ than it was meshed at
                            // is exact at neither.)
                            let at = if r.exact { r.theta } else { Vec::new() };
                            // Keep refreshes near their target time.
                            if r.traced && !c.is_empty() {
                                // Faces go with the square of the resolution: no
                                // coarser than `min_faces` allows.
                                let faces = c.faces.len().max(1) as f64;
                                let fewest = (r.resolution as f64
                                    * (options.min_faces as f64 / faces).sqrt())
                                .ceil() as usize;
                                let scale = (options.refresh_target.as_secs_f64() * 1e3
                                    / r.ms.max(1.0))
                                .sqrt()
                                .clamp(0.8, 1.25);
                                let lo = fewest.clamp(options.resolutions.0, options.resolutions.1);
                                resolution = ((resolution as f64 * scale).round() as usize)
                                    .clamp(lo, options.resolutions.1);
                            }
                            carried = Some((c, at, r.ms, r.resolution));
                            topology += 1;
                            fresh = true;
                            corrected = 0;
                            cursor = 0;
                        }
                        // The last mesh stays; the page hears why.
                        Err(e) => note = Some(format!("the exact refresh failed: {e}")),
                    }
                }
                let Some((c, refreshed, refresh_ms, meshed_at)) = carried.as_mut() else {
                    control.wait(Duration::from_millis(5));
                    continue;
                };
                let n = c.vertex_count();
                let moved = shown.as_deref() != Some(theta.as_slice());
                if moved {
                    corrected = 0;
                }
                if !moved && !fresh && corrected >= n {
                    control.wait(Duration::from_millis(20));
                    continue;
                }
                let t = Instant::now();
                let exact = fresh && *refreshed == theta;
                let mut error = None;
                let positions = if exact {
                    corrected = n;
                    c.linearised_at().to_vec()
                } else {
                    let mut positions = c.positions(&theta);
                    if n > 0 {
                        // A round-robin share of the vertices, exact at θ where they
                        // were carried: the frame's error, then each re-based there.
                        let k = ((options.correct_budget.as_secs_f64() * 1e3 / per_value) as usize)
                            .clamp(64.min(n), n);
                        let idx: Vec<usize> = (cursor..cursor + k).map(|i| i % n).collect();
                        let pts: Vec<[f32; 3]> = idx.iter().map(|&i| positions[i]).collect();
                        let mut values = vec![0.0; k];
                        let tv = Instant::now();
                        doc.sdf_at(&theta).eval_batch(&pts, &mut values);
                        per_value = (tv.elapsed().as_secs_f64() * 1e3 / k as f64).max(1e-5);
                        error = median_abs(&values);
                        // (The rows are built above, one per index: it cannot refuse them.)
                        let _ = c.correct(&idx, &pts, &theta, &values);
                        for &i in &idx {
                            positions[i] = c.position(i, &theta);
                        }
                        cursor = (cursor + k) % n;
                        corrected += k;
                    }
                    positions
                };
                if exact {
                    // The refresh's own residual, on a sample of its vertices.
                    let sample: Vec<[f32; 3]> = positions
                        .iter()
                        .step_by((n / 512).max(1))
                        .copied()
                        .collect();
                    let mut values = vec![0.0; sample.len()];
                    doc.sdf_at(&theta).eval_batch(&sample, &mut values);
                    error = median_abs(&values);
                }
                if refresher.idle() {
                    // Traced from the surface shown, but every so often a full run:
                    // a part that appears away from the shown surface shows then.
                    refreshes += 1;
                    let traced = refreshes % options.full_refresh_every.max(1) != 0;
                    let seeds = (traced && n > 0).then(|| positions.clone());
                    refresher.offer(&theta, seeds, resolution);
                }
                let picture = if sent_topology != topology {
                    sent_topology = topology;
                    Picture::Mesh(c.mesh(positions))
                } else {
                    Picture::Positions(positions)
                };
                let surface_ms = t.elapsed().as_secs_f64() * 1e3;
                // Frames no faster than the page draws: the time left is the
                // refreshes'.
                if let Some(left) =
                    sent_at.and_then(|t: Instant| options.frame_interval.checked_sub(t.elapsed()))
                {
                    std::thread::sleep(left);
                }
                send(Frame {
                    kind: if exact {
                        FrameKind::Exact
                    } else {
                        FrameKind::Advected
                    },
                    theta: theta.clone(),
                    iteration: status.iteration,
                    energy: status.energy,
                    resolution: *meshed_at,
                    vertices: n,
                    faces: c.faces.len(),
                    error,
                    picture,
                    note: match error {
                        Some(e) if !exact && e > options.error_bound => Some(format!(
                            "this preview is about {e:.4} off the surface (more than {}): the exact refresh is behind",
                            options.error_bound
                        )),
                        _ => note.clone(),
                    },
                    solve_ms,
                    surface_ms,
                    refresh_ms: Some(*refresh_ms),
                });
                fresh = false;
                refresher.shown(&theta);
                shown = Some(theta);
                sent_at = Some(Instant::now());
            }
        };
        let ran = steer_solver(doc, edit, drive);
        refresher.stop();
        let _ = worker.join();
        ran
    });
    ran?;
    Ok(match released {
        Some(target) => LiveEnd::Released {
            target,
            bound: Some(bound),
            carried: last_carried,
        },
        None => LiveEnd::Cancelled,
    })
}

/// 2D: the field image of each new θ, its size following the update rate.
fn run_live_2d(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    control: &LiveControl,
    options: &LiveOptions,
    send: &mut dyn FnMut(Frame),
) -> crate::Result<LiveEnd> {
    let mut size = options.image_size;
    let mut released = None;
    let mut failed = None;
    let drive = &mut |solver: &mut Solver<'_>| -> Result<(), DragError> {
        let mut heard = Instant::now();
        let mut shown: Option<Vec<f64>> = None;
        loop {
            if let Some(end) = steer(solver, control, edit.drag, &mut heard, options.idle)? {
                released = end;
                return Ok(());
            }
            let (status, solve_ms) = iterate(solver, options.solve_budget)?;
            if shown.as_deref() == Some(solver.theta()) {
                control.wait(Duration::from_millis(20));
                continue;
            }
            let theta = solver.theta().to_vec();
            let t = Instant::now();
            let png = match image_at(doc.sdf_at(&theta).as_ref(), size) {
                Ok(png) => png,
                Err(e) => {
                    failed = Some(e);
                    return Ok(());
                }
            };
            let surface_ms = t.elapsed().as_secs_f64() * 1e3;
            let used = size;
            // The image's cost grows with its area: keep solve + image in the budget.
            let want = options.image_budget.as_secs_f64() * 1e3 - solve_ms;
            let scale = (want.max(1.0) / surface_ms.max(1e-3))
                .sqrt()
                .clamp(0.7, 1.25);
            size = ((size as f64 * scale).round() as u32)
                .clamp(options.image_sizes.0, options.image_sizes.1);
            send(Frame {
                kind: FrameKind::Exact,
                theta: theta.clone(),
                iteration: status.iteration,
                energy: status.energy,
                resolution: used as usize,
                vertices: 0,
                faces: 0,
                error: None,
                picture: Picture::Png(png),
                note: None,
                solve_ms,
                surface_ms,
                refresh_ms: None,
            });
            shown = Some(theta);
        }
    };
    steer_solver(doc, edit, drive)?;
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(match released {
        Some(target) => LiveEnd::Released {
            target,
            bound: None,
            carried: None,
        },
        None => LiveEnd::Cancelled,
    })
}

/// A released drag: the edit file with the released target, the edit solved from
/// the drag's start, and the exact frame of its result.
pub struct Released {
    pub spec: EditSpec,
    pub result: EditResult,
    pub frame: Frame,
    pub solve_ms: f64,
}

/// The drag released at `target`, solved as one edit from its start (what
/// `idrag edit` replays) with `options` (progress, cancel), and its exact surface at
/// the page's resolution (3D, traced from `carried`, the last mesh shown, carried
/// to the result) or image size (2D); `None` when the solve was cancelled (no
/// surface is made for a result nobody keeps).
pub fn release(
    doc: &Editable,
    edit: &LiveEdit<'_>,
    target: Vec<f64>,
    bound: Option<f32>,
    carried: Option<&CarriedMesh>,
    options: SolveOptions<'_>,
) -> crate::Result<Option<Released>> {
    let mut spec = edit.spec.clone();
    if let Some(ConstraintSpec::Drag { target: t, .. }) = spec.constraints.get_mut(edit.drag) {
        *t = target;
    }
    let began = Instant::now();
    let edited = crate::whole::solve(&doc.at(edit.start), &spec, options)?;
    if edited.result.report.stop_reason == StopReason::Cancelled {
        return Ok(None);
    }
    let solve_ms = began.elapsed().as_secs_f64() * 1e3;
    let full = if doc.dim() == 3 {
        EXACT_RESOLUTION
    } else {
        512
    };
    let result = &edited.result;
    let mut frame = match edited.checked_surface() {
        // A decoder's edit was meshed whole by its parts check: that is the surface.
        Some(mesh) if full == crate::whole::PARTS_RESOLUTION => {
            mesh_frame(doc, &result.theta, full, mesh.clone(), Instant::now())
        }
        // Else traced from the last mesh shown carried to the result, when there is one.
        _ => {
            let seeds = carried
                .filter(|c| !c.is_empty())
                .map(|c| c.positions(&result.theta));
            exact_frame(doc, &result.theta, full, bound, seeds.as_deref())?
        }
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
