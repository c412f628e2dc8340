//! The exact refreshes behind a live drag's carried mesh, on a worker thread of
//! their own ([`Refresher`]): each is either a **projection** (every vertex of the
//! mesh shown moved onto the surface at θ along its line with exact values, and
//! linearised there afresh: the faces stay, so the page gets one number a vertex)
//! or a **remesh** (the surface meshed at θ, traced from the mesh shown or adaptive
//! over the whole domain: new faces, sent whole). [`super::preview`] chooses which.

use super::LiveOptions;
use crate::Editable;
use idrag_files::lock;
use idrag_mesh::{AdaptiveOptions, CarriedMesh, Mesh};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

/// A field with a slope bound measured once at a live drag's start, given to the
/// adaptive mesher as what it is ([`idrag_render::Lipschitz::Measured`]): a small
/// latent move changes the slope little, so a refresh skips the probe lattice and
/// evaluates only near the surface, and the mesher still checks the bound on every
/// cell and widens it where corner values contradict it (a part that grew steeper
/// than the start's slope is not dropped).
pub(super) struct Bounded<'a> {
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
pub(super) fn slope_bound(sdf: &dyn idrag_render::Sdf) -> f32 {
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
pub(super) fn exact_mesh(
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
pub(super) struct Stopped;

/// What the worker is asked to do at a θ.
pub(super) enum Ask {
    /// Every vertex of this mesh onto the surface along its line, linearised there.
    Project(Box<CarriedMesh>),
    /// The surface meshed afresh, traced from `seeds` (points near it: the mesh
    /// shown, carried there) or, with none, adaptive over the whole domain.
    Remesh {
        seeds: Option<Vec<[f32; 3]>>,
        resolution: usize,
        /// Only to see whether the topology changed: the mesh shown stays unless
        /// it did.
        check: bool,
    },
}

/// How a refresh was made.
#[derive(Clone, Copy, Debug)]
pub(super) enum Made {
    /// The mesh shown, projected: `residual` is the median `|f|` its vertices had
    /// after one Newton step (before the second), and `off` the share of it more
    /// than `error_bound` off the surface: of its vertices after that step (those
    /// that cannot follow the surface along their lines among them), plus of its
    /// area, the faces stretched more than [`STRETCHED`] times whose middles are
    /// off after the second.
    Projected { residual: Option<f64>, off: f64 },
    /// Meshed afresh (`traced` from the mesh shown, else over the whole domain);
    /// `shown`: the page's own mesh, known already (the drag's start); `check` as
    /// asked.
    Meshed {
        traced: bool,
        shown: bool,
        check: bool,
        resolution: usize,
    },
}

/// The worker's mailbox: the θ to refresh next (latest wins), the last refresh
/// done, whether one is running.
#[derive(Default)]
pub(super) struct Refresher {
    state: Mutex<RefreshState>,
    wake: Condvar,
}

#[derive(Default)]
struct RefreshState {
    want: Option<(Vec<f64>, Ask)>,
    /// The exact mesh at `want`, when it is known already (the drag's start).
    known: Option<Arc<Mesh>>,
    done: Option<Refreshed>,
    busy: bool,
    stop: bool,
    /// The θ shown last: the page's own mesh is linearised there.
    latest: Option<Vec<f64>>,
}

/// One exact refresh: the θ it was made for, the linearised mesh and how it was
/// made (or why there is none), whether it is still exact there (not linearised at
/// a later θ) and its time.
pub(super) struct Refreshed {
    pub theta: Vec<f64>,
    pub carried: Result<(CarriedMesh, Made), String>,
    pub exact: bool,
    pub ms: f64,
}

impl Refresher {
    fn lock(&self) -> std::sync::MutexGuard<'_, RefreshState> {
        lock(&self.state)
    }
    /// The drag starts with `mesh`, the exact mesh at `theta` the page shows, not
    /// linearised yet: the worker's first refresh linearises it.
    pub fn start_from(&self, theta: &[f64], mesh: Option<Arc<Mesh>>, resolution: usize) {
        let mut s = self.lock();
        s.known = mesh;
        let ask = Ask::Remesh {
            seeds: None,
            resolution,
            check: false,
        };
        s.want = Some((theta.to_vec(), ask));
    }
    /// Whether a refresh would be taken now (none running or waiting).
    pub fn idle(&self) -> bool {
        let s = self.lock();
        !(s.busy || s.want.is_some() || s.done.is_some())
    }
    /// Asks for `ask` at θ, unless a refresh is running or waiting.
    pub fn offer(&self, theta: &[f64], ask: Ask) {
        let mut s = self.lock();
        if s.busy || s.want.is_some() || s.done.is_some() {
            return;
        }
        s.want = Some((theta.to_vec(), ask));
        self.wake.notify_all();
    }
    pub fn take_done(&self) -> Option<Refreshed> {
        self.lock().done.take()
    }
    /// The θ shown now.
    pub fn shown(&self, theta: &[f64]) {
        self.lock().latest = Some(theta.to_vec());
    }
    pub fn stop(&self) {
        self.lock().stop = true;
        self.wake.notify_all();
    }
    fn stopped(&self) -> bool {
        self.lock().stop
    }

    /// The worker: each refresh asked for, on `pool`, until stopped.
    pub fn run(
        &self,
        doc: &Editable,
        pool: &rayon::ThreadPool,
        bound: f32,
        options: &LiveOptions,
        cancelled: &AtomicBool,
    ) {
        loop {
            let (theta, ask, known) = {
                let mut s = self.lock();
                while s.want.is_none() && !s.stop {
                    s = self.wake.wait(s).unwrap_or_else(|e| e.into_inner());
                }
                if s.stop {
                    return;
                }
                s.busy = true;
                let (theta, ask) = s.want.take().expect("asked for");
                (theta, ask, s.known.take())
            };
            let t = Instant::now();
            let stop = || self.stopped() || cancelled.load(Ordering::Relaxed);
            let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.install(|| {
                    // A refresh asked for is made at its θ (where the drag is
                    // predicted to be when it is done). The page's own mesh, exact
                    // at the drag's start, is linearised at the θ shown now, where
                    // its first carry is a Newton step onto the surface.
                    let at = match known {
                        Some(_) => self.lock().latest.clone().unwrap_or_else(|| theta.clone()),
                        None => theta.clone(),
                    };
                    let (c, made) = match ask {
                        Ask::Project(c) => project(doc, *c, &at, options.error_bound, &stop),
                        Ask::Remesh {
                            seeds,
                            resolution,
                            check,
                        } => {
                            let shown = known.is_some();
                            let mesh = match known {
                                Some(m) => m,
                                None => Arc::new(remesh(
                                    doc,
                                    &theta,
                                    resolution,
                                    seeds.as_deref(),
                                    bound,
                                    &stop,
                                )?),
                            };
                            let c = super::linearise(doc, &mesh, &at, options.max_step)
                                .map_err(|e| e.to_string())?;
                            let made = Made::Meshed {
                                traced: !shown && seeds.is_some(),
                                shown,
                                check,
                                resolution,
                            };
                            (c, made)
                        }
                    };
                    Ok::<_, String>((c, made, at == theta))
                })
            }));
            let (carried, exact) = match ran {
                Ok(Ok((c, made, exact))) => (Ok((c, made)), exact),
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
                ms: t.elapsed().as_secs_f64() * 1e3,
            });
        }
    }
}

/// The surface at θ meshed afresh: traced from `seeds`, or (with none, or when the
/// trace found nothing: it proves nothing) adaptive under `bound`.
fn remesh(
    doc: &Editable,
    theta: &[f64],
    resolution: usize,
    seeds: Option<&[[f32; 3]]>,
    bound: f32,
    stop: &dyn Fn() -> bool,
) -> Result<Mesh, String> {
    let sdf = doc.sdf_at(theta);
    if let Some(seeds) = seeds {
        let traced = exact_mesh(sdf.as_ref(), resolution, None, Some(seeds), stop)?;
        if !traced.faces.is_empty() {
            return Ok(traced);
        }
    }
    exact_mesh(sdf.as_ref(), resolution, Some(bound), None, stop)
}

/// Vertices a projection linearises between looks at its stop flag.
const PROJECTED_AT_ONCE: usize = 4096;

/// A face whose longest edge grew more than this many times is checked at its
/// middle after a projection.
pub(super) const STRETCHED: f32 = 1.5;

/// `c` with every vertex moved onto `f(·, θ) = 0` along its line and linearised
/// there: the sensitivities at the vertices carried to θ (a Newton step's worth of
/// exact values, gradients and ∂f/∂θ), then a chord step from values at the
/// positions that gives; the faces stay. What is left more than `bound` off the
/// surface is counted ([`Made::Projected`]).
fn project(
    doc: &Editable,
    mut c: CarriedMesh,
    theta: &[f64],
    bound: f64,
    stop: &dyn Fn() -> bool,
) -> (CarriedMesh, Made) {
    let all: Vec<usize> = (0..c.vertex_count()).collect();
    let at = c.positions(theta);
    let sdf = doc.sdf_at(theta);
    // In chunks, so that a release or cancel need not wait for the whole mesh.
    for chunk in all.chunks(PROJECTED_AT_ONCE) {
        if stop() {
            std::panic::resume_unwind(Box::new(Stopped));
        }
        let points: Vec<[f32; 3]> = chunk.iter().map(|&i| at[i]).collect();
        let s = doc.sensitivities(theta, &points);
        // (One row per vertex, built above: it cannot refuse them.)
        let _ = c.relinearise(chunk, &points, theta, &s);
    }
    let at = c.positions(theta);
    let mut values = vec![0.0; at.len()];
    sdf.eval_batch(&at, &mut values);
    let _ = c.correct(&all, &at, theta, &values);
    // (A value that is not finite is off.)
    let off_by = |v: f32| !v.is_finite() || v.abs() as f64 > bound;
    let stuck = values.iter().filter(|v| off_by(**v)).count();
    let shown = c.mesh(c.positions(theta));
    let area = |f: usize| {
        let x = shown.face_cross(f);
        0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt() as f64
    };
    let stretched: Vec<usize> = c
        .face_stretch(&shown.vertices)
        .iter()
        .enumerate()
        .filter(|(_, s)| **s > STRETCHED)
        .map(|(f, _)| f)
        .collect();
    let middles: Vec<[f32; 3]> = stretched
        .iter()
        .map(|&f| {
            let [a, b, d] = shown.triangle(f);
            std::array::from_fn(|k| (a[k] + b[k] + d[k]) / 3.0)
        })
        .collect();
    let mut mid = vec![0.0; middles.len()];
    sdf.eval_batch(&middles, &mut mid);
    let off_area: f64 = stretched
        .iter()
        .zip(&mid)
        .filter(|(_, v)| off_by(**v))
        .map(|(&f, _)| area(f))
        .sum();
    let made = Made::Projected {
        residual: super::median_abs(&values),
        off: stuck as f64 / values.len().max(1) as f64 + off_area / shown.area().max(1e-12),
    };
    (c, made)
}
