"""Cost of the human model: build (cold, disk cache, memory) and MuJoCo calls per frame.

A cold build loads myo-sim's MJCF, edits, scales and compiles it twice and samples
muscle length ranges; the cache stores the compiled model as .mjb. Per-frame costs
are `mj_kinematics`, then with `mj_tendon` (the muscle paths' wrapping),
`mj_fwdPosition`, `mj_forward` and `mj_inverse` at random poses within the joint ranges (couplings
applied), with random velocities and accelerations, on one core.

Run: make bench   (or .venv/bin/python benchmarks/bench_model.py [--frames N])
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import mujoco
import numpy as np

from exosim.model import build_human, cache


def per_call_us(function, model, data, qpos, qvel, qacc) -> float:
    """Mean time of one call of `function(model, data)` over the frames [µs]."""
    start = time.perf_counter()
    for i in range(len(qpos)):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[i], qvel[i], qacc[i]
        function(model, data)
    return (time.perf_counter() - start) / len(qpos) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    args = parser.parse_args()

    start = time.perf_counter()
    human = build_human()
    cold_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["EXOSIM_CACHE_DIR"] = tmp
        cache.load_human()  # writes the disk cache
        cache._memory.clear()
        start = time.perf_counter()
        cache.load_human()
        disk_s = time.perf_counter() - start
        start = time.perf_counter()
        cache.load_human()
        memory_s = time.perf_counter() - start

    model = human.model
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    hinges = np.flatnonzero(model.jnt_limited)
    qpos = np.tile(human.default_qpos(), (args.frames, 1))
    lo, hi = model.jnt_range[hinges].T
    qpos[:, model.jnt_qposadr[hinges]] = rng.uniform(lo, hi, (args.frames, len(hinges)))
    qpos = human.coupling.apply(qpos)
    qvel = rng.normal(0.0, 1.0, (args.frames, model.nv))
    qacc = rng.normal(0.0, 5.0, (args.frames, model.nv))

    print(f"model: nq {model.nq}, nv {model.nv}, muscles {model.nu}, tendons {model.ntendon}")
    print(f"build, cold (no cache):      {cold_s:8.2f} s")
    print(f"load from the disk cache:    {disk_s * 1e3:8.1f} ms")
    print(f"load from the memory cache:  {memory_s * 1e6:8.1f} us")
    print(f"per frame, {args.frames} random poses, one core:")

    def kinematics_and_tendons(model, data) -> None:
        mujoco.mj_kinematics(model, data)
        mujoco.mj_tendon(model, data)  # the paths' wrapping: most of mj_fwdPosition

    for name, function in (
        ("mj_kinematics", mujoco.mj_kinematics),
        ("  + mj_tendon", kinematics_and_tendons),
        ("mj_fwdPosition", mujoco.mj_fwdPosition),
        ("mj_forward", mujoco.mj_forward),
        ("mj_inverse", mujoco.mj_inverse),
    ):
        cost = per_call_us(function, model, data, qpos, qvel, qacc)
        print(f"  {name:16s} {cost:8.1f} us  ({1e6 / cost:7.0f} frames/s)")


if __name__ == "__main__":
    main()
