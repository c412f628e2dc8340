//! Progress for long work (sampling, meshing, training, fitting, edits): a bar on a
//! terminal; when stderr is a log file or a pipe, a plain line every few seconds
//! (done/total, rate, elapsed, ETA) so a CI log or `2> log` shows the work moving.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Seconds between plain progress lines; `IDRAG_PROGRESS_SECONDS` changes it.
const PLAIN_EVERY: f64 = 5.0;

/// The longest gap between plain progress lines: a day (a larger one would overflow
/// the clock's arithmetic, and nobody waits longer for a line).
const PLAIN_AT_MOST: f64 = 86_400.0;

/// Seconds between plain progress lines from `IDRAG_PROGRESS_SECONDS`, and the
/// warning for a value that is not used as given (not a number, not positive, or
/// past [`PLAIN_AT_MOST`], which is used instead).
fn plain_every(var: Option<&str>) -> (f64, Option<String>) {
    let Some(text) = var else {
        return (PLAIN_EVERY, None);
    };
    match text.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s <= PLAIN_AT_MOST => (s, None),
        Ok(s) if s > PLAIN_AT_MOST => (
            PLAIN_AT_MOST,
            Some(format!(
                "IDRAG_PROGRESS_SECONDS={text} is more than a day; a progress line comes every {PLAIN_AT_MOST} s"
            )),
        ),
        _ => (
            PLAIN_EVERY,
            Some(format!(
                "IDRAG_PROGRESS_SECONDS={text:?} is not a positive number of seconds; a progress line comes every {PLAIN_EVERY} s"
            )),
        ),
    }
}

/// A rate with the precision it deserves: `11752/s`, `48.3/s`, `0.42/s`.
pub fn rate(per_second: f64) -> String {
    match per_second.abs() {
        r if r >= 100.0 => format!("{per_second:.0}/s"),
        r if r >= 10.0 => format!("{per_second:.1}/s"),
        _ => format!("{per_second:.2}/s"),
    }
}

/// A bar on a terminal, plain lines elsewhere; the methods are indicatif's.
pub struct Progress {
    bar: ProgressBar,
    /// Stops the thread that prints plain lines (`None` on a terminal).
    plain: Option<Arc<AtomicBool>>,
}

impl Progress {
    fn new(bar: ProgressBar, label: &str) -> Progress {
        bar.set_message(label.to_string());
        if std::io::stderr().is_terminal() {
            return Progress { bar, plain: None };
        }
        let (every, warning) = plain_every(std::env::var("IDRAG_PROGRESS_SECONDS").ok().as_deref());
        if let Some(w) = warning {
            eprintln!("warning: {w}");
        }
        bar.set_draw_target(ProgressDrawTarget::hidden());
        let stop = Arc::new(AtomicBool::new(false));
        let (b, done, label) = (bar.clone(), stop.clone(), label.to_string());
        // A thread, so that a line comes every few seconds even while one long step
        // (one shape of `gen`) runs.
        std::thread::spawn(move || {
            let tick = Duration::from_millis(50);
            let mut next = Instant::now() + Duration::from_secs_f64(every);
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(tick);
                if Instant::now() >= next && !done.load(Ordering::Relaxed) {
                    eprintln!("{}", plain_line(&b, &label));
                    next = Instant::now() + Duration::from_secs_f64(every);
                }
            }
        });
        Progress {
            bar,
            plain: Some(stop),
        }
    }

    pub fn set_position(&self, pos: u64) {
        self.bar.set_position(pos);
    }

    pub fn set_length(&self, len: u64) {
        self.bar.set_length(len);
    }

    pub fn set_message(&self, msg: String) {
        self.bar.set_message(msg);
    }

    pub fn tick(&self) {
        self.bar.tick();
    }

    /// A line above the bar (on a terminal) or in the log.
    pub fn println(&self, msg: String) {
        if self.plain.is_some() {
            eprintln!("{msg}");
        } else {
            self.bar.println(msg);
        }
    }

    pub fn finish_and_clear(&self) {
        if let Some(stop) = &self.plain {
            stop.store(true, Ordering::Relaxed);
        }
        self.bar.finish_and_clear();
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish_and_clear();
    }
}

/// `label (message): done/total, rate, elapsed, eta`.
fn plain_line(b: &ProgressBar, label: &str) -> String {
    let mut line = label.to_string();
    let message = b.message();
    if message != label {
        let _ = write!(line, " ({message})");
    }
    let (done, seconds) = (b.position(), b.elapsed().as_secs_f64());
    match b.length() {
        // The mean rate of the whole run: indicatif's recent-rate estimate decays
        // to zero while one long step runs.
        Some(len) if len > 0 && done > 0 => {
            let per_second = done as f64 / seconds.max(1e-9);
            let eta = len.saturating_sub(done) as f64 / per_second;
            let _ = write!(
                line,
                ": {done}/{len}, {}, {seconds:.0} s elapsed, eta {eta:.0} s",
                rate(per_second)
            );
        }
        Some(len) if len > 0 => {
            let _ = write!(line, ": 0/{len}, {seconds:.0} s elapsed");
        }
        _ => {
            let _ = write!(line, ": {seconds:.0} s elapsed");
        }
    }
    line
}

/// A bar of `len` steps with a message.
pub fn bar(len: u64, msg: &str) -> Progress {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>12} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta}) {rate}",
        )
        .expect("static template")
        .with_key("rate", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = w.write_str(&rate(s.per_sec()));
        })
        .progress_chars("=> "),
    );
    Progress::new(pb, msg)
}

/// A spinner with a message, for work of unknown length.
pub fn spinner(msg: &str) -> Progress {
    let pb = ProgressBar::new_spinner();
    pb.set_style(
        ProgressStyle::with_template("{spinner} {msg} {elapsed_precise}").expect("static template"),
    );
    Progress::new(pb, msg)
}

/// One bar at a time, replaced when the work it counts changes (baseline, then
/// ours; the training set, then the held-out shapes); cleared when dropped.
#[derive(Default)]
pub struct Bars(Option<(String, Progress)>);

impl Bars {
    /// The bar of `key`, at `done` of `of`.
    pub fn at(&mut self, key: &str, done: usize, of: usize) -> &Progress {
        if self.0.as_ref().is_some_and(|(k, _)| k != key) {
            self.clear();
        }
        let (_, b) = self
            .0
            .get_or_insert_with(|| (key.to_string(), bar(of as u64, key)));
        b.set_position(done as u64);
        b
    }

    fn clear(&mut self) {
        if let Some((_, b)) = self.0.take() {
            b.finish_and_clear();
        }
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        self.clear();
    }
}

/// A bar per edit (`method` names it: baseline, ours, editing) with the energy, for
/// [`idrag_app::bundle`]'s progress callbacks.
pub fn edit_progress() -> impl FnMut(&str, usize, usize, f64) {
    let mut bars = Bars::default();
    move |method: &str, i: usize, n: usize, e: f64| {
        if i.is_multiple_of(10) {
            bars.at(method, i, n).set_message(format!("E {e:.3e}"));
        }
    }
}

#[cfg(test)]
mod tests {
    /// Huge values panicked the progress thread (`Instant + Duration` overflow).
    #[test]
    fn progress_seconds_out_of_range_are_clamped_or_refused_with_a_warning() {
        assert_eq!(super::plain_every(None), (super::PLAIN_EVERY, None));
        assert_eq!(super::plain_every(Some("2.5")), (2.5, None));
        for huge in ["1e30", "1e19", "9.3e18", "18446744073709551616", "inf"] {
            let (s, w) = super::plain_every(Some(huge));
            assert!(s <= super::PLAIN_AT_MOST && w.is_some(), "{huge}");
            let _ = std::time::Instant::now() + std::time::Duration::from_secs_f64(s);
        }
        for bad in ["0", "-3", "nan", "soon", ""] {
            let (s, w) = super::plain_every(Some(bad));
            assert_eq!(s, super::PLAIN_EVERY, "{bad}");
            assert!(w.unwrap().contains("IDRAG_PROGRESS_SECONDS"), "{bad}");
        }
    }

    use super::rate;

    #[test]
    fn rates_have_sensible_precision() {
        assert_eq!(rate(11752.2194), "11752/s");
        assert_eq!(rate(48.345), "48.3/s");
        assert_eq!(rate(0.4172), "0.42/s");
    }
}
