-- Indexes of the experimenter's side (issue 9), measured with
-- `cargo bench --bench admin` (10,000 participants × 6 answers).
-- Append-only like the earlier migrations.

-- The valid participants of a study and mode (the live analysis read on
-- every dashboard refresh, and the assignment's count of valid
-- participants per condition): equal on every column, so the index hands
-- them over in id order and their answers need no sort.
CREATE INDEX participants_valid ON participants (study_id, mode, status, control_passed);
