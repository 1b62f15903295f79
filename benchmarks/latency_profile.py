"""Measure this machine's latency profile for the time-critical task: a + b * NFE per call.

    python benchmarks/latency_profile.py CKPT [--steps 1,2,4,10] [--runs 20] [--threads 1]
        [--name cpu-here] [--out benchmarks/results/latency_profile_cpu.json]

The same as ``dpkit profile CKPT --out FILE`` (:func:`dpkit.eval.profiling.measure_profile`),
with the repository's results folder as the default output: times ``predict_chunk`` at
batch 1 for every K of ``--steps`` and fits ``a + b * NFE``. Run it alone.
"""

from __future__ import annotations

import sys

from dpkit.cli.main import main as dpkit_main


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not any(a == "--out" or a.startswith("--out=") for a in argv):
        argv += ["--out", "benchmarks/results/latency_profile_cpu.json"]
    dpkit_main(["profile", *argv])


if __name__ == "__main__":
    main()
