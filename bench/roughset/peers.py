#!/usr/bin/env python3
"""Python rough-set peers on the benchmark tables (tables/*.csv).

  python peers.py PEER TABLE.csv   -> prints one JSON line {peer, table, seconds, cpu_seconds, reducts}

PEER is
  rough-theory : rough-theory 0.0.3, `RoughDecisions.find_reducts(C, relative_to={d})`,
                 all relative reducts (igraph back end, powerset enumeration);
  rst-tools    : rst-tools 0.1.8, `QuickReduct.reduct(C, d)`, one greedy reduct
                 (pandas back end).
Only the reduct computation is timed (table loading excluded). Single thread: set
OPENBLAS_NUM_THREADS=1 (run.sh does).
"""
import csv
import json
import sys
import time


def load(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    attrs = [c for c in rows[0] if c != "d"]
    return rows, attrs


def rough_theory(rows, attrs):
    from rough.decisions import RoughDecisions

    kb = RoughDecisions()
    kb.set_granules(list(range(len(rows))), tags="element")
    for a in attrs + ["d"]:
        part = {}
        for k, r in enumerate(rows):
            part.setdefault(r[a], set()).add(k)
        kb.add_parent_relation(a, tuple(part.values()))
    t, c = time.perf_counter(), time.process_time()
    red = kb.find_reducts(set(attrs), relative_to={"d"})
    dt, dc = time.perf_counter() - t, time.process_time() - c
    return dt, dc, sorted(sorted(r, key=lambda a: int(a[1:])) for r in red)


def rst_tools(rows, attrs):
    import pandas as pd
    from rst_tools.models.roughsets import QuickReduct, RoughSets

    df = pd.DataFrame(rows)
    t, c = time.perf_counter(), time.process_time()
    red = QuickReduct(RoughSets(df)).reduct(attrs, "d")
    dt, dc = time.perf_counter() - t, time.process_time() - c
    return dt, dc, [sorted(red, key=lambda a: int(a[1:]))]


def main():
    peer, path = sys.argv[1], sys.argv[2]
    rows, attrs = load(path)
    fn = {"rough-theory": rough_theory, "rst-tools": rst_tools}[peer]
    dt, dc, reducts = fn(rows, attrs)
    print(json.dumps({"peer": peer, "table": path, "seconds": dt, "cpu_seconds": dc, "reducts": reducts}))


if __name__ == "__main__":
    main()
