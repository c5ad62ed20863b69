-- Faults (issue 27). Append-only like the earlier migrations.

-- The writer's probe while the database refuses writes (store::health):
-- each row needs a new page, so that its success shows there is room
-- again. One row per fault that ended; never deleted.
CREATE TABLE write_probes (
    id INTEGER PRIMARY KEY,
    probed_at INTEGER NOT NULL,
    filler BLOB NOT NULL
);

-- Which worker-id key this database's worker hashes were made with: a
-- keyed hash of the key (never the key), recorded at the first start and
-- checked at every later one, so that a lost or replaced key file stops
-- the server instead of silently failing to recognise returning workers.
CREATE TABLE worker_key (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    fingerprint TEXT NOT NULL,
    recorded_at INTEGER NOT NULL
);
