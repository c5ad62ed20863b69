//! The precompute's progress on a terminal: an indicatif bar per stage
//! (the core reports through `driving::progress::Progress`).

use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};

use crate::driving::progress::Progress;

#[derive(Default)]
pub struct TerminalBar {
    bar: Mutex<Option<ProgressBar>>,
}

impl Progress for TerminalBar {
    fn begin(&self, stage: &'static str, total: usize) {
        let bar = ProgressBar::new(total as u64);
        bar.set_style(
            ProgressStyle::with_template("{msg:>22} [{bar:40}] {pos}/{len} ({eta} left)")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_message(stage);
        *self.bar.lock().expect("not poisoned") = Some(bar);
    }

    fn advance(&self) {
        if let Some(bar) = self.bar.lock().expect("not poisoned").as_ref() {
            bar.inc(1);
        }
    }

    fn end(&self) {
        if let Some(bar) = self.bar.lock().expect("not poisoned").take() {
            bar.finish_and_clear();
        }
    }
}
