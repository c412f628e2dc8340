//! Progress bars for long work (sampling, meshing, training).

use indicatif::{ProgressBar, ProgressStyle};

/// A bar of `len` steps with a message; hidden when stderr is not a terminal.
pub fn bar(len: u64, msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template(
            "{msg:>12} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta}) {per_sec}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

/// A spinner with a message, for work of unknown length; hidden when stderr is not a
/// terminal.
pub fn spinner(msg: &str) -> ProgressBar {
    let pb = ProgressBar::new_spinner();
    pb.set_style(
        ProgressStyle::with_template("{spinner} {msg} {elapsed_precise}").expect("static template"),
    );
    pb.set_message(msg.to_string());
    pb
}

/// One bar at a time, replaced when the work it counts changes (baseline, then
/// ours; the training set, then the held-out shapes); cleared when dropped.
#[derive(Default)]
pub struct Bars(Option<(String, ProgressBar)>);

impl Bars {
    /// The bar of `key`, at `done` of `of`.
    pub fn at(&mut self, key: &str, done: usize, of: usize) -> &ProgressBar {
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
