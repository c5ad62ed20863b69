-- The study's data (DESIGN §7). Append-only: later changes go in new files.
-- Times are Unix milliseconds (UTC).

CREATE TABLE participants (
    id INTEGER PRIMARY KEY,
    study_id TEXT NOT NULL,
    -- The unguessable session token that travels in the URL.
    token TEXT NOT NULL UNIQUE,
    platform TEXT NOT NULL CHECK (platform IN ('mturk', 'prolific', 'direct')),
    mode TEXT NOT NULL CHECK (mode IN ('sandbox', 'live', 'debug')),
    -- HMAC of the platform's worker id (the key lives outside the database);
    -- NULL for direct (debug) links.
    worker_hash TEXT,
    assignment_id TEXT,
    hit_id TEXT,
    turk_submit_to TEXT,
    prolific_study_id TEXT,
    prolific_session_id TEXT,
    condition TEXT NOT NULL,
    seed INTEGER NOT NULL,
    -- JSON array: the plan's question indices in the order shown.
    question_order TEXT NOT NULL,
    status TEXT NOT NULL DEFAULT 'in_progress' CHECK (status IN ('in_progress', 'completed')),
    -- Number of the current step (see study::journey).
    step INTEGER NOT NULL DEFAULT 0,
    control_passed INTEGER,
    completion_code TEXT NOT NULL,
    created_at INTEGER NOT NULL,
    last_active_at INTEGER NOT NULL,
    completed_at INTEGER,
    -- A worker takes part once per study and mode (sandbox tests do not
    -- block the same account on the live site).
    UNIQUE (study_id, mode, worker_hash)
);

CREATE INDEX participants_balance ON participants (study_id, mode, condition, status);

-- Per-step progress: when each step was first shown and when it was answered.
CREATE TABLE step_events (
    participant_id INTEGER NOT NULL REFERENCES participants (id),
    step INTEGER NOT NULL,
    kind TEXT NOT NULL,
    shown_at INTEGER NOT NULL,
    answered_at INTEGER,
    PRIMARY KEY (participant_id, step)
);

CREATE TABLE training_views (
    participant_id INTEGER NOT NULL REFERENCES participants (id),
    position INTEGER NOT NULL,
    environment_id INTEGER NOT NULL,
    shown_at INTEGER NOT NULL,
    finished_at INTEGER NOT NULL,
    replays INTEGER NOT NULL,
    PRIMARY KEY (participant_id, position)
);

CREATE TABLE test_answers (
    participant_id INTEGER NOT NULL REFERENCES participants (id),
    -- Position in the order shown (0-based).
    position INTEGER NOT NULL,
    -- Index of the question in the plan.
    question_index INTEGER NOT NULL,
    environment_id INTEGER NOT NULL,
    -- JSON array: the hypothesis index of each option, in the order shown.
    option_order TEXT NOT NULL,
    -- Position (as shown) of the chosen option, and its hypothesis.
    choice_position INTEGER NOT NULL CHECK (choice_position BETWEEN 0 AND 3),
    chosen_hypothesis INTEGER NOT NULL,
    correct INTEGER NOT NULL CHECK (correct IN (0, 1)),
    confidence INTEGER NOT NULL CHECK (confidence BETWEEN 1 AND 5),
    shown_at INTEGER NOT NULL,
    answered_at INTEGER NOT NULL,
    PRIMARY KEY (participant_id, position)
);

CREATE TABLE control_answers (
    participant_id INTEGER PRIMARY KEY REFERENCES participants (id),
    choice TEXT NOT NULL,
    passed INTEGER NOT NULL CHECK (passed IN (0, 1)),
    answered_at INTEGER NOT NULL
);

CREATE TABLE demographics (
    participant_id INTEGER PRIMARY KEY REFERENCES participants (id),
    age INTEGER NOT NULL CHECK (age BETWEEN 18 AND 120),
    gender TEXT NOT NULL,
    answered_at INTEGER NOT NULL
);

-- Stored answers are immutable.
CREATE TRIGGER training_views_immutable BEFORE UPDATE ON training_views
BEGIN SELECT RAISE(ABORT, 'stored answers are immutable'); END;
CREATE TRIGGER test_answers_immutable BEFORE UPDATE ON test_answers
BEGIN SELECT RAISE(ABORT, 'stored answers are immutable'); END;
CREATE TRIGGER control_answers_immutable BEFORE UPDATE ON control_answers
BEGIN SELECT RAISE(ABORT, 'stored answers are immutable'); END;
CREATE TRIGGER demographics_immutable BEFORE UPDATE ON demographics
BEGIN SELECT RAISE(ABORT, 'stored answers are immutable'); END;
