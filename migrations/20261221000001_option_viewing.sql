-- How each test question's options were watched (the scenes issue): per
-- option, in the order shown, the replays and whether it was played to its
-- end before the answer, as JSON arrays of four integers. NULL where the
-- page's script did not run (the scenes then play at load by themselves).
ALTER TABLE test_answers ADD COLUMN option_replays TEXT;
ALTER TABLE test_answers ADD COLUMN options_played TEXT;
