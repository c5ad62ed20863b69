//! How the precompute reports its progress: through an observer the caller
//! passes in (as argmin's observers do), so that the core draws nothing
//! itself. The command line attaches a terminal bar (`cli::progress`);
//! the server and the tests, log lines.

use std::sync::Mutex;

/// Receives a long computation's progress. `advance` is called from the
/// worker threads, once per unit done.
pub trait Progress: Sync {
    /// A stage of `total` units begins.
    fn begin(&self, stage: &'static str, total: usize);
    /// One more unit of the current stage is done.
    fn advance(&self);
    /// The current stage is over.
    fn end(&self);
}

/// Reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn begin(&self, _: &'static str, _: usize) {}
    fn advance(&self) {}
    fn end(&self) {}
}

/// A log line (tracing, info) every tenth of the way through a stage.
#[derive(Default)]
pub struct LogLines {
    state: Mutex<(&'static str, usize, usize)>,
}

impl Progress for LogLines {
    fn begin(&self, stage: &'static str, total: usize) {
        *self.state.lock().expect("not poisoned") = (stage, total, 0);
    }

    fn advance(&self) {
        let mut s = self.state.lock().expect("not poisoned");
        s.2 += 1;
        let (stage, total, done) = *s;
        let step = (total / 10).max(1);
        if done.is_multiple_of(step) || done == total {
            tracing::info!("{stage}: {done}/{total}");
        }
    }

    fn end(&self) {}
}
