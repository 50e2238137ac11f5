#!/usr/bin/env python3
"""Physics-randomised evaluation of doorwatch (issue 14) on tools/indsim's variant family.

For each variant v (indsim --variant v): simulate a training set and standard, incipient,
unknown-fault and estimation sets with the issue's protocol, run `doorwatch train`,
`doorwatch evaluate` and `doorwatch estimate --truth`, compare the estimate with the
plain LIF + LS reference (lif_reference.py), and append one JSON line per variant to
WORK/results.jsonl (a second run reuses datasets and finished variants). figures.py turns
the results into the markdown summary (docs/generalise.md).

Full protocol (per variant, seeds as in bench/pipeline/acceptance.sh):
  train      --preset train --seed 1                    100 healthy + 5 per fault and setting
  standard   --preset test --seed 2                     50 per class and setting, 50-100 %
  incipient  --preset test --seed 3 --severity 0.15:0.4
  unknown    --operations 80 --faults lubrication,obstruction,motor_wear --seed 4
  estimate   --operations 20 --severity 0:1 --variation 5 --seed 21/22, at 1 ms and 256 us
--quick (the test-suite version): 2 variants, one setting (2.5 s), sets of 35/12/12/9/2
operations (no 256 us estimation set).

    bench/generalise/run.sh [--variants N] [--first S] [--quick] [--budget-min M] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
import dwsim  # noqa: E402
import figures  # noqa: E402
import lif_reference  # noqa: E402

INDSIM = os.path.join(ROOT, "tools", "indsim", "indsim.py")
FULL = {
    "train": ["--preset", "train", "--seed", "1"],
    "standard": ["--preset", "test", "--seed", "2"],
    "incipient": ["--preset", "test", "--seed", "3", "--severity", "0.15:0.4"],
    "unknown": ["--operations", "80", "--faults", "lubrication,obstruction,motor_wear", "--seed", "4"],
    "est-1ms": ["--operations", "20", "--mix", "normal=1,roller=1,nut=1", "--severity", "0:1",
                "--variation", "5", "--sample-period", "1ms", "--seed", "21"],
    "est-256us": ["--operations", "20", "--mix", "normal=1,roller=1,nut=1", "--severity", "0:1",
                  "--variation", "5", "--sample-period", "256us", "--seed", "22"],
}
QUICK_SIZES = {"train": "35", "standard": "12", "incipient": "12", "unknown": "9", "est-1ms": "2"}
EST_SETS = ("est-1ms", "est-256us")


def dataset_args(name: str, quick: bool) -> list[str]:
    args = list(FULL[name])
    if quick:
        if "--preset" in args:
            args += ["--operations", QUICK_SIZES[name]]
        else:
            args[args.index("--operations") + 1] = QUICK_SIZES[name]
        args += ["--profiles", "2.5"]
    return args


def run(cmd: list[str], out_path: str | None = None) -> str:
    r = subprocess.run(cmd, capture_output=True, text=True, check=False,
                       env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {r.returncode}:\n{r.stderr[-2000:]}")
    if out_path is not None:
        with open(out_path, "w") as f:
            f.write(r.stdout)
    return r.stdout


def simulate(args, vdir: str, variant: int, name: str) -> str:
    """The dataset NAME of the variant; one made earlier with the same options is reused."""
    out = os.path.join(vdir, name)
    if args.simulator == "doorwatch":
        opts = dataset_args(name, args.quick)
        try:
            with open(os.path.join(out, "dwsim.json")) as f:
                same = json.load(f)["options"] == opts
        except (OSError, ValueError, KeyError):
            same = False
        if not same:
            dwsim.simulate(args.doorwatch, out, variant, opts)
        return out
    py, quick = args.python, args.quick
    opts = ["--force", "--quiet", "--variant", str(variant), *dataset_args(name, quick)]
    try:
        with open(os.path.join(out, "indsim.json")) as f:
            same = json.load(f)["options"] == opts and os.path.exists(os.path.join(out, "physics.json"))
    except (OSError, ValueError, KeyError):
        same = False
    if not same:
        run([py, INDSIM, "--out", out, *opts])
    return out


def protocol(quick: bool, simulator: str = "indsim") -> dict:
    """What a result depends on besides the variant (a finished variant is reused if equal)."""
    p = {name: dataset_args(name, quick) for name in FULL if not quick or name in QUICK_SIZES}
    if simulator != "indsim":
        p["simulator"] = simulator
    return p


def one_variant(args, variant: int) -> dict:
    t0 = time.perf_counter()
    vdir = os.path.join(args.work, f"v{variant:03d}")
    os.makedirs(vdir, exist_ok=True)
    names = [n for n in FULL if not args.quick or n in QUICK_SIZES]
    est_sets = [n for n in EST_SETS if n in names]
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        paths = dict(zip(names, pool.map(lambda n: simulate(args, vdir, variant, n), names)))
    t_sim = time.perf_counter() - t0
    dw = args.doorwatch
    model = os.path.join(vdir, "model.json")
    run([dw, "train", paths["train"], "--out", model])
    evals = {}
    for name in ("standard", "incipient", "unknown"):
        js = os.path.join(vdir, f"{name}.json")
        run([dw, "evaluate", paths[name], "--model", model, "--format", "json"], js)
        with open(js) as f:
            evals[name] = json.load(f)
    est = []
    for name in est_sets:
        js = os.path.join(vdir, f"{name}.json")
        run([dw, "estimate", paths[name], "--truth", "--format", "json"], js)
        with open(js) as f:
            est.extend(json.load(f)["strokes"])
    ref = [e for name in est_sets for e in lif_reference.stroke_errors(paths[name])]
    with open(os.path.join(paths["train"], "physics.json")) as f:
        phys = json.load(f)
    rec = figures.variant_figures(variant, phys, evals, est, ref)
    rec["seconds"] = {"simulate": round(t_sim, 1), "total": round(time.perf_counter() - t0, 1)}
    rec["quick"] = args.quick
    rec["protocol"] = protocol(args.quick, args.simulator)
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--doorwatch", required=True, help="the doorwatch binary")
    ap.add_argument("--python", default=sys.executable, help="Python for indsim (numpy, scipy)")
    ap.add_argument("--work", required=True, help="datasets and results.jsonl go here")
    ap.add_argument("--variants", type=int, default=None, help="number of variants (default 20; --quick 2)")
    ap.add_argument("--first", type=int, default=1, help="first variant seed (default 1)")
    ap.add_argument("--quick", action="store_true", help="small sets, one setting (test-suite version)")
    ap.add_argument("--budget-min", type=float, default=None,
                    help="start no new variant after this many minutes (at least --min-variants run)")
    ap.add_argument("--min-variants", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2, help="indsim runs side by side")
    ap.add_argument("--simulator", choices=("indsim", "doorwatch"), default="indsim",
                    help="whose physics variants: tools/indsim's (default) or doorwatch's own (dwsim.py)")
    ap.add_argument("--markdown", default=None, help="write the summary here (e.g. docs/generalise.md)")
    ap.add_argument("--command", default=None, help="the command line to quote in the summary")
    args = ap.parse_args(argv)
    n = args.variants if args.variants is not None else (2 if args.quick else 20)
    os.makedirs(args.work, exist_ok=True)
    results_path = os.path.join(args.work, "results.jsonl")
    done = {}
    if os.path.exists(results_path):
        with open(results_path) as f:
            for line in f:
                r = json.loads(line)
                if r.get("quick") == args.quick and r.get("protocol") == protocol(args.quick, args.simulator):
                    done[r["variant"]] = r
    t0 = time.perf_counter()
    results = []
    for k, v in enumerate(range(args.first, args.first + n)):
        if v in done:
            results.append(done[v])
            continue
        if args.budget_min is not None and k >= args.min_variants and (time.perf_counter() - t0) / 60 > args.budget_min:
            print(f"generalise: budget of {args.budget_min:g} min reached after {k} variants", file=sys.stderr)
            break
        rec = one_variant(args, v)
        with open(results_path, "a") as f:
            f.write(json.dumps(rec, sort_keys=True) + "\n")
        results.append(rec)
        print(figures.variant_line(rec), flush=True)
    summary = figures.markdown(results, wall_s=time.perf_counter() - t0, command=args.command)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(summary)
    else:
        print(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
