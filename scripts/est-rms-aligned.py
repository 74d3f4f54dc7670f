#!/usr/bin/env python3
"""RMS of estimate - truth per state of run folders, with the estimate of trace.csv's row k
paired with truth.csv's row k - 1: the state the estimate is of.

In the spec order (observer, optimizer, simulation) the observer of cycle k corrects with
the measurement of cycle k - 1's simulation step, and truth.csv's row k is the state after
cycle k's simulation step, one sample later. report.json's est_rms.<state> pairs the rows
as they are (row k with row k), so it adds the motion of one sample to the estimation
error. Usage: scripts/est-rms-aligned.py RUN_DIR... (prints one line per run and state).
"""
import csv
import math
import sys


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(dirs):
    if not dirs:
        sys.exit("usage: est-rms-aligned.py RUN_DIR...")
    for d in dirs:
        trace, truth = rows(f"{d}/trace.csv"), rows(f"{d}/truth.csv")
        states = [c[len("true_"):] for c in truth[0] if c.startswith("true_")
                  and f"x.{c[len('true_'):]}" in trace[0]]
        by_step = {int(r["step"]): r for r in truth}
        for s in states:
            for lag in (0, 1):
                err = [float(r[f"x.{s}"]) - float(by_step[int(r["step"]) - lag][f"true_{s}"])
                       for r in trace if int(r["step"]) - lag in by_step]
                rms = math.sqrt(sum(e * e for e in err) / len(err))
                print(f"{d}\t{s}\t{'aligned' if lag else 'as est_rms'}\t{rms:.5f}")


if __name__ == "__main__":
    main(sys.argv[1:])
