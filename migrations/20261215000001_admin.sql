-- The experimenter's side (issue 9): what was shown (plan snapshots), hand
-- exclusions, pausing arrivals, admin sessions and the audit trail.
-- Append-only like the first migration. Times are Unix milliseconds (UTC).

-- Every plan the server has served, as JSON (`study::snapshot::PlanSnapshot`):
-- each condition's training environments with θ*'s strategy in each, the
-- test questions with their options' hypotheses and strategies, θ*, the
-- model constants and the domain's cache key. Written once per distinct plan
-- at start-up; exports and the participant page read what a participant
-- was shown from here, so the data explains itself without the domain.
CREATE TABLE plan_snapshots (
    id INTEGER PRIMARY KEY,
    -- BLAKE3 of `snapshot` (hex): the same plan is stored once.
    hash TEXT NOT NULL UNIQUE,
    snapshot TEXT NOT NULL,
    created_at INTEGER NOT NULL
);

CREATE TRIGGER plan_snapshots_immutable BEFORE UPDATE ON plan_snapshots
BEGIN SELECT RAISE(ABORT, 'plan snapshots are immutable'); END;

-- The plan a participant was assigned under (NULL for rows from before this
-- migration).
ALTER TABLE participants ADD COLUMN plan_id INTEGER REFERENCES plan_snapshots (id);

-- Excluded by hand (a participant who failed the control question is
-- excluded without a row here: `participants.control_passed = 0`). Deleting
-- the row re-includes; the audit log keeps the history. Answers are never
-- touched.
CREATE TABLE exclusions (
    participant_id INTEGER PRIMARY KEY REFERENCES participants (id),
    reason TEXT NOT NULL CHECK (length(reason) BETWEEN 1 AND 500),
    excluded_at INTEGER NOT NULL
);

-- Whether a study takes new arrivals (absent: it does).
CREATE TABLE study_state (
    study_id TEXT PRIMARY KEY,
    paused INTEGER NOT NULL CHECK (paused IN (0, 1)),
    changed_at INTEGER NOT NULL
);

-- Browser sessions of the admin pages. The cookie holds a random secret;
-- only its SHA-256 is stored.
CREATE TABLE admin_sessions (
    secret_hash TEXT PRIMARY KEY,
    -- The CSRF token every state-changing form of this session carries.
    csrf_token TEXT NOT NULL,
    created_at INTEGER NOT NULL,
    expires_at INTEGER NOT NULL
);

-- Every admin action: who (the session or the bearer token), when, what, why.
CREATE TABLE audit_log (
    id INTEGER PRIMARY KEY,
    at INTEGER NOT NULL,
    actor TEXT NOT NULL,
    action TEXT NOT NULL CHECK (action IN ('login', 'logout', 'pause', 'resume', 'exclude', 'include')),
    study_id TEXT NOT NULL,
    participant_id INTEGER REFERENCES participants (id),
    reason TEXT NOT NULL
);

CREATE TRIGGER audit_log_immutable BEFORE UPDATE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;
CREATE TRIGGER audit_log_undeletable BEFORE DELETE ON audit_log
BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END;

CREATE INDEX participants_activity ON participants (study_id, mode, last_active_at);
