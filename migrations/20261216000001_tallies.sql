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

-- Valid participants per study, mode and condition: completed, passed the
-- control question, not excluded by hand (store::valid_counts).
CREATE TABLE valid_tallies (
    study_id TEXT NOT NULL,
    mode TEXT NOT NULL,
    condition TEXT NOT NULL,
    valid INTEGER NOT NULL CHECK (valid >= 0),
    PRIMARY KEY (study_id, mode, condition)
) WITHOUT ROWID;

INSERT INTO valid_tallies (study_id, mode, condition, valid)
    SELECT study_id, mode, condition, COUNT(*) FROM participants
    WHERE status = 'completed' AND control_passed = 1
      AND id NOT IN (SELECT participant_id FROM exclusions)
    GROUP BY study_id, mode, condition;

-- What a participant counts under never changes once admitted.
CREATE TRIGGER participants_grouping_fixed
BEFORE UPDATE OF study_id, mode, condition ON participants
WHEN NEW.study_id IS NOT OLD.study_id OR NEW.mode IS NOT OLD.mode
  OR NEW.condition IS NOT OLD.condition
BEGIN SELECT RAISE(ABORT, 'a participant''s study, mode and condition are fixed'); END;

CREATE TRIGGER participants_tally_insert AFTER INSERT ON participants
BEGIN
    INSERT INTO study_arrivals (study_id, arrivals) VALUES (NEW.study_id, 1)
        ON CONFLICT (study_id) DO UPDATE SET arrivals = arrivals + 1;
    INSERT INTO valid_tallies (study_id, mode, condition, valid)
        SELECT NEW.study_id, NEW.mode, NEW.condition, 1
        WHERE NEW.status = 'completed' AND NEW.control_passed = 1
        ON CONFLICT (study_id, mode, condition) DO UPDATE SET valid = valid + 1;
END;

CREATE TRIGGER participants_tally_delete AFTER DELETE ON participants
BEGIN
    UPDATE study_arrivals SET arrivals = arrivals - 1 WHERE study_id = OLD.study_id;
    UPDATE valid_tallies SET valid = valid - 1
        WHERE study_id = OLD.study_id AND mode = OLD.mode AND condition = OLD.condition
          AND OLD.status = 'completed' AND OLD.control_passed = 1
          AND NOT EXISTS (SELECT 1 FROM exclusions WHERE participant_id = OLD.id);
END;

CREATE TRIGGER participants_tally_update AFTER UPDATE OF status, control_passed ON participants
WHEN COALESCE(NEW.status = 'completed' AND NEW.control_passed = 1, 0)
     != COALESCE(OLD.status = 'completed' AND OLD.control_passed = 1, 0)
  AND NOT EXISTS (SELECT 1 FROM exclusions WHERE participant_id = NEW.id)
BEGIN
    INSERT INTO valid_tallies (study_id, mode, condition, valid)
        SELECT NEW.study_id, NEW.mode, NEW.condition, 1
        WHERE NEW.status = 'completed' AND NEW.control_passed = 1
        ON CONFLICT (study_id, mode, condition) DO UPDATE SET valid = valid + 1;
    UPDATE valid_tallies SET valid = valid - 1
        WHERE study_id = OLD.study_id AND mode = OLD.mode AND condition = OLD.condition
          AND OLD.status = 'completed' AND OLD.control_passed = 1;
END;

CREATE TRIGGER exclusions_tally_insert AFTER INSERT ON exclusions
BEGIN
    UPDATE valid_tallies SET valid = valid - 1
        WHERE (study_id, mode, condition) IN (
            SELECT study_id, mode, condition FROM participants
            WHERE id = NEW.participant_id AND status = 'completed' AND control_passed = 1);
END;

CREATE TRIGGER exclusions_tally_delete AFTER DELETE ON exclusions
BEGIN
    INSERT INTO valid_tallies (study_id, mode, condition, valid)
        SELECT study_id, mode, condition, 1 FROM participants
        WHERE id = OLD.participant_id AND status = 'completed' AND control_passed = 1
        ON CONFLICT (study_id, mode, condition) DO UPDATE SET valid = valid + 1;
END;

-- In-progress participants of one condition active since a time: a range
-- of this index (covering: the count reads no table row, and needs no
-- sort), so that counting them costs the number of recently active
-- participants, not the study's size.
CREATE INDEX participants_in_progress
    ON participants (study_id, mode, status, condition, last_active_at);
