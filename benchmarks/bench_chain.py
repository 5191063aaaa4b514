"""Cost of the hinge-chain model of the back frame: fits, equilibria, the error table.

Times the N = 10 fit and the paper's single-revolute fit (device sweeps included),
one batched equilibrium of the 148 fitted load cases against the same cases solved
one by one, and the eq. 12 deflection table over 8 settings × 181 angles.

Run: .venv/bin/python benchmarks/bench_chain.py [--repeats N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from exosim.exo.chain_deflection import deflection_error_table
from exosim.exo.chain_fit import (
    FIT_ANGLES_DEG,
    SINGLE_REVOLUTE_ARC_M,
    device_loads,
    fit_hinge_chain,
)
from exosim.exo.params import load_parameters


def best_of(repeats: int, work) -> tuple[float, object]:
    best, result = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        result = work()
        best = min(best, time.perf_counter() - start)
    return best, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    params = load_parameters()

    seconds, (chain, report) = best_of(args.repeats, lambda: fit_hinge_chain(params))
    cases = f"{report.n_cases} cases, {report.evaluations} evaluations"
    print(f"{f'fit N = 10 ({cases}):':<46}{seconds:6.2f} s")
    seconds, (single, _) = best_of(
        args.repeats,
        lambda: fit_hinge_chain(params, n_links=1, hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,)),
    )
    print(f"{'fit single revolute:':<46}{seconds:6.2f} s")

    loads = device_loads(params, angles_deg=FIT_ANGLES_DEG)
    forces = loads.force_N.reshape(-1, 2)
    offset = loads.load_offset_m
    seconds, eq = best_of(args.repeats, lambda: chain.equilibrium(forces, load_offset_m=offset))
    print(
        f"equilibria, batched:  {forces.shape[0] / seconds:8.0f} per second "
        f"({eq.status.iterations} Newton steps at most)"
    )
    seconds, _ = best_of(
        args.repeats, lambda: [chain.equilibrium(f, load_offset_m=offset) for f in forces]
    )
    print(f"equilibria, one by one: {forces.shape[0] / seconds:6.0f} per second")

    seconds, table = best_of(
        args.repeats,
        lambda: deflection_error_table(params, chain=chain, single_revolute=single),
    )
    print(f"{f'deflection table ({len(table.rows)} rows, fits given):':<46}{seconds:6.2f} s")


if __name__ == "__main__":
    main()
