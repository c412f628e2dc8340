//! A live drag on a thread of its own ([`LiveDrag`]): what a script (Python's
//! `model.live(spec)`) steers without a server. The loop is [`super::run_live`],
//! the one the studio runs; the newest frame is kept, so a reader that looks
//! rarely gets the newest surface, never a queue.

use super::{Frame, LiveControl, LiveEdit, LiveEnd, LiveOptions, Picture, Released};
use crate::{AppError, Editable, Result};
use idrag_drag::{ConstraintSpec, EditSpec, Method, SolveOptions};
use idrag_files::lock;
use idrag_mesh::Mesh;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// The newest surface of a live drag, drawable as it is.
#[derive(Clone, Debug)]
pub enum LiveSurface {
    /// 3D: the mesh at the frame's θ (carried, or exact).
    Mesh(Mesh),
    /// 2D: the field image.
    Image(image::RgbImage),
}

/// The newest frame with what it is drawn on.
#[derive(Default)]
struct Newest {
    frame: Option<Frame>,
    /// The faces of the last mesh frame (the carried frames after it move its
    /// vertices).
    faces: Vec<[u32; 3]>,
    frames: usize,
}

/// A live drag of one constraint of an edit, run on its own thread until
/// [`release`](Self::release) or [`cancel`](Self::cancel) (or being dropped,
/// which cancels it).
pub struct LiveDrag {
    control: Arc<LiveControl>,
    newest: Arc<Mutex<Newest>>,
    thread: Option<JoinHandle<Result<Option<Released>>>>,
    dim: usize,
    /// The target last asked for (where a release without one ends).
    target: Vec<f64>,
}

impl LiveDrag {
    /// Starts dragging constraint `drag` of `spec` (a drag, its target where the
    /// drag starts) on `model` from its θ, by `method`.
    pub fn start(
        model: Editable,
        spec: EditSpec,
        drag: usize,
        method: Method,
        options: LiveOptions,
    ) -> Result<LiveDrag> {
        let Some(ConstraintSpec::Drag { target, .. }) = spec.constraints.get(drag) else {
            return Err(AppError::Invalid(format!(
                "constraints[{drag}] is not a drag: a live drag moves the target of a `drag` constraint"
            )));
        };
        let target = target.clone();
        let start = model.theta();
        crate::with_field!(&model, f => idrag_drag::check(f, &spec))?;
        let control = Arc::new(LiveControl::default());
        let newest = Arc::new(Mutex::new(Newest::default()));
        let dim = model.dim();
        let thread = {
            let (control, newest) = (control.clone(), newest.clone());
            std::thread::Builder::new()
                .name("idrag-live".into())
                .spawn(move || {
                    let edit = LiveEdit {
                        start: &start,
                        spec: &spec,
                        drag,
                        method,
                        shown: None,
                    };
                    let end = super::run_live(&model, &edit, &control, &options, &mut |f| {
                        let mut n = lock(&newest);
                        if let Picture::Mesh(m) = &f.picture {
                            n.faces = m.faces.clone();
                        }
                        n.frames += 1;
                        n.frame = Some(f);
                    })?;
                    let LiveEnd::Released(at) = end else {
                        return Ok(None);
                    };
                    let options = SolveOptions {
                        method,
                        progress: None,
                        cancel: Some(control.cancel_flag()),
                    };
                    // (What this handle shows is the frame it returns.)
                    super::release(&model, &edit, at, options, &mut |_| {})
                })
                .map_err(|e| AppError::Internal(format!("the live drag's thread: {e}")))?
        };
        Ok(LiveDrag {
            control,
            newest,
            thread: Some(thread),
            dim,
            target,
        })
    }

    /// Moves the drag's target (the solver goes on from where it is).
    pub fn retarget(&mut self, target: Vec<f64>) -> Result<()> {
        super::check_target(self.dim, &target)?;
        self.target = target.clone();
        self.control.retarget(target);
        Ok(())
    }

    /// θ of the newest frame (`None` before the first frame).
    pub fn theta(&self) -> Option<Vec<f64>> {
        lock(&self.newest).frame.as_ref().map(|f| f.theta.clone())
    }

    /// The newest frame's surface and its θ (`None` before the first frame).
    pub fn latest(&self) -> Option<(LiveSurface, Vec<f64>)> {
        let n = lock(&self.newest);
        let f = n.frame.as_ref()?;
        let surface = match &f.picture {
            Picture::Mesh(m) => LiveSurface::Mesh(m.clone()),
            Picture::Positions(p) => LiveSurface::Mesh(Mesh {
                vertices: p.clone(),
                faces: n.faces.clone(),
                normals: None,
            }),
            Picture::Png(png) => LiveSurface::Image(image::load_from_memory(png).ok()?.to_rgb8()),
        };
        Some((surface, f.theta.clone()))
    }

    /// What the newest frame says of itself: its measured error (the median `|f|`
    /// of the vertices it evaluated) and its note (a preview off the surface by more
    /// than [`LiveOptions::error_bound`], no surface at θ, a failed refresh).
    pub fn remarks(&self) -> (Option<f64>, Option<String>) {
        let n = lock(&self.newest);
        n.frame
            .as_ref()
            .map_or((None, None), |f| (f.error, f.note.clone()))
    }

    /// Frames made so far.
    pub fn frames(&self) -> usize {
        lock(&self.newest).frames
    }

    /// Ends the drag at `target` (the last one asked for when `None`) and solves it
    /// as one edit from its start, as `idrag edit` replays it: the result with its
    /// exact surface (`None` when it was cancelled meanwhile).
    pub fn release(mut self, target: Option<Vec<f64>>) -> Result<Option<Released>> {
        let target = target.unwrap_or_else(|| self.target.clone());
        super::check_target(self.dim, &target)?;
        self.control.release(target);
        self.join()
    }

    /// Stops the drag; nothing is solved.
    pub fn cancel(mut self) -> Result<()> {
        self.control.cancel();
        self.join().map(|_| ())
    }

    fn join(&mut self) -> Result<Option<Released>> {
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(AppError::Internal("the live drag's thread panicked".into())),
            None => Ok(None),
        }
    }
}

impl Drop for LiveDrag {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.control.cancel();
            let _ = self.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::Picture;
    use super::*;
    use crate::source::{ModelSource, open_editable};

    fn table_drag(to: f64) -> (Editable, EditSpec) {
        let table = open_editable(&ModelSource {
            model: "table".into(),
            ..Default::default()
        })
        .unwrap();
        let spec = EditSpec::from_json(&format!(
            r#"{{"constraints": [{{"kind": "drag", "source": [0.0, 0.375, 0.0], "target": [0.0, {to}, 0.0]}}]}}"#
        ))
        .unwrap();
        (table, spec)
    }

    /// Dragging the procedural table's top up: frames come while the target moves,
    /// each a mesh whose vertices follow θ (the top rises), and the release solves
    /// the drag to its target as one edit.
    #[test]
    fn a_live_drag_on_its_own_thread_follows_its_target_and_releases_an_edit() {
        let (table, spec) = table_drag(0.375);
        let mut drag =
            LiveDrag::start(table, spec, 0, Method::Full, LiveOptions::default()).unwrap();
        let top = |drag: &LiveDrag| -> Option<f32> {
            let (LiveSurface::Mesh(m), _) = drag.latest()? else {
                panic!("a 3D model's frames are meshes")
            };
            assert!(
                !m.faces.is_empty()
                    && m.faces
                        .iter()
                        .flatten()
                        .all(|&i| (i as usize) < m.vertices.len())
            );
            m.vertices.iter().map(|v| v[1]).reduce(f32::max)
        };
        let waited = |drag: &LiveDrag, frames: usize| {
            for _ in 0..400 {
                if drag.frames() > frames {
                    return;
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            panic!("no frame within 4 s");
        };
        waited(&drag, 0);
        let first = top(&drag).unwrap();
        for k in 1..=20 {
            drag.retarget(vec![0.0, 0.375 + 0.002 * k as f64, 0.0])
                .unwrap();
            std::thread::sleep(std::time::Duration::from_millis(15));
        }
        let seen = drag.frames();
        std::thread::sleep(std::time::Duration::from_millis(200));
        waited(&drag, seen);
        let moved = top(&drag).unwrap();
        assert!(
            moved > first + 0.025,
            "the top rose from {first} to {moved}"
        );
        assert!(
            drag.retarget(vec![0.0, 0.4])
                .unwrap_err()
                .to_string()
                .contains("3 finite numbers")
        );
        let released = drag.release(None).unwrap().expect("not cancelled");
        let c = &released.result.report.constraints[0];
        assert!(
            c.residual < 1e-4 && (c.target[1] - 0.415).abs() < 1e-9,
            "{c:?}"
        );
        assert_eq!(released.frame.kind, super::super::FrameKind::Exact);
    }

    /// A carried frame off the surface by more than the bound says so (the bound
    /// set below any error a carry has; the default 0.003 is what `idrag bench
    /// live` holds frames to).
    #[test]
    fn a_preview_farther_off_the_surface_than_its_bound_says_so() {
        let (table, spec) = table_drag(0.375);
        let options = LiveOptions {
            error_bound: 1e-12,
            ..Default::default()
        };
        let mut drag = LiveDrag::start(table, spec, 0, Method::Full, options).unwrap();
        let mut said = None;
        for k in 1..=40 {
            drag.retarget(vec![0.0, 0.375 + 0.001 * k as f64, 0.0])
                .unwrap();
            std::thread::sleep(std::time::Duration::from_millis(15));
            if let (Some(e), Some(note)) = drag.remarks()
                && note.contains("off the surface")
            {
                said = Some((e, note));
            }
        }
        let (e, note) = said.expect("a carried frame said it is off the surface");
        assert!(e > 1e-12 && note.contains(&format!("{e:.4}")), "{e} {note}");
        drag.cancel().unwrap();
    }

    /// A drag that closes a torus's hole (the top of its tube raised with its
    /// bottom pinned, so that the tube grows past the centre circle): the live surface
    /// changes its topology as the exact one does, from a torus (one part, χ 0) to
    /// one closed surface (χ 2), while the mouse rests, and the release's too. A
    /// carry keeps its faces, so only a remesh can do it: a topology check's, or
    /// one after a projection left faces off the surface (with neither, the test
    /// fails: the frames stay χ 0).
    #[test]
    fn a_live_drag_that_closes_a_torus_hole_changes_the_surfaces_topology() {
        let open = || {
            open_editable(&ModelSource {
                model: "torus".into(),
                params: vec!["major=0.22".into(), "minor=0.15".into()],
                ..Default::default()
            })
            .unwrap()
        };
        let torus = open();
        let exact = |theta: &[f64]| {
            crate::bundle::surface(torus.sdf_at(theta).as_ref(), 96)
                .unwrap()
                .topology()
        };
        let before = exact(&torus.theta());
        assert_eq!((before.parts, before.euler), (1, 0));
        let top = [0.22, 0.15, 0.0];
        let spec = EditSpec::from_json(
            &serde_json::json!({"constraints": [
                {"kind": "drag", "source": top, "target": top},
                {"kind": "pin", "point": [0.22, -0.15, 0.0]}
            ]})
            .to_string(),
        )
        .unwrap();
        let mut drag =
            LiveDrag::start(open(), spec, 0, Method::Baseline, LiveOptions::default()).unwrap();
        for k in 1..=26 {
            drag.retarget(vec![top[0], top[1] + 0.01 * k as f64, top[2]])
                .unwrap();
            std::thread::sleep(std::time::Duration::from_millis(15));
        }
        let shown = |drag: &LiveDrag| {
            let (LiveSurface::Mesh(m), theta) = drag.latest().expect("a frame") else {
                panic!("a 3D model's frames are meshes")
            };
            (m.topology(), theta)
        };
        let mut seen = Vec::new();
        let closed = (0..100).find_map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(30));
            let (t, theta) = shown(&drag);
            let e = exact(&theta);
            seen.push((t.parts, t.euler, e.parts, e.euler, theta.clone()));
            ((t.parts, t.euler) == (1, 2) && t == e).then_some(theta)
        });
        let theta = closed.unwrap_or_else(|| {
            panic!(
                "the live surface stayed {:?}",
                &seen[seen.len().saturating_sub(3)..]
            )
        });
        let names = crate::with_field!(&torus, f => idrag_field::Field::theta_names(f));
        let minor = names.iter().position(|n| n == "minor").unwrap();
        assert!(
            theta[minor] > 0.22,
            "the tube grew past the centre circle: {theta:?}"
        );
        let released = drag.release(None).unwrap().expect("not cancelled");
        let Picture::Mesh(m) = &released.frame.picture else {
            panic!("a 3D release is a mesh")
        };
        let t = m.topology();
        assert_eq!((t.parts, t.euler), (1, 2));
    }

    /// A cancelled drag solves nothing; a constraint that is no drag is refused.
    #[test]
    fn a_cancelled_live_drag_ends_and_a_pin_cannot_be_dragged() {
        let (table, spec) = table_drag(0.375);
        let drag = LiveDrag::start(table, spec, 0, Method::Full, LiveOptions::default()).unwrap();
        drag.cancel().unwrap();
        let (table, _) = table_drag(0.375);
        let pin = EditSpec::from_json(
            r#"{"constraints": [{"kind": "pin", "point": [0.0, 0.375, 0.0]}]}"#,
        )
        .unwrap();
        let e = LiveDrag::start(table, pin, 0, Method::Full, LiveOptions::default())
            .err()
            .unwrap();
        assert!(e.to_string().contains("not a drag"), "{e}");
    }
}
