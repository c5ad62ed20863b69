-- Arrivals that do not slow with the study's size (issue 12). Assignment
-- used to count every participant of the study inside its write
-- transaction; these tables keep the counts it needs, maintained by
-- triggers in the same transactions as the rows they count, so that they
-- can never disagree with the rows (tests/server/balance.rs compares them
-- with full counts after random histories). Append-only like the earlier
-- migrations.

-- Participants ever admitted per study (all modes): the arrival number of
-- the next one, which seeds its tie-break and its question order.
CREATE TABLE study_arrivals (
    study_id TEXT PRIMARY KEY,
    arrivals INTEGER NOT NULL CHECK (arrivals >= 0)
) WITHOUT ROWID;

INSERT INTO study_arrivals (study_id, arrivals)
    SELECT study_id, COUNT(*) FROM participants GROUP BY study_id;

-- How far the in-progress cutoff has been swept, per study and mode: the
-- participants in progress last active before `watermark` are counted as
-- expired in `condition_tallies` (store::participants, `Tallies::sweep`, moves it forward at
-- each arrival, counting only those who expired since the last sweep).
CREATE TABLE expiry_sweeps (
    study_id TEXT NOT NULL,
    mode TEXT NOT NULL,
    watermark INTEGER NOT NULL,
    PRIMARY KEY (study_id, mode)
) WITHOUT ROWID;

-- Per study, mode and condition, of the participants not excluded by hand:
-- `valid`, completed and passed the control question; `in_progress`; and
-- `expired`, in progress and last active before the mode's watermark.
-- The balance counts valid + in_progress - expired (store::balance_counts).
CREATE TABLE condition_tallies (
    study_id TEXT NOT NULL,
    mode TEXT NOT NULL,
    condition TEXT NOT NULL,
    valid INTEGER NOT NULL CHECK (valid >= 0),
    in_progress INTEGER NOT NULL CHECK (in_progress >= 0),
    expired INTEGER NOT NULL CHECK (expired >= 0 AND expired <= in_progress),
    PRIMARY KEY (study_id, mode, condition)
) WITHOUT ROWID;

INSERT INTO condition_tallies (study_id, mode, condition, valid, in_progress, expired)
    SELECT study_id, mode, condition,
           SUM(status = 'completed' AND control_passed IS 1), SUM(status = 'in_progress'), 0
    FROM participants
    WHERE id NOT IN (SELECT participant_id FROM exclusions)
    GROUP BY study_id, mode, condition;

-- What a participant counts under never changes once admitted.
CREATE TRIGGER participants_grouping_fixed
BEFORE UPDATE OF study_id, mode, condition ON participants
WHEN NEW.study_id IS NOT OLD.study_id OR NEW.mode IS NOT OLD.mode
  OR NEW.condition IS NOT OLD.condition
BEGIN SELECT RAISE(ABORT, 'a participant''s study, mode and condition are fixed'); END;

-- A row's contributions, for a participant not excluded: valid
-- (status = 'completed' AND control_passed IS 1), in progress
-- (status = 'in_progress'), expired (in progress and last_active_at below
-- the watermark; no watermark yet: nothing is expired).

CREATE TRIGGER participants_tally_insert AFTER INSERT ON participants
BEGIN
    INSERT INTO study_arrivals (study_id, arrivals) VALUES (NEW.study_id, 1)
        ON CONFLICT (study_id) DO UPDATE SET arrivals = arrivals + 1;
    INSERT INTO condition_tallies (study_id, mode, condition, valid, in_progress, expired)
        VALUES (NEW.study_id, NEW.mode, NEW.condition,
            NEW.status = 'completed' AND NEW.control_passed IS 1,
            NEW.status = 'in_progress',
            NEW.status = 'in_progress' AND NEW.last_active_at < COALESCE(
                (SELECT watermark FROM expiry_sweeps
                 WHERE study_id = NEW.study_id AND mode = NEW.mode), -9223372036854775808))
        ON CONFLICT (study_id, mode, condition) DO UPDATE SET
            valid = valid + excluded.valid,
            in_progress = in_progress + excluded.in_progress,
            expired = expired + excluded.expired;
END;

CREATE TRIGGER participants_tally_delete AFTER DELETE ON participants
WHEN NOT EXISTS (SELECT 1 FROM exclusions WHERE participant_id = OLD.id)
BEGIN
    UPDATE study_arrivals SET arrivals = arrivals - 1 WHERE study_id = OLD.study_id;
    UPDATE condition_tallies SET
        valid = valid - (OLD.status = 'completed' AND OLD.control_passed IS 1),
        in_progress = in_progress - (OLD.status = 'in_progress'),
        expired = expired - (OLD.status = 'in_progress' AND OLD.last_active_at < COALESCE(
            (SELECT watermark FROM expiry_sweeps
             WHERE study_id = OLD.study_id AND mode = OLD.mode), -9223372036854775808))
    WHERE study_id = OLD.study_id AND mode = OLD.mode AND condition = OLD.condition;
END;

CREATE TRIGGER participants_tally_delete_excluded AFTER DELETE ON participants
WHEN EXISTS (SELECT 1 FROM exclusions WHERE participant_id = OLD.id)
BEGIN
    UPDATE study_arrivals SET arrivals = arrivals - 1 WHERE study_id = OLD.study_id;
END;

-- Old contributions out and new ones in, in one statement (the expired
-- terms apart first, so that `expired <= in_progress` holds throughout).
CREATE TRIGGER participants_tally_update
AFTER UPDATE OF status, control_passed, last_active_at ON participants
WHEN NOT EXISTS (SELECT 1 FROM exclusions WHERE participant_id = NEW.id)
BEGIN
    UPDATE condition_tallies SET
        valid = valid - (OLD.status = 'completed' AND OLD.control_passed IS 1)
                      + (NEW.status = 'completed' AND NEW.control_passed IS 1),
        in_progress = in_progress - (OLD.status = 'in_progress') + (NEW.status = 'in_progress'),
        expired = expired
            - (OLD.status = 'in_progress' AND OLD.last_active_at < COALESCE(
                (SELECT watermark FROM expiry_sweeps
                 WHERE study_id = OLD.study_id AND mode = OLD.mode), -9223372036854775808))
            + (NEW.status = 'in_progress' AND NEW.last_active_at < COALESCE(
                (SELECT watermark FROM expiry_sweeps
                 WHERE study_id = NEW.study_id AND mode = NEW.mode), -9223372036854775808))
    WHERE study_id = NEW.study_id AND mode = NEW.mode AND condition = NEW.condition;
END;

CREATE TRIGGER exclusions_tally_insert AFTER INSERT ON exclusions
BEGIN
    UPDATE condition_tallies SET
        valid = valid - (p.status = 'completed' AND p.control_passed IS 1),
        in_progress = in_progress - (p.status = 'in_progress'),
        expired = expired - (p.status = 'in_progress' AND p.last_active_at < COALESCE(
            (SELECT watermark FROM expiry_sweeps s
             WHERE s.study_id = p.study_id AND s.mode = p.mode), -9223372036854775808))
    FROM (SELECT * FROM participants WHERE id = NEW.participant_id) AS p
    WHERE condition_tallies.study_id = p.study_id AND condition_tallies.mode = p.mode
      AND condition_tallies.condition = p.condition;
END;

CREATE TRIGGER exclusions_tally_delete AFTER DELETE ON exclusions
BEGIN
    UPDATE condition_tallies SET
        valid = valid + (p.status = 'completed' AND p.control_passed IS 1),
        in_progress = in_progress + (p.status = 'in_progress'),
        expired = expired + (p.status = 'in_progress' AND p.last_active_at < COALESCE(
            (SELECT watermark FROM expiry_sweeps s
             WHERE s.study_id = p.study_id AND s.mode = p.mode), -9223372036854775808))
    FROM (SELECT * FROM participants WHERE id = OLD.participant_id) AS p
    WHERE condition_tallies.study_id = p.study_id AND condition_tallies.mode = p.mode
      AND condition_tallies.condition = p.condition;
END;

-- In-progress participants by last activity: the sweep's range (those who
-- expired since the last sweep) and, when a cutoff is below the watermark,
-- the gap between them (covering: the counts read no table row).
CREATE INDEX participants_in_progress
    ON participants (study_id, mode, status, last_active_at, condition);
