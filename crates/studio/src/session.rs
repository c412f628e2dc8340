//! A session: one user's edit history of the opened model, and the edit running
//! for it. Edits form a linear history with a cursor (undo moves it back, redo
//! forward, a new edit drops what was undone); each entry keeps the state it
//! started from, the edit file, and its result, so that it can be exported and
//! replayed by `idrag edit`.

use crate::jobs::{Job, JobState};
use idrag_drag::{EditResult, EditSpec, Report, Start};
use std::collections::BTreeMap;

/// The result of one run of the solver.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub theta: Vec<f64>,
    pub report: Report,
}

impl From<EditResult> for Outcome {
    fn from(r: EditResult) -> Outcome {
        Outcome {
            theta: r.theta,
            report: r.report,
        }
    }
}

/// One applied edit.
#[derive(Clone, Debug)]
pub struct Entry {
    pub start: Vec<f64>,
    pub spec: EditSpec,
    pub ours: Outcome,
    /// The level-set-only result of the same drag, once asked for.
    pub baseline: Option<Outcome>,
}

/// The mesh a page has: as it decoded it (vertices and normals quantised), the
/// token it names it by (`GET live/frames?mesh=`), and its bytes (what a live
/// stream sends a page that does not have it).
#[derive(Clone)]
pub struct PageMesh {
    pub shown: std::sync::Arc<crate::live::ShownMesh>,
    pub token: u64,
    pub bytes: std::sync::Arc<Vec<u8>>,
}

/// A token no page mesh had before.
pub fn new_token() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static TOKENS: AtomicU64 = AtomicU64::new(1);
    TOKENS.fetch_add(1, Ordering::Relaxed)
}

/// One user's history.
pub struct Session {
    pub theta0: Vec<f64>,
    pub entries: Vec<Entry>,
    /// `entries[..cursor]` are applied.
    pub cursor: usize,
    pub job: Option<Job>,
    pub last_used: std::time::Instant,
    /// The last exact mesh the page has at the page's resolution (fetched, or a
    /// drag's final surface): a live drag from its θ starts from it.
    pub shown: Option<PageMesh>,
    /// The live streams open on this session.
    pub(crate) streams: crate::live_job::OpenStreams,
}

impl Session {
    pub fn new(theta0: Vec<f64>) -> Session {
        Session {
            theta0,
            entries: Vec::new(),
            cursor: 0,
            job: None,
            last_used: std::time::Instant::now(),
            shown: None,
            streams: Default::default(),
        }
    }

    /// `mesh`, exact at θ, is what the page shows now, as it decoded `bytes`
    /// (`crate::surface`'s layout): a live drag from θ starts from it, linearised on a
    /// thread of its own behind the caller; the page names it by `token`
    /// ([`new_token`]).
    pub fn show(
        &mut self,
        doc: &std::sync::Arc<dyn crate::Document>,
        token: u64,
        theta: Vec<f64>,
        mesh: idrag_mesh::Mesh,
        bytes: std::sync::Arc<Vec<u8>>,
    ) {
        let shown = crate::live::ShownMesh::new(theta, mesh);
        self.shown = Some(PageMesh {
            shown: shown.clone(),
            token,
            bytes,
        });
        let doc = doc.clone();
        std::thread::spawn(move || shown.linearise(doc.editable(), &Default::default()));
    }

    /// The exact mesh the page has at θ, if that is the last it got.
    pub fn shown_mesh(&self, theta: &[f64]) -> Option<PageMesh> {
        self.shown
            .as_ref()
            .filter(|s| s.shown.theta == theta)
            .cloned()
    }

    /// The entry whose result is shown, if any edit is applied.
    pub fn current(&self) -> Option<&Entry> {
        self.cursor.checked_sub(1).map(|i| &self.entries[i])
    }

    /// θ after the applied edits.
    pub fn theta(&self) -> &[f64] {
        self.current().map_or(&self.theta0, |e| &e.ours.theta)
    }

    pub fn running(&self) -> bool {
        self.job.as_ref().is_some_and(|j| {
            j.status
                .lock()
                .map(|s| s.state == JobState::Running)
                .unwrap_or(false)
        })
    }

    /// Applies a new edit: what was undone is dropped.
    pub fn push(&mut self, entry: Entry) {
        self.entries.truncate(self.cursor);
        self.entries.push(entry);
        self.cursor = self.entries.len();
    }

    pub fn undo(&mut self) -> bool {
        let can = self.cursor > 0;
        self.cursor -= usize::from(can);
        can
    }

    pub fn redo(&mut self) -> bool {
        let can = self.cursor < self.entries.len();
        self.cursor += usize::from(can);
        can
    }

    /// Back to the model as opened; the history stays for redo.
    pub fn reset(&mut self) {
        self.cursor = 0;
    }
}

/// The current entry's edit as an edit file that `idrag edit` replays: its
/// constraints and solver settings, and the state it started from.
pub fn export_spec(entry: &Entry, names: &[String], procedural: bool) -> EditSpec {
    let mut spec = entry.spec.clone();
    spec.start = Some(if procedural {
        Start::Params {
            params: names
                .iter()
                .cloned()
                .zip(entry.start.iter().copied())
                .collect::<BTreeMap<_, _>>(),
        }
    } else {
        Start::Latent {
            latent: entry.start.clone(),
        }
    });
    spec
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_drag::StopReason;

    fn entry(theta: f64) -> Entry {
        let report = fake_report(theta);
        Entry {
            start: vec![theta - 1.0],
            spec: EditSpec::from_json(r#"{"constraints": []}"#).unwrap(),
            ours: Outcome {
                theta: vec![theta],
                report,
            },
            baseline: None,
        }
    }

    fn fake_report(theta: f64) -> Report {
        Report {
            field: "test".into(),
            baseline: false,
            method: "lm",
            metric: None,
            parameter_names: vec!["a".into()],
            theta0: vec![theta - 1.0],
            theta: vec![theta],
            frozen: vec![],
            energy_before: 1.0,
            energy_after: 0.0,
            iterations: 1,
            steps: 1,
            stop_reason: StopReason::Iterations,
            stop_tolerance: None,
            path: "kernel",
            precision: "f64",
            seconds: 0.0,
            notes: vec![],
            constraints: vec![],
            energy_trace: vec![],
            energy_trace_every: 10,
        }
    }

    #[test]
    fn undo_redo_and_a_new_edit_after_undo() {
        let mut s = Session::new(vec![0.0]);
        assert!(!s.undo());
        s.push(entry(1.0));
        s.push(entry(2.0));
        assert_eq!(s.theta(), &[2.0]);
        assert!(s.undo());
        assert_eq!(s.theta(), &[1.0]);
        assert!(s.redo());
        assert!(!s.redo());
        assert_eq!(s.theta(), &[2.0]);
        s.undo();
        s.push(entry(3.0)); // drops the undone edit 2
        assert_eq!(s.entries.len(), 2);
        assert!(!s.redo());
        assert_eq!(s.theta(), &[3.0]);
        s.reset();
        assert_eq!(s.theta(), &[0.0]);
        assert!(s.redo());
        assert_eq!(s.theta(), &[1.0]);
    }

    #[test]
    fn an_exported_edit_names_where_it_started() {
        let e = entry(2.0);
        let p = export_spec(&e, &["a".into()], true);
        assert_eq!(
            p.start,
            Some(Start::Params {
                params: [("a".to_string(), 1.0)].into()
            })
        );
        let text = serde_json::to_string(&p).unwrap();
        assert_eq!(EditSpec::from_json(&text).unwrap(), p, "round trip");
        let z = export_spec(&e, &["z0".into()], false);
        assert_eq!(z.start, Some(Start::Latent { latent: vec![1.0] }));
    }
}
