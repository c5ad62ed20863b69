#!/usr/bin/env python3
"""Does the study's plan depend on the solver's luck? Precomputes the domain
under two settings that should agree, selects the plan under each, and
compares what a participant would be shown: every condition's training
sequence, the test questions with their options, θ*'s strategy per example,
and the ambiguous environments (docs/model.md, "Margins").

Usage:
  scripts/compare-plans.py [--every K] [--bin PATH] -- FLAGS_A -- FLAGS_B

FLAGS_A and FLAGS_B are precompute flags (e.g. nothing against
`--refine-iterations 24`). Each side gets its own cache directory under
target/compare-plans/. Exit 0 when the plans are identical, 1 when not
(each difference printed). Full grid by default: about a minute of
precompute per side on 2 cores, the first time.

Example (docs/model.md, "Margins"):
  scripts/compare-plans.py --every 5 -- -- --refine-iterations 24
"""
import hashlib, json, os, subprocess, sys

def main():
    args = sys.argv[1:]
    every, binary = "1", "target/release/exemplar"
    while args and args[0] != "--":
        flag = args.pop(0)
        if flag == "--every":
            every = args.pop(0)
        elif flag == "--bin":
            binary = args.pop(0)
        else:
            sys.exit(f"unknown option {flag!r} (see --help in the file)")
    if args.count("--") != 2:
        sys.exit("give the two sides' flags as: -- FLAGS_A -- FLAGS_B")
    rest = args[1:]
    split = rest.index("--")
    sides = [rest[:split], rest[split + 1:]]
    os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    outputs = []
    for flags in sides:
        tag = hashlib.sha256(" ".join(["every", every] + flags).encode()).hexdigest()[:12]
        cache = os.path.join("target", "compare-plans", tag)
        common = ["--every", every, "--cache-dir", cache] + flags
        run = lambda cmd: json.loads(subprocess.run(
            [binary, cmd, "--json"] + common, check=True, capture_output=True, text=True).stdout)
        outputs.append((flags, run("precompute"), run("select")))
    (fa, pa, sa), (fb, pb, sb) = outputs
    print(f"A: {' '.join(fa) or '(defaults)'}   B: {' '.join(fb) or '(defaults)'}   grid: every {every}")
    differences = 0
    def report(what, a, b):
        nonlocal differences
        if a != b:
            differences += 1
            print(f"  differs: {what}\n    A: {a}\n    B: {b}")
    for ca, cb in zip(sa["conditions"], sb["conditions"]):
        name = ca["condition"]
        report(f"{name}: training sequence", ca["environment_ids"], cb["environment_ids"])
        report(f"{name}: θ*'s strategy per example", ca["strategies"], cb["strategies"])
    for k, (qa, qb) in enumerate(zip(sa["questions"], sb["questions"]), 1):
        options = lambda q: [(o["hypothesis"], o["strategy"]) for o in q["options"]]
        report(f"question {k}", (qa["env_id"], options(qa)), (qb["env_id"], options(qb)))
    report("θ*'s strategies (environments per strategy)",
           pa["environments_per_theta_star_strategy"], pb["environments_per_theta_star_strategy"])
    ambiguous = lambda p: sorted(e["env_id"] for e in p["margins"]["environments"])
    report("ambiguous environments", ambiguous(pa), ambiguous(pb))
    qa, qb = pa["margins"]["quantiles"], pb["margins"]["quantiles"]
    print("  θ*'s margins: median A {:.3e} B {:.3e}; min A {:.3e} B {:.3e}".format(
        qa["median"], qb["median"], qa["min"], qb["min"]))
    print("SAME plan" if differences == 0 else f"DIFFERENT plan: {differences} differences")
    sys.exit(0 if differences == 0 else 1)

main()
