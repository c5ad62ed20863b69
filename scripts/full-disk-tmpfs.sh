#!/usr/bin/env bash
# A real full disk, as issue 27 found it: `exemplar serve` with its
# database AND its log on a small tmpfs, 50 simulated participants taking
# the journey (`exemplar simulate --json`), and the tmpfs filled by a file
# for 30 s once 150 answers are in. Prints the simulation's summary (its
# `errors` count requests by the status they got; a request without one is
# "connection lost"), the /readyz transitions (polled every 0.1 s), the
# log's fault lines and the database's integrity and counts. CI's test
# injects the full disk into SQLite instead
# (server::faults::a_disk_full_for_30_s_during_50_journeys_…); this checks
# the same on a real file system. Needs root (mount), sqlite3, python3 and
# a release build; the reduced grid's cache of the crash test is reused
# when present.
#
#   sudo scripts/full-disk-tmpfs.sh [SIZE_MB] [FULL_SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
size="${1:-24}"
full_for="${2:-30}"
bin=target/release/exemplar
port=18727
out="$(mktemp -d)"
disk="$out/disk"
mkdir -p "$disk"
mount -t tmpfs -o "size=${size}m" tmpfs "$disk"
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    umount "$disk" 2>/dev/null || true
}
trap cleanup EXIT

printf '[server]\narrivals_per_minute_per_address = 1000000\n' >"$disk/study.toml"
EXEMPLAR_ADMIN_TOKEN=full-disk-tmpfs-0123456789abcdef RUST_LOG=info "$bin" serve \
    --every 150 --bind "127.0.0.1:$port" --db "$disk/exemplar.db" \
    --cache-dir target/tmp/crash-every150 --config "$disk/study.toml" \
    >/dev/null 2>"$disk/serve.log" &
serve=$!
pids+=("$serve")
until curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$port/readyz" | grep -q 200; do
    kill -0 "$serve" || { cat "$disk/serve.log"; exit 1; }
    sleep 0.5
done

(while true; do
    echo "$(date +%s.%N) $(curl -s -o /dev/null -w '%{http_code}' --max-time 5 "http://127.0.0.1:$port/readyz")"
    sleep 0.1
done) >"$out/readyz.log" &
pids+=("$!")
touch "$out/record.jsonl"
"$bin" simulate --url "http://127.0.0.1:$port" --participants 50 --concurrency 50 \
    --entry mturk --pace 0.25 --seed 27 --retry-seconds 150 --max-seconds 900 \
    --record "$out/record.jsonl" --json >"$out/summary.json" &
simulate=$!
poller="${pids[-1]}"
while [ "$(wc -l <"$out/record.jsonl")" -lt 150 ]; do sleep 0.2; done
dd if=/dev/zero of="$disk/filler" bs=1M 2>/dev/null || true
echo "full at $(date +%s.%N) after $(wc -l <"$out/record.jsonl") answers: $(df -h "$disk" | tail -1)"
sleep "$full_for"
rm -f "$disk/filler"
echo "freed at $(date +%s.%N) after $(wc -l <"$out/record.jsonl") answers"
wait "$simulate"
kill "$poller"
kill -TERM "$serve"
wait "$serve" || true

python3 -c '
import json, sys
s = json.load(open(sys.argv[1]))
print({k: s[k] for k in ("completed", "unfinished", "answers_acknowledged", "answers_unconfirmed", "errors", "elapsed_seconds")})
' "$out/summary.json"
echo "answers recorded as acknowledged: $(wc -l <"$out/record.jsonl")"
echo "/readyz transitions:"
awk '$2 != p { print; p = $2 }' "$out/readyz.log"
echo "the log's fault lines:"
grep -E 'exemplar::store::health' "$disk/serve.log" | sed 's/\x1b\[[0-9;]*m//g' | cut -c1-220 || true
sqlite3 "$disk/exemplar.db" "PRAGMA integrity_check; SELECT COUNT(*) FROM participants; SELECT COUNT(*) FROM test_answers;"
