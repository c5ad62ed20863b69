#!/usr/bin/env python3
"""The gzipped size of every participant page of a running server, as a
browser fetches it (Accept-Encoding: gzip), per page kind: takes debug
participants (direct links) through the whole journey until every condition
has been seen, and prints the largest and the median size of each kind, and how many of the
scenes shown were drawn at each zoom factor (x1, x2, x4).

    exemplar serve --db /tmp/weight.db --bind 127.0.0.1:3111 &
    scripts/page-weight.py --url http://127.0.0.1:3111 [--json]

(The server must allow enough arrivals per address: each participant is an
arrival from 127.0.0.1; `[server] arrivals_per_minute_per_address`.)"""
import argparse, collections, json, re, statistics, sys, urllib.parse, urllib.request
sys.path.insert(0, __file__.rsplit("/", 1)[0])
from screenshots import Form, opener  # noqa: E402


def fetch(url, data=None, gzip=True):
    body = urllib.parse.urlencode(data).encode() if data is not None else None
    req = urllib.request.Request(url, data=body)
    if gzip:
        req.add_header("Accept-Encoding", "gzip")
    try:
        r = opener.open(req)
        return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="http://127.0.0.1:3111")
    ap.add_argument("--participants", type=int, default=27)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    base = args.url.rstrip("/")
    sizes = {}
    zooms = {}  # per page kind: how many scenes were drawn at each zoom factor
    for _ in range(args.participants):
        status, headers, _ = fetch(base + "/?direct=1")
        assert status == 303, status
        path = headers["Location"]
        while True:
            status, headers, raw = fetch(base + path)
            assert status == 200, status
            _, _, plain = fetch(base + path, gzip=False)
            f = Form()
            f.feed(plain.decode())
            kind = f.h1.split(" ")[0] if f.action else "Done"
            sizes.setdefault(kind, []).append(len(raw))
            for z in re.findall(r'data-zoom="(\d+)"', plain.decode()):
                zooms.setdefault(kind, collections.Counter())["x" + z] += 1
            if not f.action:
                break
            extra = {"agree": "yes", "choice": "0", "confidence": "3",
                     "age": "30", "gender": "female"}
            if kind == "One":
                extra["choice"] = "merge-or-forward"
            status, _, _ = fetch(base + f.action, {**f.fields, **extra})
            assert status == 303, (kind, status)
    report = {k: {"pages": len(v), "max_bytes": max(v), "median_bytes": statistics.median(v),
                  "scenes_by_zoom": dict(sorted(zooms.get(k, {}).items()))}
              for k, v in sizes.items()}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for k, r in report.items():
            z = " ".join(f"{f} {n}" for f, n in r["scenes_by_zoom"].items())
            print(f"{k:14} {r['pages']:4} pages  max {r['max_bytes']:6} B  median {r['median_bytes']:8.0f} B  {z}")


if __name__ == "__main__":
    main()
