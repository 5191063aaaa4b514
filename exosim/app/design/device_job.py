"""The `exosim design device` job: fit a device to a target profile, write what it gives.

Outputs in the chosen folder, written to a staging folder and renamed into place
together, so that a failed run leaves none of them half-written:

- device.toml: the fitted device in calibrated.toml's format (`--calibration` of
  `exosim profile`, `exosim trial`), with its B_c and B_a in a [setting] table that
  those commands do not read: pass them as --bc-mm and --ba-mm;
- fit.json: the target, the free parameters and bounds, the best device and each
  start's, the residuals, what is not reached and why, how well each parameter is
  determined;
- profile_fit.png: target and fitted T(θ), and the miss;
- gauss5.json: the fitted device's five-term fit over 20°–200° (`exosim profile`'s
  format).

The starts are stored as they finish in starts/ (device_design.py), which a rerun
with the same inputs reads instead of fitting them again.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from exosim.app.profile_job import ProfileResult, gauss5_json
from exosim.errors import ExosimError
from exosim.exo.calibrate import calibrated_table
from exosim.exo.design_limits import DesignLimits, design_limits
from exosim.exo.design_starts import DesignResult
from exosim.exo.device_design import device_from_values
from exosim.exo.profile import DEFAULT_ANGLES_DEG, fit_gauss5, support_profile

__all__ = ["STARTS_DIR", "DesignOutcome", "evaluate_design", "summary_lines", "write_design"]

STARTS_DIR = "starts"
WEIGHTING = "uniform: every target angle weighs the same (residual (T_model - T_target)/sqrt(n))"
OUTPUT_NAMES = ("device.toml", "fit.json", "profile_fit.png", "gauss5.json")


@dataclasses.dataclass(frozen=True)
class DesignOutcome:
    """The fit and what it gives.

    Attributes:
        result: every start and the best.
        values: the best device's parameters as stored (6 significant digits).
        torque_Nm: (n,) its T at the target's angles [N·m].
        profile: its profile over 20°–200° in 1° steps, with the five-term fit.
        limits: what it does not reach and what the target determines.
    """

    result: DesignResult
    values: dict[str, float]
    torque_Nm: np.ndarray
    profile: ProfileResult
    limits: DesignLimits

    @property
    def miss_Nm(self) -> np.ndarray:
        """(n,) T_model − T_target at the target's angles [N·m]."""
        return self.torque_Nm - self.result.problem.target.torque_Nm


def evaluate_design(result: DesignResult) -> DesignOutcome:
    """The best device as device.toml stores it: its torque, profile and limits."""
    problem = result.problem
    values = result.best_values()
    params, setting = device_from_values(problem.base, values)
    torque = support_profile(setting, problem.target.angles_deg, params=params).support_torque_Nm
    profile = support_profile(setting, DEFAULT_ANGLES_DEG, params=params)
    fit = fit_gauss5(profile.angles_deg, profile.support_torque_Nm)
    limits = design_limits(problem, values)
    return DesignOutcome(result, values, torque, ProfileResult(profile, fit), limits)


def _device_toml(outcome: DesignOutcome, command: str) -> str:
    v, problem = outcome.values, outcome.result.problem
    params, _ = device_from_values(problem.base, v)
    miss = outcome.miss_Nm
    lines = [
        "# Skelex 360 parameters written by `exosim design device` (exosim/exo/device_design.py):",
        f"#   {command}",
        f"# target {problem.target.source}; free {', '.join(problem.free)}",
        f"# miss RMS {np.sqrt(np.mean(miss**2)):.4f} N·m, largest {np.max(np.abs(miss)):.4f} N·m",
        "# Read with --calibration FILE (exosim profile, trial, device check); give the",
        "# [setting] below as --bc-mm and --ba-mm.",
        "",
        *calibrated_table(params),
        "",
        "[setting]  # pass as --bc-mm and --ba-mm",
        f"bc_mm = {v['bc_mm']:.6g}",
        f"ba_mm = {v['ba_mm']:.6g}",
        "",
    ]
    return "\n".join(lines)


def _finite(value: float) -> float | str:
    """JSON has no infinity: an undetermined parameter's uncertainty as "inf"."""
    return value if math.isfinite(value) else "inf"


def _fit_json(outcome: DesignOutcome, command: str) -> str:
    result, limits = outcome.result, outcome.limits
    problem, best = result.problem, result.best
    miss = outcome.miss_Nm
    worst = int(np.argmax(np.abs(miss)))
    data = {
        "command": command,
        "target": {
            "source": problem.target.source,
            "angles_deg": problem.target.angles_deg.tolist(),
            "torque_Nm": problem.target.torque_Nm.tolist(),
        },
        "weighting": WEIGHTING,
        "free": list(problem.free),
        "bounds": {
            b.key: {"low": b.low, "high": b.high, "source": b.source} for b in problem.bounds
        },
        "fixed": {k: v for k, v in problem.fixed.items() if k not in problem.free},
        "seed": result.seed,
        "best": {
            "start": best.index,
            "values": outcome.values,
            "rms_Nm": float(np.sqrt(np.mean(miss**2))),
            "max_Nm": float(abs(miss[worst])),
            "max_at_deg": float(problem.target.angles_deg[worst]),
            "torque_Nm": outcome.torque_Nm.tolist(),
            "miss_Nm": miss.tolist(),
        },
        "tolerance_Nm": limits.tolerance_Nm,
        "unreached": [dataclasses.asdict(u) for u in limits.unreached],
        "determination": [
            {**dataclasses.asdict(d), "uncertainty": _finite(d.uncertainty)}
            for d in limits.determinations
        ],
        "weakest_combination": limits.weakest,
        "weakest_rms_Nm": limits.weakest_rms_Nm,
        "starts": [dataclasses.asdict(s) for s in result.starts],
        "reused_starts": result.reused,
        "evaluations": sum(s.evaluations for s in result.starts),
        "evaluations_run": result.evaluations_run,
    }
    return json.dumps(data, indent=1) + "\n"


def write_design(outcome: DesignOutcome, out_dir: Path, *, command: str) -> list[Path]:
    """device.toml, fit.json, profile_fit.png and gauss5.json into out_dir.

    Raises:
        ExosimError: out_dir cannot be written.
    """
    from exosim.review.design_figures import plot_profile_fit

    problem = outcome.result.problem
    try:
        with tempfile.TemporaryDirectory(dir=out_dir, prefix=".design-") as staging:
            staging = Path(staging)
            (staging / "device.toml").write_text(_device_toml(outcome, command), encoding="utf-8")
            (staging / "fit.json").write_text(_fit_json(outcome, command), encoding="utf-8")
            (staging / "gauss5.json").write_text(gauss5_json([outcome.profile]), encoding="utf-8")
            profile = outcome.profile.profile
            plot_profile_fit(
                problem.target.angles_deg,
                problem.target.torque_Nm,
                profile.angles_deg,
                profile.support_torque_Nm,
                outcome.miss_Nm,
                tolerance_Nm=outcome.limits.tolerance_Nm,
                unreached_deg=[(u.from_deg, u.to_deg) for u in outcome.limits.unreached],
                title=f"{problem.target.source}: fitted {profile.setting.label}",
                path=staging / "profile_fit.png",
            )
            for name in OUTPUT_NAMES:
                os.replace(staging / name, out_dir / name)
    except OSError as exc:
        raise ExosimError(f"cannot write the design to {out_dir}: {exc.strerror}.") from None
    return [out_dir / name for name in OUTPUT_NAMES]


def summary_lines(outcome: DesignOutcome, out_dir: Path) -> list[str]:
    """What the command prints: target, starts, best device, miss, limits, how to use it."""
    result, limits, values = outcome.result, outcome.limits, outcome.values
    problem, miss = result.problem, outcome.miss_Nm
    angles = problem.target.angles_deg
    worst = int(np.argmax(np.abs(miss)))
    lines = [
        f"target: {problem.target.source}, {angles.size} angles {angles[0]:g}°–{angles[-1]:g}°",
        f"starts: {len(result.starts)} ({result.reused} reused from {STARTS_DIR}/), "
        f"{sum(s.evaluations for s in result.starts)} model evaluations "
        f"({result.evaluations_run} in this run); best start {result.best.index}",
        "best device: " + ", ".join(f"{k} {values[k]:.6g}" for k in problem.free),
        f"miss: RMS {np.sqrt(np.mean(miss**2)):.4f} N·m, largest {abs(miss[worst]):.4f} N·m at "
        f"{angles[worst]:g}° (unreached above {limits.tolerance_Nm:.3f} N·m)",
    ]
    for u in limits.unreached:
        where = f"{u.from_deg:g}°" + (f"–{u.to_deg:g}°" if u.to_deg > u.from_deg else "")
        lines.append(f"unreached {where} (miss {u.worst_miss_Nm:+.2f} N·m at {u.worst_deg:g}°):")
        lines += [f"  - {cause}" for cause in u.causes]
    lines.append("determination (the change the others make up to 0.01 N·m RMS):")
    for d in limits.determinations:
        if d.at_bound:
            how = f"held at its {d.at_bound} bound"
        elif d.uncertainty >= d.span:
            how = "not determined: over its whole range the others keep T within 0.01 N·m RMS"
        else:
            how = f"±{d.uncertainty:.3g}" + ("" if d.determined else ", not determined")
        lines.append(f"  {d.key} = {d.value:.6g}: {how}")
    if limits.weakest:
        lines.append(
            f"T changes by only {limits.weakest_rms_Nm:.2g} N·m RMS along: "
            + ", ".join(f"{k} {v:+.3g}" for k, v in limits.weakest.items())
        )
    lines.append(
        f"use: exosim profile --calibration {out_dir / 'device.toml'} "
        f"--bc-mm {values['bc_mm']:.6g} --ba-mm {values['ba_mm']:.6g}"
    )
    return lines
