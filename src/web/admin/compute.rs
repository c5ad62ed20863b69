//! The admin side's computations (the live analysis, the plots) off the
//! async workers: each runs on tokio's blocking threads, a bounded number
//! at once, and its request waits for it only within a time limit below
//! the request timeout. An async worker busy computing serves no one else,
//! and a timer cannot fire on a worker that never yields: that is how one
//! planner request used to hold a worker for minutes past the 30 s timeout
//! while participants' pages waited behind it.

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::Semaphore;
use tokio::time::Instant;

use super::super::error::WebError;

/// Where the admin side's computations run.
pub struct Compute {
    permits: Arc<Semaphore>,
    limit: Duration,
}

impl Compute {
    /// At most `parallel` computations at once (at least one); a request
    /// waits at most `limit` for its turn and its result together.
    pub fn new(parallel: usize, limit: Duration) -> Compute {
        Compute {
            permits: Arc::new(Semaphore::new(parallel.max(1))),
            limit,
        }
    }

    /// One computation per core but one, which the participants keep
    /// (one on a machine of one or two cores), within nine tenths of the
    /// request timeout: the refusal then leaves as JSON before the
    /// timeout's bare 408.
    pub fn for_server(request_timeout: Duration) -> Compute {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Compute::new(cores.saturating_sub(1), request_timeout.mul_f64(0.9))
    }

    /// Runs `f` on a blocking thread once a permit is free. Past the limit
    /// the request is answered [`WebError::TookTooLong`] (503); a
    /// computation already started still finishes, keeping its permit until
    /// then, so that late ones cannot pile up on the cores.
    pub async fn run<T: Send + 'static>(
        &self,
        what: &'static str,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, WebError> {
        let deadline = Instant::now() + self.limit;
        let too_long = || WebError::TookTooLong {
            what,
            seconds: self.limit.as_secs_f64().ceil() as u64,
        };
        let permit = tokio::time::timeout_at(deadline, self.permits.clone().acquire_owned())
            .await
            .map_err(|_| too_long())?
            .map_err(anyhow::Error::from)?;
        let task = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            f()
        });
        match tokio::time::timeout_at(deadline, task).await {
            Ok(result) => Ok(result.map_err(|e| anyhow::anyhow!("{what} failed: {e}"))?),
            Err(_) => {
                tracing::warn!("{what} took longer than {:?}: answered 503", self.limit);
                Err(too_long())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_computation_past_the_limit_is_refused_and_holds_its_permit() {
        let compute = Compute::new(1, Duration::from_millis(50));
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let slow = compute.run("the slow one", move || {
            let _ = rx.recv_timeout(Duration::from_secs(10));
            1
        });
        assert!(matches!(
            slow.await,
            Err(WebError::TookTooLong {
                what: "the slow one",
                ..
            })
        ));
        // Its permit is still taken: the next one cannot start in time.
        assert!(matches!(
            compute.run("the next", || 2).await,
            Err(WebError::TookTooLong { .. })
        ));
        tx.send(()).unwrap();
        // Released once the slow one ends.
        let mut got = None;
        for _ in 0..100 {
            if let Ok(v) = compute.run("the next", || 2).await {
                got = Some(v);
                break;
            }
        }
        assert_eq!(got, Some(2));
    }

    #[tokio::test]
    async fn a_panicking_computation_is_an_internal_error() {
        let compute = Compute::new(1, Duration::from_secs(5));
        let r = compute
            .run("the analysis", || -> u8 { panic!("boom") })
            .await;
        assert!(matches!(r, Err(WebError::Internal(_))), "{r:?}");
        assert_eq!(compute.run("again", || 3).await.unwrap(), 3);
    }
}
