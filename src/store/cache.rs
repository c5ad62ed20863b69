//! Participants kept in memory, so that showing a participant's page needs
//! no database round trip. Written through by [`super::Writer`] right
//! after each commit that changes a participant (in commit order, since it
//! is the one writer), filled from the database on a miss, bounded, and
//! empty at every start: the database stays the only truth.
//!
//! A miss reads the database and fills the entry only if none appeared in
//! the meantime, and the writer always replaces the entry with the row it
//! committed, so a fill that raced a commit can never leave the older row
//! behind.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use super::Participant;

/// How many participants are kept (a participant is about 1 KB).
pub const CAPACITY: usize = 100_000;

#[derive(Debug, Clone)]
struct Entry {
    participant: Arc<Participant>,
    /// When their current step was first shown, once known.
    shown_at: Option<i64>,
}

#[derive(Debug)]
pub struct ParticipantCache {
    entries: Mutex<HashMap<String, Entry>>,
    capacity: usize,
}

/// What the cache knows of a participant.
#[derive(Debug, Clone)]
pub struct Cached {
    pub participant: Arc<Participant>,
    /// When their current step was first shown, if known.
    pub shown_at: Option<i64>,
}

impl ParticipantCache {
    pub fn new(capacity: usize) -> ParticipantCache {
        ParticipantCache {
            entries: Mutex::new(HashMap::new()),
            capacity: capacity.max(1),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        // A panic while holding the lock cannot leave a map half-changed
        // (every change is one insert or remove), so a poisoned lock is
        // still a good map.
        self.entries
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    pub fn get(&self, token: &str) -> Option<Cached> {
        self.lock().get(token).map(|e| Cached {
            participant: e.participant.clone(),
            shown_at: e.shown_at,
        })
    }

    fn make_room(&self, map: &mut HashMap<String, Entry>, token: &str) {
        if map.len() >= self.capacity && !map.contains_key(token) {
            // Any entry will do: a miss only costs a read.
            if let Some(k) = map.keys().next().cloned() {
                map.remove(&k);
            }
        }
    }

    /// A row read from the database on a miss: kept unless the writer put
    /// one in first. Returns what the cache holds now.
    pub fn fill(&self, participant: Participant) -> Arc<Participant> {
        let mut map = self.lock();
        if let Some(e) = map.get(&participant.token) {
            return e.participant.clone();
        }
        self.make_room(&mut map, &participant.token);
        let participant = Arc::new(participant);
        map.insert(
            participant.token.clone(),
            Entry {
                participant: participant.clone(),
                shown_at: None,
            },
        );
        participant
    }

    /// A row just committed: replaces what was kept (its step's showing is
    /// kept only if the step did not change).
    pub fn committed(&self, participant: Participant) {
        let mut map = self.lock();
        self.make_room(&mut map, &participant.token);
        let shown_at = map
            .get(&participant.token)
            .filter(|e| e.participant.step == participant.step)
            .and_then(|e| e.shown_at);
        map.insert(
            participant.token.clone(),
            Entry {
                participant: Arc::new(participant),
                shown_at,
            },
        );
    }

    /// The participant's step `step` was first shown at `at` (committed or
    /// read). Ignored if the cache holds them at another step.
    pub fn shown(&self, token: &str, step: i64, at: i64) {
        if let Some(e) = self.lock().get_mut(token)
            && e.participant.step == step
        {
            e.shown_at = Some(at);
        }
    }

    /// Forgets everyone (as a restart does).
    /// Drops a participant's entry: the next look-up reads the database.
    pub fn forget(&self, token: &str) {
        self.lock().remove(token);
    }

    pub fn clear(&self) {
        self.lock().clear();
    }

    pub fn len(&self) -> usize {
        self.lock().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::{Condition, Mode, Platform, Status};

    fn participant(token: &str, step: i64) -> Participant {
        Participant {
            id: 1,
            study_id: "s".into(),
            token: token.into(),
            platform: Platform::Direct,
            mode: Mode::Debug,
            worker_hash: None,
            assignment_id: None,
            hit_id: None,
            turk_submit_to: None,
            prolific_study_id: None,
            prolific_session_id: None,
            condition: Condition::Exact,
            seed: 1,
            question_order: "[]".into(),
            status: Status::InProgress,
            step,
            control_passed: None,
            completion_code: "C".into(),
            created_at: 0,
            last_active_at: 0,
            completed_at: None,
            plan_id: None,
        }
    }

    #[test]
    fn a_stale_fill_never_replaces_a_committed_row() {
        let cache = ParticipantCache::new(10);
        cache.committed(participant("a", 3));
        // A reader that read step 2 before the commit fills late.
        let kept = cache.fill(participant("a", 2));
        assert_eq!(kept.step, 3);
        assert_eq!(cache.get("a").unwrap().participant.step, 3);
    }

    #[test]
    fn a_showing_is_kept_for_its_step_only() {
        let cache = ParticipantCache::new(10);
        cache.fill(participant("a", 1));
        cache.shown("a", 1, 100);
        assert_eq!(cache.get("a").unwrap().shown_at, Some(100));
        cache.committed(participant("a", 1));
        assert_eq!(cache.get("a").unwrap().shown_at, Some(100));
        cache.committed(participant("a", 2));
        assert_eq!(cache.get("a").unwrap().shown_at, None);
        // A showing of another step than the one kept is ignored.
        cache.shown("a", 1, 200);
        assert_eq!(cache.get("a").unwrap().shown_at, None);
    }

    #[test]
    fn the_cache_stays_within_its_capacity() {
        let cache = ParticipantCache::new(3);
        for i in 0..10 {
            cache.fill(participant(&format!("t{i}"), 0));
            cache.committed(participant(&format!("u{i}"), 0));
            assert!(cache.len() <= 3);
        }
        assert!(cache.get("u9").is_some());
        cache.clear();
        assert!(cache.is_empty());
    }
}
