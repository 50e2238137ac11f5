#!/usr/bin/env python3
"""The peer harness behind bench/peers/run.sh: runs doorwatch and the Python peers a user
would write instead on the same inputs, takes medians of on-CPU times, prints a table of
times and ratios and writes it into docs/benchmarks.md (between the `peers` markers).

Rows (each: doorwatch, peer, peer / doorwatch):
  1. LIF + LS of one 3 s stroke at 256 µs (in memory)   — NumPy (bench/estimate)
  2. PCA scoring of 1e6 × 6 in memory                    — scikit-learn + NumPy, NumPy (bench/pca)
  3. PCA scoring of 1e6 × 6 from CSV to CSV              — pandas + scikit-learn (pca_csv.py)
  4. end to end from CSV, per operation (two 3 s strokes at 256 µs), one thread:
     doorwatch estimate / diagnose against the NumPy estimation stage alone
     (bench/pipeline/numpy_estimate.py) with np.loadtxt and with pandas.read_csv
  5. exact reducts, 200 objects × 12 attributes          — rough-theory (bench/roughset)

Times are on-CPU times (kernel accounting: /proc/thread-self/schedstat, time.thread_time,
wait4 rusage), so a figure measured on a shared machine is not inflated by waiting for a
core; every side runs on one thread (OPENBLAS_NUM_THREADS=1, RAYON_NUM_THREADS=1).
"""
import argparse
import datetime
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
sys.path.insert(0, HERE)
from rusage import measure  # noqa: E402

COMMANDS = []


def log(msg):
    print(msg, file=sys.stderr, flush=True)


def sh(cmd, env=None, timeout=None, check=True):
    COMMANDS.append(" ".join(cmd))
    e = dict(os.environ, **(env or {}))
    r = subprocess.run(cmd, env=e, capture_output=True, text=True, timeout=timeout)
    if check and r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stdout}\n{r.stderr}")
    return r.stdout + r.stderr


def cargo_bench(args, name, extra_env=None):
    env = {"DOORWATCH_BENCH_CPU_ONLY": "1", "RAYON_NUM_THREADS": "1"}
    env.update(extra_env or {})
    out = sh(["cargo", "bench", "-q", "-p", "doorwatch", "--bench", name], env=env)
    COMMANDS[-1] = " ".join(f"{k}={v}" for k, v in env.items()) + " " + COMMANDS[-1]
    return out


def cpu_lines(out):
    """`cpu-time NAME median_(us|ms) X` → {NAME: seconds}."""
    got = {}
    for m in re.finditer(r"cpu-time (\S+) median_(us|ms) ([0-9.]+)", out):
        got[m[1]] = float(m[3]) * (1e-6 if m[2] == "us" else 1e-3)
    return got


def median_run(cmd, repeat, stdout=os.devnull, env=None):
    COMMANDS.append(" ".join(cmd))
    e = dict(os.environ, **(env or {}))
    runs = [measure(cmd, stdout, e) for _ in range(repeat)]
    if any(r[3] != 0 for r in runs):
        sys.exit(f"failed: {' '.join(cmd)}")
    return statistics.median(r[1] for r in runs), statistics.median(r[0] for r in runs)


def fmt_t(s):
    if s is None:
        return "—"
    if s < 1e-3:
        return f"{s * 1e6:.1f} µs"
    if s < 1:
        return f"{s * 1e3:.1f} ms"
    return f"{s:.2f} s"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--python", required=True, help="the benchmark venv's interpreter")
    ap.add_argument("--work", required=True)
    ap.add_argument("--target", required=True)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--doc", default=os.path.join(ROOT, "docs", "benchmarks.md"))
    ap.add_argument("--roughset-timeout", type=float, default=None)
    a = ap.parse_args()
    py, dw, work = a.python, a.bin, a.work
    quick = a.quick
    one = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "RAYON_NUM_THREADS": "1"}
    os.environ.update(one)
    rows = []
    load_before = open("/proc/loadavg").read().split()[:3]

    # 1. One stroke's estimation.
    log("==> 1/5 estimation of one stroke (criterion bench `estimate`, NumPy bench/estimate/time_numpy.py)")
    out = cargo_bench([], "estimate")
    cpu = cpu_lines(out)
    dw_ls = cpu.get("estimate_stroke_3s_256us/ls")
    m = re.search(r"samples (\d+)", out)
    samples = m[1] if m else "?"
    stroke = os.path.join(a.target, "tmp", "estimate-bench-stroke.csv")
    npo = sh([py, os.path.join(ROOT, "bench/estimate/time_numpy.py"), stroke, "0.2024"])
    np_ls = float(re.search(r"numpy_cpu_us ([0-9.]+)", npo)[1]) * 1e-6
    rows.append((f"LIF + LS, one 3 s stroke at 256 µs ({samples} samples), in memory",
                 dw_ls, "NumPy (cumsum LIF + lstsq)", np_ls))

    # 2. PCA scoring in memory.
    log("==> 2/5 PCA scoring 1e6 x 6 in memory (bench/pca/peer.py, criterion bench `detect`)")
    pdir = os.path.join(work, "pca")
    peer = json.loads(sh([py, os.path.join(ROOT, "bench/pca/peer.py"), "--dir", pdir,
                          "--repeat", "5" if quick else "7"]).strip().splitlines()[-1])
    cpu = cpu_lines(cargo_bench([], "detect", {"DOORWATCH_PCA_BENCH_DIR": pdir}))
    dw_pca = cpu.get("pca_score/stats_1e6x6")
    dw_pca_c = cpu.get("pca_score/stats_and_contributions_1e6x6")
    rows.append(("PCA scoring 1e6 × 6 in memory: SPE, T², φ, fault", dw_pca,
                 "scikit-learn PCA.transform + NumPy", peer["sklearn_median_cpu_s"]))
    rows.append(("  (same)", dw_pca, "NumPy only (matmul + einsum)", peer["numpy_median_cpu_s"]))
    rows.append(("  doorwatch with all contributions (RBC of SPE, T², φ)", dw_pca_c,
                 "scikit-learn PCA + NumPy (statistics only)", peer["sklearn_median_cpu_s"]))

    # 3. PCA scoring from CSV.
    log("==> 3/5 PCA scoring from CSV (doorwatch pca fit/score, bench/peers/pca_csv.py)")
    sh([py, os.path.join(HERE, "to_csv.py"), pdir])
    model = os.path.join(pdir, "model.json")
    sh([dw, "pca", "fit", f"{pdir}/train.csv", "--out", model, "--components", "fixed:2"])
    rep = 3 if quick else 5
    dw_csv, _ = median_run([dw, "pca", "score", model, f"{pdir}/test.csv", "--format", "csv",
                            "--faults-only"],
                           rep, stdout=os.path.join(pdir, "dw_scores.csv"))
    pc = json.loads(sh([py, os.path.join(HERE, "pca_csv.py"), f"{pdir}/train.csv",
                        f"{pdir}/test.csv", os.path.join(pdir, "py_scores.csv"),
                        "--repeat", str(rep)]).strip().splitlines()[-1])
    rows.append(("PCA scoring 1e6 × 6, CSV in → fault rows out (doorwatch: whole process, "
                 "`pca score --faults-only`, also writes the contributions)", dw_csv,
                 "pandas read_csv + scikit-learn + to_csv", pc["cpu_s"]))

    # 4. End to end from CSV.
    log("==> 4/5 end to end from CSV (doorwatch estimate/diagnose --threads 1, bench/peers/e2e_numpy.py)")
    n_ops = 40 if quick else 150
    ds = os.path.join(work, "e2e")
    if not os.path.exists(os.path.join(ds, "manifest.csv")):
        sh([dw, "simulate", "--out", ds, "-n", str(n_ops), "--sample-period", "256us",
            "--profiles", "3", "--doors", "6", "--seed", "32", "--severity", "0.5..1"])
    train = os.path.join(work, "e2e-train")
    dmodel = os.path.join(work, "e2e-model.json")
    if not os.path.exists(dmodel):
        sh([dw, "simulate", "--out", train, "-n", "140", "--sample-period", "256us",
            "--mix", "normal=5,roller=1,nut=1", "--severity", "0.5..1", "--doors", "6",
            "--seed", "31"])
        sh([dw, "train", train, "--out", dmodel])
    kt = "0.2024"
    for line in open(os.path.join(ds, "dataset.toml")):
        if line.startswith("torque_constant"):
            kt = line.split("=")[1].strip()
    sh([dw, "estimate", ds], check=True)  # warm the page cache
    est_cpu, _ = median_run([dw, "estimate", ds], rep)
    dia_cpu, _ = median_run([dw, "diagnose", ds, "--model", dmodel, "--threads", "1"], rep)
    e2e = [json.loads(x) for x in sh([py, os.path.join(HERE, "e2e_numpy.py"), ds, "--kt", kt,
                                       "--repeat", "1" if quick else "3"]).splitlines()
           if x.startswith("{")]
    np_by = {r["reader"]: r["cpu_us_per_op"] * 1e-6 for r in e2e}
    per = lambda s: s / n_ops  # noqa: E731
    rows.append((f"end to end from CSV, per operation (two 3 s strokes at 256 µs, {n_ops} ops): "
                 "doorwatch estimate", per(est_cpu), "NumPy estimation alone, np.loadtxt",
                 np_by["loadtxt"]))
    rows.append(("  doorwatch estimate", per(est_cpu), "NumPy estimation alone, pandas.read_csv",
                 np_by["pandas"]))
    rows.append(("  doorwatch diagnose (every stage)", per(dia_cpu),
                 "NumPy estimation alone, np.loadtxt", np_by["loadtxt"]))
    rows.append(("  doorwatch diagnose (every stage)", per(dia_cpu),
                 "NumPy estimation alone, pandas.read_csv", np_by["pandas"]))

    # 5. Exact reducts.
    log("==> 5/5 exact reducts (criterion bench `identify`, bench/roughset/peers.py rough-theory)")
    red_out = cargo_bench([], "identify")
    cpu = cpu_lines(red_out)
    table = "inconsistent_2"
    dw_red = cpu.get(f"reducts/exact/{table}")
    tmo = a.roughset_timeout or (30.0 if quick else 300.0)
    tpath = os.path.join(ROOT, "bench/roughset/tables", table + ".csv")
    COMMANDS.append(f"{py} bench/roughset/peers.py rough-theory {tpath}  (timeout {tmo:.0f} s)")
    try:
        r = subprocess.run([py, os.path.join(ROOT, "bench/roughset/peers.py"), "rough-theory",
                            tpath], capture_output=True, text=True, timeout=tmo)
        pr = json.loads(r.stdout.strip().splitlines()[-1])
        peer_red, note = pr["cpu_seconds"], f"returned {len(pr['reducts'])} reducts"
    except subprocess.TimeoutExpired:
        peer_red, note = None, f"> {tmo:.0f} s (stopped)"
    n_red = re.search(rf"reducts/exact/{table} median_ms [0-9.]+ reducts (\d+)", red_out)
    rows.append((f"exact reducts, 200 objects × 12 attributes ({table}; doorwatch: "
                 f"{n_red[1] if n_red else '?'} reducts)", dw_red,
                 f"rough-theory 0.0.3 find_reducts ({note})", peer_red if peer_red else tmo))
    lower_bound = peer_red is None

    load_after = open("/proc/loadavg").read().split()[:3]
    cpu_model = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo")
                      if l.startswith("model name")), platform.processor())
    lines = ["| what | doorwatch | peer | peer time | peer / doorwatch |", "|---|---:|---|---:|---:|"]
    for what, d, pname, p in rows:
        ratio = p / d if d and p else float("nan")
        bound = "> " if (lower_bound and pname.startswith("rough-theory")) else ""
        lines.append(f"| {what} | {fmt_t(d)} | {pname} | {bound}{fmt_t(p)} | {bound}{ratio:,.1f}× |")
    table_md = "\n".join(lines)
    print(table_md)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    info = (f"Measured {stamp} by `bench/peers/run.sh{' --quick' if quick else ''}` on "
            f"{os.cpu_count()} cores ({cpu_model}), Linux {platform.release()}, load average "
            f"{' '.join(load_before)} before and {' '.join(load_after)} after. Times are medians "
            f"of on-CPU time, one thread on every side. rough-theory's wall time: "
            f"{pr.get('seconds', 0) if not lower_bound else tmo:.1f} s wall.")
    def tidy(c):
        return (c.replace(work, "$WORK").replace(os.path.dirname(os.path.dirname(py)), "$VENV")
                .replace(a.target, "$CARGO_TARGET_DIR").replace(ROOT + "/", ""))
    cmds = "\n".join(f"    {tidy(c)}" for c in COMMANDS)
    block = (f"<!-- peers:begin (written by bench/peers/run.sh) -->\n{info}\n\n{table_md}\n\n"
             f"Commands run (in this order; `$WORK` a temporary folder, `$VENV` the benchmark venv, every "
             f"one with OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=MKL_NUM_THREADS=RAYON_NUM_THREADS=1):\n\n{cmds}\n<!-- peers:end -->")
    text = open(a.doc).read() if os.path.exists(a.doc) else "# Benchmarks\n\n"
    if "<!-- peers:begin" in text:
        text = re.sub(r"<!-- peers:begin.*?<!-- peers:end -->", lambda _: block, text, flags=re.S)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    open(a.doc, "w").write(text)
    log(f"==> wrote {a.doc}")
    json.dump({"rows": rows, "info": info}, open(os.path.join(work, "results.json"), "w"))


if __name__ == "__main__":
    main()
