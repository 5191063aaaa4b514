"""Throughput of the device model: full support-profile sweeps.

Sweeps 20°–200° in 1° steps for the four B_c levels (B_a = 160 mm), as
`exosim profile` does, and reports angle solutions per second on one core, the
Newton iterations per angle, and how the time splits between residual
evaluations (the coupled beam + chain equations, batched for the Jacobian) and
the rest, so that it is clear what bounds the speed.

Run: make bench   (or .venv/bin/python benchmarks/bench_profile.py [--repeats N])
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from exosim.exo.params import load_parameters
from exosim.exo.skelex import DeviceSetting, SkelexChain


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    params = load_parameters()
    chain = SkelexChain(params)
    angles = np.radians(np.arange(20.0, 201.0, 1.0))
    settings = [DeviceSetting(bc, 0.160) for bc in params.bc_levels_m]

    calls = {"n": 0, "seconds": 0.0}
    residual = chain._residual

    def counted(*a, **k):
        t = time.perf_counter()
        try:
            return residual(*a, **k)
        finally:
            calls["n"] += 1
            calls["seconds"] += time.perf_counter() - t

    chain.sweep(settings[0], angles)  # warm up imports and caches
    chain._residual = counted
    best, iterations = np.inf, []
    for _ in range(args.repeats):
        calls.update(n=0, seconds=0.0)
        start = time.perf_counter()
        states = [s for setting in settings for s in chain.sweep(setting, angles)]
        elapsed = time.perf_counter() - start
        if elapsed < best:
            best, best_calls = elapsed, dict(calls)
        iterations = [s.status.iterations for s in states]
    solved = len(settings) * len(angles)
    print(
        f"sweeps: {len(settings)} B_c levels x {len(angles)} angles = {solved} solutions, "
        f"best of {args.repeats}"
    )
    print(f"angle solutions per second (one core): {solved / best:8.0f}")
    print(f"time per angle:                        {best / solved * 1e6:8.1f} us")
    print(f"Newton iterations per angle (mean):    {np.mean(iterations):8.2f}")
    print(f"residual evaluations per angle:        {best_calls['n'] / solved:8.2f}")
    per_call_us = best_calls["seconds"] / best_calls["n"] * 1e6
    print(f"time per residual evaluation:          {per_call_us:8.1f} us")
    print(f"share of time in residual evaluations: {best_calls['seconds'] / best:8.1%}")


if __name__ == "__main__":
    main()
