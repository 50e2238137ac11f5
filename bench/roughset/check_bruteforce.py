"""Brute-force check of doorwatch's reducts on the benchmark tables: every subset of the
12 attributes, POS from the definition, minimal POS-preserving subsets.

  python3 bench/roughset/check_bruteforce.py [path/to/doorwatch]   (standard library)
"""
import csv, itertools, json, subprocess, sys
BIN = sys.argv[1] if len(sys.argv) > 1 else "target/release/doorwatch"
for name in ["consistent_1","consistent_2","inconsistent_1","inconsistent_2"]:
    path=f"bench/roughset/tables/{name}.csv"
    rows=list(csv.DictReader(open(path))); attrs=[c for c in rows[0] if c!="d"]
    def pos(B):
        cl={}
        for k,r in enumerate(rows): cl.setdefault(tuple(r[a] for a in B),[]).append(k)
        return frozenset(k for m in cl.values() if len({rows[j]["d"] for j in m})==1 for k in m)
    full=pos(attrs)
    keep={B: pos(B)==full for r in range(len(attrs)+1) for B in itertools.combinations(attrs,r)}
    red=sorted(sorted(B) for B,ok in keep.items() if ok and all(not keep[tuple(b for b in B if b!=a)] for a in B))
    dw=json.loads(subprocess.run([BIN,"roughset",path,"-d","d","--rules","none","--format","json"],capture_output=True,text=True,check=True).stdout)
    print(name, len(red), sorted(sorted(r) for r in dw["reducts"])==red)
