#!/usr/bin/env python3
"""Runs a command and prints one JSON line with its resource use, measured by the kernel
(os.wait4): wall seconds, CPU seconds (user + system, all threads, all descendants
waited for), peak resident set size (MiB) and the exit status.

    python3 bench/peers/rusage.py [--stdout FILE] -- CMD ARGS...

The command's standard output goes to FILE (default: /dev/null); its standard error is
passed through. Standard library only (runs with any python3).
"""
import json
import os
import subprocess
import sys
import time


def measure(cmd, stdout_path=os.devnull, env=None):
    """(wall_s, cpu_s, maxrss_mib, status) of one run of `cmd`."""
    with open(stdout_path, "wb") as out:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=out, env=env)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, p.returncode


def main():
    args = sys.argv[1:]
    out = os.devnull
    if args[:1] == ["--stdout"]:
        out, args = args[1], args[2:]
    if args[:1] == ["--"]:
        args = args[1:]
    if not args:
        sys.exit(__doc__)
    wall, cpu, rss, rc = measure(args, out)
    print(json.dumps({"wall_s": wall, "cpu_s": cpu, "maxrss_mib": rss, "status": rc}))
    sys.exit(0 if rc == 0 else 1)


if __name__ == "__main__":
    main()
