//! The server's clock: every time it stores (arrivals, answers, the
//! in-progress cutoff and its watermark, admin sessions) is read here.
//! It is the wall clock read once, at start-up, then advanced by the
//! monotonic clock, so that the wall clock jumping back or forward while
//! the server runs (a bad NTP step, a VM restored from a snapshot) changes
//! no duration: an in-progress participant still expires 30 minutes after
//! their last answer, a session still lasts its hours, and the stored
//! times still increase. At start-up it never starts before the newest
//! time already stored, so a wall clock that went back between two runs
//! cannot make new rows older than old ones (the downtime then counts as
//! no time). The source is injectable, for tests (`ManualTime`).

use std::sync::Arc;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Where the clock reads the time.
pub trait TimeSource: Send + Sync + std::fmt::Debug {
    /// The wall clock, ms since the Unix epoch.
    fn wall_ms(&self) -> i64;
    /// A monotonic clock: time elapsed since some fixed moment.
    fn elapsed(&self) -> Duration;
}

/// The operating system's clocks.
#[derive(Debug)]
pub struct SystemTime {
    origin: Instant,
}

impl SystemTime {
    pub fn new() -> SystemTime {
        SystemTime {
            origin: Instant::now(),
        }
    }
}

impl Default for SystemTime {
    fn default() -> Self {
        SystemTime::new()
    }
}

impl TimeSource for SystemTime {
    fn wall_ms(&self) -> i64 {
        super::now_ms()
    }
    fn elapsed(&self) -> Duration {
        self.origin.elapsed()
    }
}

/// A clock a test sets: the wall clock jumps where it is told, the
/// monotonic one advances when told.
#[derive(Debug)]
pub struct ManualTime {
    wall_ms: AtomicI64,
    elapsed_ms: AtomicU64,
}

impl ManualTime {
    pub fn new(wall_ms: i64) -> Arc<ManualTime> {
        Arc::new(ManualTime {
            wall_ms: AtomicI64::new(wall_ms),
            elapsed_ms: AtomicU64::new(0),
        })
    }

    /// Time passes: both clocks advance by `d`.
    pub fn advance(&self, d: Duration) {
        let ms = d.as_millis() as u64;
        self.elapsed_ms.fetch_add(ms, Ordering::SeqCst);
        self.wall_ms.fetch_add(ms as i64, Ordering::SeqCst);
    }

    /// The wall clock alone jumps by `ms` (negative: back).
    pub fn jump_wall(&self, ms: i64) {
        self.wall_ms.fetch_add(ms, Ordering::SeqCst);
    }
}

impl TimeSource for ManualTime {
    fn wall_ms(&self) -> i64 {
        self.wall_ms.load(Ordering::SeqCst)
    }
    fn elapsed(&self) -> Duration {
        Duration::from_millis(self.elapsed_ms.load(Ordering::SeqCst))
    }
}

/// The server's clock (cheap to clone).
#[derive(Debug, Clone)]
pub struct Clock {
    source: Arc<dyn TimeSource>,
    anchor_ms: i64,
    anchor_elapsed: Duration,
}

impl Clock {
    /// The system's clocks, starting now at the wall clock.
    pub fn system() -> Clock {
        Clock::start(Arc::new(SystemTime::new()), i64::MIN)
    }

    /// Starts at `source`'s wall clock, or at `not_before_ms` (the newest
    /// time stored) if the wall clock is behind it.
    pub fn start(source: Arc<dyn TimeSource>, not_before_ms: i64) -> Clock {
        let wall = source.wall_ms();
        if wall < not_before_ms {
            tracing::warn!(
                behind_ms = not_before_ms - wall,
                "the wall clock is behind the newest time stored; the server's clock starts at that time instead"
            );
        }
        Clock {
            anchor_ms: wall.max(not_before_ms),
            anchor_elapsed: source.elapsed(),
            source,
        }
    }

    /// Milliseconds since the Unix epoch, as the server counts them.
    pub fn now_ms(&self) -> i64 {
        let since = self.source.elapsed().saturating_sub(self.anchor_elapsed);
        self.anchor_ms + since.as_millis() as i64
    }

    /// How far the wall clock is from the server's clock now (positive:
    /// ahead), for the log.
    pub fn wall_drift_ms(&self) -> i64 {
        self.source.wall_ms() - self.now_ms()
    }
}

/// Milliseconds since the epoch as an RFC 3339 UTC time
/// (`2026-12-15T16:05:00Z`, to the second).
pub fn iso_time(ms: i64) -> String {
    use time::format_description::well_known::Rfc3339;
    time::OffsetDateTime::from_unix_timestamp(ms.div_euclid(1000))
        .ok()
        .and_then(|t| t.format(&Rfc3339).ok())
        .unwrap_or_else(|| ms.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_shown_in_utc() {
        assert_eq!(iso_time(0), "1970-01-01T00:00:00Z");
        assert_eq!(iso_time(1_781_539_200_000), "2026-06-15T16:00:00Z");
        assert_eq!(iso_time(951_782_400_000), "2000-02-29T00:00:00Z");
    }

    #[test]
    fn jumps_of_the_wall_clock_change_no_duration() {
        let t = ManualTime::new(1_000_000_000);
        let clock = Clock::start(t.clone(), i64::MIN);
        assert_eq!(clock.now_ms(), 1_000_000_000);
        t.advance(Duration::from_secs(60));
        assert_eq!(clock.now_ms(), 1_000_060_000);
        t.jump_wall(-5 * 3_600_000);
        t.advance(Duration::from_secs(1));
        assert_eq!(clock.now_ms(), 1_000_061_000);
        assert_eq!(clock.wall_drift_ms(), -5 * 3_600_000);
        t.jump_wall(10 * 3_600_000);
        assert_eq!(clock.now_ms(), 1_000_061_000);
    }

    #[test]
    fn a_start_never_goes_before_the_newest_stored_time() {
        let t = ManualTime::new(500);
        assert_eq!(Clock::start(t.clone(), 9_000).now_ms(), 9_000);
        assert_eq!(Clock::start(t, 100).now_ms(), 500);
    }
}
