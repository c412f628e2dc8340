//! The job lifecycle: an edit (or a baseline, or a live drag) runs on its own
//! thread while the page polls its [`JobStatus`]; at most [`MAX_JOBS`] run at once
//! across sessions, each holding a [`JobSlot`]. A job that ends applies its result
//! to the session's history, or records why it failed.

use crate::document::Document;
use crate::error::{ApiError, ApiResult, lock};
use crate::session::{Entry, Outcome, Session};
use idrag_app::AppError;
use idrag_drag::{EditSpec, Method, SolveOptions, StopReason};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Edits solved at once across all sessions ([`idrag_limits::STUDIO_JOBS`]); more is a 503.
pub(crate) const MAX_JOBS: usize = idrag_limits::STUDIO_JOBS.max as usize;
/// The most solver iterations (× steps) one edit may ask for.
pub const MAX_ITERATIONS: usize = idrag_limits::STUDIO_ITERATIONS.max as usize;
const MAX_CONSTRAINTS: usize = idrag_limits::STUDIO_CONSTRAINTS.max as usize;

/// What a job is computing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// A new edit (and, if asked, its baseline).
    Edit,
    /// The baseline of the current entry.
    Baseline,
    /// A drag the mouse steers (`POST live`), solved as one edit on release.
    Live,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    Running,
    Done,
    Failed,
    Cancelled,
}

/// Which part of a job is running.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The full method's solve.
    Ours,
    /// The level-set-only baseline's solve.
    Baseline,
    /// A live drag the mouse steers (the solve after release is [`Phase::Ours`]).
    Live,
}

/// A job's progress, as the page polls it.
#[derive(Clone, Debug, Serialize)]
pub struct JobStatus {
    pub id: u64,
    pub kind: JobKind,
    pub state: JobState,
    pub phase: Phase,
    pub iteration: usize,
    pub total: usize,
    pub energy: Option<f64>,
    pub error: Option<String>,
}

/// The running (or last) job of a session.
pub struct Job {
    pub status: Arc<Mutex<JobStatus>>,
    pub cancel: Arc<AtomicBool>,
    /// A live drag's channel to the page (targets in, surfaces out).
    pub live: Option<Arc<crate::stream::LiveChannel>>,
}

/// The studio's jobs: fresh ids and the count of those running.
#[derive(Default)]
pub(crate) struct Jobs {
    next: AtomicU64,
    running: Arc<AtomicUsize>,
}

/// A slot among the [`MAX_JOBS`] running jobs, given back when the job ends (also
/// when it panics).
pub(crate) struct JobSlot(Arc<AtomicUsize>);

impl Drop for JobSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Jobs {
    /// A running job's status before its first iteration, with a fresh id.
    pub(crate) fn status(&self, kind: JobKind, total: usize) -> JobStatus {
        JobStatus {
            id: self.next.fetch_add(1, Ordering::Relaxed) + 1,
            kind,
            state: JobState::Running,
            phase: match kind {
                JobKind::Edit => Phase::Ours,
                JobKind::Baseline => Phase::Baseline,
                JobKind::Live => Phase::Live,
            },
            iteration: 0,
            total,
            energy: None,
            error: None,
        }
    }

    /// One of the [`MAX_JOBS`] slots, or a 503.
    pub(crate) fn slot(&self) -> ApiResult<JobSlot> {
        self.running
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < MAX_JOBS).then_some(n + 1)
            })
            .map(|_| JobSlot(self.running.clone()))
            .map_err(|_| {
                ApiError::busy(format!(
                    "{MAX_JOBS} edits are running in the studio, the most it solves at once; try again when one has finished"
                ))
            })
    }

    /// Starts a job on its own thread: `work` runs (a panic in it fails the job
    /// rather than leave the session waiting forever), what it finished is applied to
    /// the session, then `ended` hears the final status. The session must have no
    /// job running; a 503 when [`MAX_JOBS`] jobs are running already.
    pub(crate) fn spawn(
        &self,
        session: &Arc<Mutex<Session>>,
        s: &mut Session,
        job: NewJob,
        work: impl FnOnce(&JobContext) -> Result<Option<Finished>, AppError> + Send + 'static,
        ended: impl FnOnce(&JobStatus) + Send + 'static,
    ) -> ApiResult<JobStatus> {
        let slot = self.slot()?;
        let ctx = JobContext {
            status: Arc::new(Mutex::new(self.status(job.kind, job.total))),
            cancel: job.cancel,
        };
        s.job = Some(Job {
            status: ctx.status.clone(),
            cancel: ctx.cancel.clone(),
            live: job.live,
        });
        let first = lock(&ctx.status).clone();
        let session = session.clone();
        std::thread::spawn(move || {
            let _slot = slot;
            let finished = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&ctx)))
                .unwrap_or_else(|_| Err(AppError::Internal("the job".into())));
            // The job's last event goes out before its state stops reading
            // `running`: whoever sees it ended finds the last event there.
            let last = finish(&session, &ctx, finished);
            ended(&last);
            *lock(&ctx.status) = last;
        });
        Ok(first)
    }

    /// Starts an edit or baseline job ([`solve_task`]).
    pub(crate) fn start(
        &self,
        doc: &Arc<dyn Document>,
        session: &Arc<Mutex<Session>>,
        s: &mut Session,
        kind: JobKind,
        task: Task,
    ) -> ApiResult<JobStatus> {
        let job = NewJob {
            kind,
            total: task.spec.solver.iterations() * task.spec.solver.steps,
            cancel: Arc::default(),
            live: None,
        };
        let doc = doc.clone();
        self.spawn(
            session,
            s,
            job,
            move |ctx| solve_task(doc.as_ref(), ctx, kind, task),
            |_| {},
        )
    }
}

/// What [`Jobs::spawn`] starts: its kind, planned iterations, cancel flag (shared
/// with a live drag's control) and a live drag's channel.
pub(crate) struct NewJob {
    pub(crate) kind: JobKind,
    pub(crate) total: usize,
    pub(crate) cancel: Arc<AtomicBool>,
    pub(crate) live: Option<Arc<crate::stream::LiveChannel>>,
}

/// What a running job sees: its status (which it updates) and its cancel flag.
pub(crate) struct JobContext {
    pub(crate) status: Arc<Mutex<JobStatus>>,
    pub(crate) cancel: Arc<AtomicBool>,
}

impl JobContext {
    pub(crate) fn phase(&self, phase: Phase) {
        lock(&self.status).phase = phase;
    }
    /// Iteration `i` of `n` at energy `e`.
    pub(crate) fn progress(&self, i: usize, n: usize, e: f64) {
        let mut st = lock(&self.status);
        st.iteration = i;
        st.total = n;
        st.energy = Some(e);
    }
    /// One solve of `spec` from `start` by `method`, reporting progress and stopping
    /// at the cancel flag; `None` when cancelled.
    pub(crate) fn solve(
        &self,
        doc: &dyn Document,
        start: &[f64],
        spec: &EditSpec,
        method: Method,
    ) -> Result<Option<Outcome>, AppError> {
        self.phase(match method {
            Method::Baseline => Phase::Baseline,
            Method::Full => Phase::Ours,
        });
        let mut progress = |i: usize, n: usize, e: f64| {
            if i.is_multiple_of(5) {
                self.progress(i, n, e);
            }
        };
        let options = SolveOptions {
            method,
            progress: Some(&mut progress),
            cancel: Some(&self.cancel),
        };
        let r = doc.solve(start, spec, options)?;
        Ok((r.report.stop_reason != StopReason::Cancelled).then(|| r.into()))
    }
}

/// An edit a page may run: no `start` of its own, a sane number of constraints
/// and iterations.
pub(crate) fn checked_spec(spec: EditSpec) -> ApiResult<EditSpec> {
    if spec.start.is_some() {
        return Err(ApiError::bad(
            "`spec.start` is set by the studio (the edit starts at the shape shown)",
        ));
    }
    if spec.constraints.is_empty() || spec.constraints.len() > MAX_CONSTRAINTS {
        return Err(ApiError::bad(format!(
            "an edit needs 1..={MAX_CONSTRAINTS} constraints, not {}",
            spec.constraints.len()
        )));
    }
    if spec.solver.iterations().saturating_mul(spec.solver.steps) > MAX_ITERATIONS {
        return Err(ApiError::bad(format!(
            "iterations × steps must be at most {MAX_ITERATIONS}"
        )));
    }
    Ok(spec)
}

/// What a job solves: an edit file from a state (with the level-set-only
/// baseline of the same drag when asked for).
pub(crate) struct Task {
    pub(crate) start: Vec<f64>,
    pub(crate) spec: EditSpec,
    pub(crate) with_baseline: bool,
}

/// What a job that ran to the end adds to the session.
pub(crate) enum Finished {
    /// A new entry, with its baseline if one was asked for and not cancelled.
    Edit(Box<Entry>),
    /// The baseline of the current entry.
    Baseline(Box<Outcome>),
}

/// The job's solves; `None` when cancelled.
pub(crate) fn solve_task(
    doc: &dyn Document,
    ctx: &JobContext,
    kind: JobKind,
    task: Task,
) -> Result<Option<Finished>, AppError> {
    let solve = |method| ctx.solve(doc, &task.start, &task.spec, method);
    match kind {
        JobKind::Edit | JobKind::Live => {
            let Some(ours) = solve(Method::Full)? else {
                return Ok(None);
            };
            // A cancelled baseline still leaves the edit itself applied.
            let baseline = if task.with_baseline {
                solve(Method::Baseline)?
            } else {
                None
            };
            Ok(Some(Finished::Edit(Box::new(Entry {
                start: task.start,
                spec: task.spec,
                ours,
                baseline,
            }))))
        }
        JobKind::Baseline => Ok(solve(Method::Baseline)?.map(|b| Finished::Baseline(Box::new(b)))),
    }
}

/// Files a finished job's result in its session and returns its final status (which
/// the caller publishes).
fn finish(
    session: &Mutex<Session>,
    ctx: &JobContext,
    finished: Result<Option<Finished>, AppError>,
) -> JobStatus {
    let mut s = lock(session);
    let mut st = lock(&ctx.status).clone();
    match finished {
        Err(e) => {
            st.state = JobState::Failed;
            st.error = Some(e.to_string());
        }
        Ok(None) => st.state = JobState::Cancelled,
        Ok(Some(f)) => {
            match f {
                Finished::Edit(entry) => s.push(*entry),
                Finished::Baseline(b) => {
                    if let Some(i) = s.cursor.checked_sub(1) {
                        s.entries[i].baseline = Some(*b);
                    }
                }
            }
            // A cancel that came after the result existed changes nothing: the
            // edit is in the history, so the job says so (and a live drag's stream
            // sends its surface).
            st.state = JobState::Done;
        }
    }
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::document::ModelDocument;

    fn circle() -> Arc<dyn Document> {
        let source = idrag_app::ModelSource {
            model: "circle".into(),
            params: vec!["radius=0.3".into()],
            ..Default::default()
        };
        Arc::new(ModelDocument::open(&source).unwrap())
    }

    fn grow(iterations: usize) -> EditSpec {
        EditSpec::from_json(&format!(
            r#"{{"constraints": [{{"kind": "drag", "source": [0.3, 0.0], "target": [0.4, 0.0]}}],
                "solver": {{"method": "adam", "iterations": {iterations}, "learning_rate": 0.005}}}}"#
        ))
        .unwrap()
    }

    /// Runs an edit job on the circle to its end as the job's thread does, and
    /// returns the session and the job's last status.
    fn run(spec: EditSpec, with_baseline: bool) -> (Session, JobStatus, bool) {
        run_cancelled(spec, with_baseline, Cancel::Never)
    }

    /// When the job's cancel flag is set.
    #[derive(PartialEq)]
    enum Cancel {
        Never,
        BeforeTheSolve,
        AfterTheSolve,
    }

    fn run_cancelled(
        spec: EditSpec,
        with_baseline: bool,
        cancel: Cancel,
    ) -> (Session, JobStatus, bool) {
        let (doc, jobs) = (circle(), Jobs::default());
        let session = Mutex::new(Session::new(doc.theta0()));
        let ctx = JobContext {
            status: Arc::new(Mutex::new(jobs.status(JobKind::Edit, 0))),
            cancel: Arc::new(AtomicBool::new(cancel == Cancel::BeforeTheSolve)),
        };
        let task = Task {
            start: doc.theta0(),
            spec,
            with_baseline,
        };
        let found = solve_task(doc.as_ref(), &ctx, JobKind::Edit, task);
        let typed = matches!(found, Err(AppError::Drag(_)));
        if cancel == Cancel::AfterTheSolve {
            ctx.cancel.store(true, Ordering::Relaxed);
        }
        let st = finish(&session, &ctx, found);
        (session.into_inner().unwrap(), st, typed)
    }

    #[test]
    fn a_finished_edit_and_its_baseline_enter_the_history() {
        let (s, st, _) = run(grow(300), true);
        assert_eq!(st.state, JobState::Done, "{:?}", st.error);
        let entry = s.current().expect("the edit is applied");
        assert!(entry.baseline.is_some());
        // The dragged point (radius + cx, 0) reached 0.4.
        let th = s.theta();
        assert!((th[0] + th[1] - 0.4).abs() < 0.01, "{th:?}");
    }

    #[test]
    fn a_cancel_before_the_result_leaves_the_history_and_one_after_it_reports_done() {
        let (s, st, _) = run_cancelled(grow(300), false, Cancel::BeforeTheSolve);
        assert_eq!(st.state, JobState::Cancelled);
        assert!(
            s.current().is_none() && s.entries.is_empty(),
            "nothing entered the history"
        );
        // The result existed when the cancel came: it is in the history, and the job
        // says so rather than "cancelled".
        let (s, st, _) = run_cancelled(grow(300), false, Cancel::AfterTheSolve);
        assert_eq!(st.state, JobState::Done);
        assert!(s.current().is_some() && s.cursor == 1);
    }

    #[test]
    fn a_failed_solve_is_recorded_and_leaves_the_history_alone() {
        // The source is far from the circle: the edit's check refuses it.
        let mut spec = grow(10);
        if let idrag_drag::ConstraintSpec::Drag { source, .. } = &mut spec.constraints[0] {
            *source = vec![0.9, 0.9];
        }
        let (s, st, typed) = run(spec, false);
        assert!(typed, "the solver's error keeps its type");
        assert_eq!(st.state, JobState::Failed);
        assert!(st.error.as_deref().unwrap().contains("edit file"));
        assert!(s.current().is_none());
    }

    #[test]
    fn jobs_beyond_the_limit_wait_for_a_slot() {
        let jobs = Jobs::default();
        let held: Vec<JobSlot> = (0..MAX_JOBS).map(|_| jobs.slot().ok().unwrap()).collect();
        let busy = jobs.slot().map(|_| ()).unwrap_err();
        assert_eq!(busy.status, axum::http::StatusCode::SERVICE_UNAVAILABLE);
        drop(held);
        assert!(jobs.slot().is_ok());
        let (a, b) = (jobs.status(JobKind::Edit, 1), jobs.status(JobKind::Live, 1));
        assert!(b.id > a.id && b.phase == Phase::Live);
    }
}
