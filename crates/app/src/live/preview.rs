//! What a live drag shows of each θ the solver reaches ([`Preview`]): a 2D
//! model's field image ([`ImagePreview`]), a 3D model's mesh carried from its last
//! exact refresh ([`MeshPreview`], `docs/studio.md`, "Live previews").

use super::refresh::{Ask, Made, Refresher, exact_mesh};
use super::{Frame, FrameKind, LiveOptions, NO_SURFACE, Picture, field_normals, median_abs};
use crate::{AppError, Editable};
use idrag_mesh::{CarriedMesh, Mesh, Topology};
use std::time::{Duration, Instant};

/// A live drag's view of the θ it reaches: the loop ([`super::run_live`]) asks for
/// a frame after each update and sends what it gets.
pub(super) trait Preview {
    /// The surface at θ, or `None` when there is nothing new to show.
    fn frame(&mut self, theta: &[f64], solve_ms: f64) -> crate::Result<Option<Frame>>;
    /// The frame at θ was sent.
    fn shown(&mut self, theta: &[f64]);
}

/// 2D: the field image of each new θ, its size following the update rate.
pub(super) struct ImagePreview<'a> {
    doc: &'a Editable,
    options: &'a LiveOptions,
    size: u32,
    shown: Option<Vec<f64>>,
}

impl<'a> ImagePreview<'a> {
    pub fn new(doc: &'a Editable, options: &'a LiveOptions) -> Self {
        ImagePreview {
            doc,
            options,
            size: options.image_size,
            shown: None,
        }
    }
}

impl Preview for ImagePreview<'_> {
    fn frame(&mut self, theta: &[f64], solve_ms: f64) -> crate::Result<Option<Frame>> {
        if self.shown.as_deref() == Some(theta) {
            return Ok(None);
        }
        let t = Instant::now();
        let png = image_at(self.doc.sdf_at(theta).as_ref(), self.size)?;
        let surface_ms = t.elapsed().as_secs_f64() * 1e3;
        let used = self.size;
        // The image's cost grows with its area: keep solve + image in the budget.
        let o = self.options;
        let want = o.image_budget.as_secs_f64() * 1e3 - solve_ms;
        let scale = (want.max(1.0) / surface_ms.max(1e-3))
            .sqrt()
            .clamp(0.7, 1.25);
        self.size =
            ((self.size as f64 * scale).round() as u32).clamp(o.image_sizes.0, o.image_sizes.1);
        Ok(Some(frame_of(
            theta,
            used as usize,
            Picture::Png(png),
            (0, 0),
            None,
            t,
        )))
    }
    fn shown(&mut self, theta: &[f64]) {
        self.shown = Some(theta.to_vec());
    }
}

/// The mesh being carried: its linearisation, the θ it is exact at (if any), its
/// refresh's time and resolution, and its faces' topology (counted when first
/// asked).
struct Carried {
    mesh: CarriedMesh,
    exact_at: Option<Vec<f64>>,
    refresh_ms: f64,
    resolution: usize,
    topology: Option<Topology>,
}

impl Carried {
    fn topology(&mut self) -> Topology {
        *self.topology.get_or_insert_with(|| self.mesh.topology())
    }
}

/// 3D: the last exact refresh carried to each θ, corrected where it is furthest
/// off, and refreshed behind it (see [`super::refresh`]). The refreshes keep the
/// page's faces (projections) unless the mesh can no longer follow the surface
/// (too many vertices lost, faces stretched) or a topology check finds the surface's
/// topology changed: only then is a new mesh sent whole.
pub(super) struct MeshPreview<'a> {
    doc: &'a Editable,
    options: &'a LiveOptions,
    refresher: &'a Refresher,
    carried: Option<Carried>,
    /// Faces the page has (numbered as they change) and the faces carried.
    sent_topology: Option<u64>,
    topology: u64,
    /// A refresh not yet shown.
    fresh: bool,
    shown: Option<Vec<f64>>,
    note: Option<String>,
    /// Round-robin cursor, and vertices corrected since θ last changed.
    cursor: usize,
    corrected: usize,
    /// Milliseconds per exact value, measured on the corrections.
    per_value: f64,
    /// The share of the mesh the last projection left off the surface, and
    /// whether that calls for a remesh next.
    off_share: f64,
    remesh: bool,
    checks: usize,
    checked_at: Instant,
    /// The next refresh waits until then (see `LiveOptions::refresh_rest`),
    /// unless the last frame's measured error says the refreshes are behind.
    rest_until: Option<Instant>,
    error: Option<f64>,
    resolution: usize,
    /// How θ moves, and the refreshes' recent time (milliseconds): a refresh is
    /// asked for where θ will be when it is done.
    trend: ThetaTrend,
    refresh_ms: f64,
}

/// θ's velocity (per second), from the θs of the frames asked for: each new
/// difference quotient weighs half, so that it follows the mouse within a few
/// frames and is zero a few frames after the drag rests.
struct ThetaTrend {
    last: Option<(Instant, Vec<f64>)>,
    velocity: Vec<f64>,
}

impl ThetaTrend {
    fn new(at: Option<&[f64]>) -> Self {
        ThetaTrend {
            last: at.map(|at| (Instant::now(), at.to_vec())),
            velocity: Vec::new(),
        }
    }

    /// θ reached at `now`.
    fn update(&mut self, now: Instant, theta: &[f64]) {
        let Some((then, before)) = &self.last else {
            self.last = Some((now, theta.to_vec()));
            return;
        };
        let dt = now.duration_since(*then).as_secs_f64();
        // (Calls closer together say nothing about the speed.)
        if dt < 1e-3 {
            return;
        }
        let quotient = theta.iter().zip(before).map(|(a, b)| (a - b) / dt);
        self.velocity = if self.velocity.len() == theta.len() {
            quotient
                .zip(&self.velocity)
                .map(|(q, v)| 0.5 * (q + v))
                .collect()
        } else {
            quotient.collect()
        };
        self.last = Some((now, theta.to_vec()));
    }

    /// θ in `seconds` at the current velocity.
    fn ahead(&self, theta: &[f64], seconds: f64) -> Vec<f64> {
        if self.velocity.len() != theta.len() {
            return theta.to_vec();
        }
        theta
            .iter()
            .zip(&self.velocity)
            .map(|(t, v)| t + v * seconds)
            .collect()
    }
}

/// A page mesh with more than this many times [`LiveOptions::min_faces`] faces
/// (the studio's 128³ mesh) is replaced by the first refresh, a remesh at the
/// resolution `min_faces` needs: a refresh's cost grows with the vertices.
pub const HEAVY_PAGE_MESH: f64 = 1.25;

/// The worker rests between refreshes only while the frames' measured error is
/// under this share of [`LiveOptions::error_bound`]: with another process busy on
/// one of two cores, resting regardless left the refreshes later and the carry
/// farther off.
const REST_UNDER: f64 = 0.25;

impl<'a> MeshPreview<'a> {
    /// Starts from `linearised`, the page's mesh at the drag's start, when it has
    /// been linearised; `page_has` says the page has that mesh (its first carried
    /// frames move it).
    pub fn new(
        doc: &'a Editable,
        options: &'a LiveOptions,
        refresher: &'a Refresher,
        linearised: Option<(CarriedMesh, Vec<f64>)>,
        page_has: bool,
    ) -> Self {
        let trend = ThetaTrend::new(linearised.as_ref().map(|(_, at)| &at[..]));
        let page_faces = linearised.as_ref().map_or(0, |(c, _)| c.faces.len());
        let heavy = page_faces as f64 > HEAVY_PAGE_MESH * options.min_faces as f64;
        let resolution = if page_faces > 0 {
            fewest_resolution(options, page_faces, super::EXACT_RESOLUTION).min(options.resolution)
        } else {
            options.resolution
        };
        MeshPreview {
            doc,
            options,
            refresher,
            carried: linearised.map(|(mesh, at)| Carried {
                mesh,
                exact_at: Some(at),
                refresh_ms: 0.0,
                resolution: super::EXACT_RESOLUTION,
                topology: None,
            }),
            sent_topology: page_has.then_some(0),
            topology: 0,
            fresh: false,
            shown: None,
            note: None,
            cursor: 0,
            corrected: 0,
            per_value: 0.01,
            off_share: 0.0,
            remesh: heavy,
            checks: 0,
            checked_at: Instant::now(),
            rest_until: None,
            error: None,
            resolution,
            trend,
            refresh_ms: options.refresh_target.as_secs_f64() * 1e3,
        }
    }

    /// The mesh carried last (the release's exact mesh is traced from it).
    pub fn into_carried(self) -> Option<CarriedMesh> {
        self.carried.map(|c| c.mesh)
    }

    /// Takes in a refresh that is done.
    fn take_refresh(&mut self) {
        let Some(r) = self.refresher.take_done() else {
            return;
        };
        self.refresh_ms = 0.5 * (self.refresh_ms + r.ms.max(0.0));
        let rest = Duration::from_secs_f64(r.ms.max(0.0) * 1e-3 * self.options.refresh_rest);
        self.rest_until = Some(Instant::now() + rest);
        let (c, made) = match r.carried {
            Ok(done) => done,
            // The last mesh stays; the page hears why.
            Err(e) => {
                self.note = Some(format!("the exact refresh failed: {e}"));
                return;
            }
        };
        let new_faces = match made {
            Made::Projected { residual, off } => {
                let o = self.options;
                self.off_share = off;
                self.remesh = off > o.max_off || residual.is_some_and(|r| r > o.error_bound);
                false
            }
            Made::Meshed {
                traced,
                shown,
                check,
                resolution,
            } => {
                if traced && !c.is_empty() {
                    self.steer_resolution(c.faces.len(), resolution, r.ms);
                }
                if check {
                    self.checked_at = Instant::now();
                    let same = match self.carried.as_mut() {
                        Some(old) if !old.mesh.is_empty() => old.topology() == c.topology(),
                        _ => false,
                    };
                    // The page's faces still fit the surface: keep them, unless the
                    // last projection found them leaving it already.
                    if same && self.off_share <= self.options.max_off / 4.0 {
                        return;
                    }
                }
                self.remesh = false;
                self.off_share = 0.0;
                // A mesh made just now needs no topology check soon.
                self.checked_at = Instant::now();
                // The page's own mesh has the faces the page has.
                !shown
            }
        };
        self.note = c.is_empty().then(|| NO_SURFACE.to_string());
        if new_faces {
            self.topology += 1;
        }
        if new_faces {
            self.cursor = 0;
        }
        let resolution = match made {
            Made::Meshed { resolution, .. } => resolution,
            Made::Projected { .. } => self
                .carried
                .as_ref()
                .map_or(self.resolution, |c| c.resolution),
        };
        let topology = match (&self.carried, new_faces) {
            (Some(old), false) => old.topology,
            _ => None,
        };
        self.carried = Some(Carried {
            mesh: c,
            // (A refresh linearised at a later θ than it was made for is exact at neither.)
            exact_at: r.exact.then_some(r.theta),
            refresh_ms: r.ms,
            resolution,
            topology,
        });
        self.fresh = true;
        self.corrected = 0;
    }

    /// Keeps the remeshes near their target time: faces go with the square of the
    /// resolution, no coarser than `min_faces` allows.
    fn steer_resolution(&mut self, faces: usize, resolution: usize, ms: f64) {
        let o = self.options;
        let scale = (o.refresh_target.as_secs_f64() * 1e3 / ms.max(1.0))
            .sqrt()
            .clamp(0.8, 1.25);
        let lo = fewest_resolution(o, faces, resolution);
        self.resolution =
            ((self.resolution as f64 * scale).round() as usize).clamp(lo, o.resolutions.1);
    }

    /// A round-robin share of the vertices evaluated exactly at θ where they were
    /// carried (`positions`), and re-based there (a chord Newton step); its median
    /// `|f|` is the frame's measured error (returned). (Giving half of the share to
    /// the vertices found furthest off was tried: repeated every update, their
    /// chord steps with stale gradients walked them off the surface under load.)
    fn correct(&mut self, theta: &[f64], positions: &mut [[f32; 3]]) -> Option<f64> {
        let c = &mut self.carried.as_mut()?.mesh;
        let n = c.vertex_count();
        if n == 0 {
            return None;
        }
        let k = ((self.options.correct_budget.as_secs_f64() * 1e3 / self.per_value) as usize)
            .clamp(64.min(n), n);
        let idx: Vec<usize> = (self.cursor..self.cursor + k).map(|i| i % n).collect();
        self.cursor = (self.cursor + k) % n;
        let pts: Vec<[f32; 3]> = idx.iter().map(|&i| positions[i]).collect();
        let mut values = vec![0.0; pts.len()];
        let t = Instant::now();
        self.doc.sdf_at(theta).eval_batch(&pts, &mut values);
        self.per_value = (t.elapsed().as_secs_f64() * 1e3 / pts.len() as f64).max(1e-5);
        // (The rows are built above, one per index: it cannot refuse them.)
        let _ = c.correct(&idx, &pts, theta, &values);
        for &i in &idx {
            positions[i] = c.position(i, theta);
        }
        self.corrected += idx.len();
        median_abs(&values)
    }

    /// Asks the worker for the next refresh when it is idle: a remesh when the
    /// mesh cannot follow (or there is none), a topology check every
    /// `topology_check` (traced from `positions`, every `full_check_every`th over
    /// the whole domain), else a projection.
    fn ask(&mut self, theta: &[f64], positions: &[[f32; 3]]) {
        let o = self.options;
        // (A remesh the mesh needs does not wait, nor a refresh that is behind.)
        let behind = self.error.is_some_and(|e| e > o.error_bound * REST_UNDER);
        let rested = self.remesh || behind || self.rest_until.is_none_or(|t| Instant::now() >= t);
        if !rested || !self.refresher.idle() {
            return;
        }
        let n = self.carried.as_ref().map_or(0, |c| c.mesh.vertex_count());
        let check = self.checked_at.elapsed() >= o.topology_check;
        let ask = if n == 0 || self.remesh || check {
            let full = if n == 0 || self.remesh {
                false
            } else {
                self.checks += 1;
                self.checks.is_multiple_of(o.full_check_every.max(1))
            };
            Ask::Remesh {
                seeds: (n > 0 && !full).then(|| positions.to_vec()),
                resolution: self.resolution,
                check: check && n > 0 && !self.remesh,
            }
        } else {
            let c = self.carried.as_ref().expect("a mesh to project");
            Ask::Project(Box::new(c.mesh.clone()))
        };
        if check {
            self.checked_at = Instant::now();
        }
        // Made where θ will be when it is done (see `LiveOptions::refresh_lead`); a
        // projection onto the surface the mesh is exact on already is no refresh.
        let lead = o.refresh_lead * self.refresh_ms * 1e-3;
        let at = self.trend.ahead(theta, lead);
        let exact_there = self
            .carried
            .as_ref()
            .is_some_and(|c| c.exact_at.as_deref() == Some(&at[..]));
        if matches!(ask, Ask::Project(_)) && exact_there {
            return;
        }
        self.refresher.offer(&at, ask);
    }
}

impl Preview for MeshPreview<'_> {
    fn frame(&mut self, theta: &[f64], _solve_ms: f64) -> crate::Result<Option<Frame>> {
        self.trend.update(Instant::now(), theta);
        self.take_refresh();
        let Some(cur) = self.carried.as_ref() else {
            return Ok(None);
        };
        let n = cur.mesh.vertex_count();
        let moved = self.shown.as_deref() != Some(theta);
        if moved {
            self.corrected = 0;
        }
        if !moved && !self.fresh && self.corrected >= n {
            return Ok(None);
        }
        let t = Instant::now();
        let exact = self.fresh && cur.exact_at.as_deref() == Some(theta);
        let (positions, error) = if exact {
            self.corrected = n;
            let positions = cur.mesh.linearised_at().to_vec();
            // The refresh's own residual, on a sample of its vertices.
            let sample: Vec<[f32; 3]> = positions
                .iter()
                .step_by((n / 512).max(1))
                .copied()
                .collect();
            let mut values = vec![0.0; sample.len()];
            self.doc.sdf_at(theta).eval_batch(&sample, &mut values);
            (positions, median_abs(&values))
        } else {
            let mut positions = cur.mesh.positions(theta);
            let error = self.correct(theta, &mut positions);
            (positions, error)
        };
        self.error = error;
        self.ask(theta, &positions);
        let cur = self.carried.as_ref().expect("carried above");
        let picture = if self.sent_topology != Some(self.topology) {
            self.sent_topology = Some(self.topology);
            Picture::Mesh(cur.mesh.mesh(positions))
        } else {
            Picture::Positions(positions)
        };
        let bound = self.options.error_bound;
        let note = match error {
            Some(e) if !exact && e > bound => Some(format!(
                "this preview is about {e:.4} off the surface (more than {bound}): the exact refresh is behind"
            )),
            _ => self.note.clone(),
        };
        let mut frame = frame_of(
            theta,
            cur.resolution,
            picture,
            (n, cur.mesh.faces.len()),
            note,
            t,
        );
        frame.kind = if exact {
            FrameKind::Exact
        } else {
            FrameKind::Advected
        };
        frame.error = error;
        frame.refresh_ms = Some(cur.refresh_ms);
        self.fresh = false;
        Ok(Some(frame))
    }
    fn shown(&mut self, theta: &[f64]) {
        self.refresher.shown(theta);
        self.shown = Some(theta.to_vec());
    }
}

/// The coarsest resolution (in [`LiveOptions::resolutions`]) at which a mesh like
/// one of `faces` faces at `resolution` keeps [`LiveOptions::min_faces`]: faces
/// go with the square of the resolution.
fn fewest_resolution(o: &LiveOptions, faces: usize, resolution: usize) -> usize {
    let fewest =
        (resolution as f64 * (o.min_faces as f64 / faces.max(1) as f64).sqrt()).ceil() as usize;
    fewest.clamp(o.resolutions.0, o.resolutions.1)
}

pub(super) fn image_at(sdf: &dyn idrag_render::Sdf, size: u32) -> crate::Result<Vec<u8>> {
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
pub(super) fn mesh_frame(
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

#[cfg(test)]
mod tests {
    use super::ThetaTrend;
    use std::time::{Duration, Instant};

    /// θ moving at a constant velocity is predicted ahead along it; once θ rests,
    /// the prediction comes back to θ within a few frames.
    #[test]
    fn a_trend_predicts_a_steady_drag_and_forgets_a_resting_one() {
        let start = Instant::now();
        let v = [2.0, -1.0];
        let at = |ms: u64| v.map(|v| v * ms as f64 * 1e-3);
        let mut trend = ThetaTrend::new(Some(&at(0)));
        for frame in 1..=6 {
            trend.update(start + Duration::from_millis(28 * frame), &at(28 * frame));
        }
        let now = at(28 * 6);
        let ahead = trend.ahead(&now, 0.1);
        for k in 0..2 {
            assert!((ahead[k] - (now[k] + 0.1 * v[k])).abs() < 1e-6, "{ahead:?}");
        }
        // (Calls within a millisecond leave the velocity alone.)
        trend.update(start + Duration::from_micros(28 * 6_000 + 100), &[9.0, 9.0]);
        assert!((trend.ahead(&now, 0.1)[0] - ahead[0]).abs() < 1e-12);
        for frame in 7..=12 {
            trend.update(start + Duration::from_millis(28 * frame), &now);
        }
        let rested = trend.ahead(&now, 0.1);
        for k in 0..2 {
            assert!(
                (rested[k] - now[k]).abs() < 0.1 * v[k].abs() / 32.0,
                "{rested:?}"
            );
        }
        // Without a velocity yet, θ itself.
        assert_eq!(ThetaTrend::new(None).ahead(&now, 0.1), now.to_vec());
    }
}
