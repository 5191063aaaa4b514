"""What the mechanism can reach: the profile's shape over the plausible parameter box.

The calibration (calibrate.py) finds one compromise between TARGETS. This map shows
why the targets conflict: over quasi-random samples of the plausible box it records
the two shape targets that the fit cannot meet together, the angle of the maximum
(B_c 50 / B_a 160 mm) and the B_c 20 / 50 mm force ratio at B_a 200 mm, with the
targets that rule a sample in or out (support not negative at the stop, the worn
shoulder centre's placement, E·I within its bounds).

E·I is not sampled: the chain's equations are homogeneous in it (the frame's shape
is set by the cable's closure and the loads scale with E·I), so it changes neither
the shape nor the ratio, and each sample's E·I is the one that gives the published
40.8 N at B_c 50 / B_a 160 mm. The cable length is sampled as the angle at which the
B_c 50 mm cable goes slack with the frame unloaded (150°-200°; the paper's least
deformed angles are 190°-200°), which keeps every sample's cable taut over most of
the range instead of wasting samples on a slack or an impossible cable.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from exosim.errors import ExosimError
from exosim.exo.calibrate import (
    FITTED,
    FITTED_AXIS,
    TARGETS,
    Fitted,
    _refined_peak_deg,
    _with_fitted,
)
from exosim.exo.params import SkelexParameters
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting, SkelexChain

__all__ = ["REACH_BOX", "ReachSample", "reach_map", "reach_table", "write_reach"]

SLACK_ANGLE = Fitted("slack_angle_deg", 150.0, 200.0, "B_c 50 mm cable slack from here")
REACH_BOX = (
    *(f for f in FITTED if f.key not in ("EI_Nm2", "cable_length_m")),
    SLACK_ANGLE,
    *FITTED_AXIS,
)
"""The sampled box: calibrate.FITTED's bounds without E·I, the cable length as its
slack angle, and the axis's inclination and direction (calibrate.FITTED_AXIS)."""

_TARGET = {t.name: t for t in TARGETS}


@dataclasses.dataclass(frozen=True)
class ReachSample:
    """One sample of the box and what its profile gives.

    Attributes:
        values: the sampled parameters by REACH_BOX key, with the cable length
            (cable_length_m) and the E·I (EI_Nm2) that gives 40.8 N.
        peak_angle_deg: angle of the maximum support, B_c 50 / B_a 160 mm [deg].
        force_ratio: maximum support at B_c 20 over B_c 50, B_a 200 mm.
        start_force_N: the least support at the 20° stop over the three settings, at
            that E·I [N].
        centre_anterior_mm, centre_superior_mm: the shoulder centre at 90°,
            B_c 50 / B_a 160 mm, trunk frame from the frame's base [mm].
        admissible: the stop, placement and E·I targets are met.
        error: why the sample has no profile (the chain cannot close), else "".
    """

    values: dict[str, float]
    peak_angle_deg: float = math.nan
    force_ratio: float = math.nan
    start_force_N: float = math.nan
    centre_anterior_mm: float = math.nan
    centre_superior_mm: float = math.nan
    admissible: bool = False
    error: str = ""


def _cable_length_m(params: SkelexParameters, slack_angle_deg: float) -> float:
    chain = SkelexChain(params)
    return chain._unloaded_distance(DeviceSetting.from_mm(50, 200), math.radians(slack_angle_deg))


def _evaluate(start: SkelexParameters, values: dict[str, float], angles_deg) -> ReachSample:
    values = dict(values, EI_Nm2=start.EI_Nm2, cable_length_m=1.0)
    params = _with_fitted(start, values)
    values["cable_length_m"] = _cable_length_m(params, values["slack_angle_deg"])
    params = params.with_values(cable_length_m=values["cable_length_m"])
    try:
        profiles = {
            key: support_profile(DeviceSetting.from_mm(*key), angles_deg, params=params)
            for key in ((50, 160), (50, 200), (20, 200))
        }
    except ExosimError as exc:
        return ReachSample(values, error=str(exc))
    peak_50 = float(profiles[(50, 160)].support_force_N.max())
    if not peak_50 > 0:
        return ReachSample(values, error="no support at B_c 50 mm")
    scale = _TARGET["max 50/160"].low / peak_50
    values["EI_Nm2"] = start.EI_Nm2 * scale
    profile = profiles[(50, 160)]
    at_90 = profile.states[int(np.argmin(np.abs(profile.angles_deg - 90.0)))]
    anterior, superior = at_90.shoulder_centre_m * 1000
    start_force = scale * min(float(p.support_force_N[0]) for p in profiles.values())
    ei = next(f for f in FITTED if f.key == "EI_Nm2")
    fwd, up = _TARGET["centre fwd"], _TARGET["centre up"]
    admissible = (
        start_force >= 0.0
        and ei.low <= values["EI_Nm2"] <= ei.high
        and fwd.low <= anterior <= fwd.high
        and up.low <= superior <= up.high
    )
    return ReachSample(
        values,
        peak_angle_deg=_refined_peak_deg(profile),
        force_ratio=float(profiles[(20, 200)].support_force_N.max())
        / float(profiles[(50, 200)].support_force_N.max()),
        start_force_N=start_force,
        centre_anterior_mm=float(anterior),
        centre_superior_mm=float(superior),
        admissible=bool(admissible),
    )


def reach_map(
    start: SkelexParameters,
    n_samples: int,
    *,
    seed: int = 0,
    planar: bool = False,
    step_deg: float = 2.0,
) -> list[ReachSample]:
    """Sample REACH_BOX (scrambled Sobol points) and evaluate each sample.

    Args:
        start: parameters whose published values are kept.
        n_samples: number of samples (a power of two keeps the Sobol set balanced).
        seed: scrambling seed (the map is reproducible).
        planar: hold the inclination at 0 (the same points otherwise).
        step_deg: angle step of the profiles [deg]; the peak is refined by a parabola.
    """
    lows = np.array([f.low for f in REACH_BOX])
    highs = np.array([f.high for f in REACH_BOX])
    points = qmc.Sobol(len(REACH_BOX), scramble=True, seed=seed).random(n_samples)
    lo, hi = (math.degrees(a) for a in start.angle_range_rad)
    angles = np.arange(lo, hi + step_deg / 2, step_deg)
    samples = []
    for u in points:
        values = {
            f.key: float(v) for f, v in zip(REACH_BOX, lows + u * (highs - lows), strict=True)
        }
        if planar:
            values["shoulder_axis_inclination_deg"] = 0.0
        samples.append(_evaluate(start, values, angles))
    return samples


def reach_table(
    samples: Sequence[ReachSample], edges_deg: Sequence[float] = (0, 5, 10, 15, 20, 25)
) -> list[dict[str, float]]:
    """Per inclination band: samples, admissible ones, and the reach of the admissible.

    The reach is the smallest force ratio and the peak angles among the admissible
    samples, and the best miss of the two shape targets together, in target-weight
    units (peak within 85°-90° at B_c 50 / B_a 160, ratio within 4.9 N ±35 % of
    34.3 N).
    """
    ratio_lo, ratio_hi = 0.65 * 4.9 / 34.3, 1.35 * 4.9 / 34.3
    rows = []
    for a, b in itertools.pairwise(edges_deg):
        band = [
            s
            for s in samples
            if a <= s.values["shoulder_axis_inclination_deg"] < b
            or (b == edges_deg[-1] and s.values["shoulder_axis_inclination_deg"] == b)
        ]
        ok = [s for s in band if s.admissible]

        def miss(s: ReachSample) -> float:
            angle = max(85.0 - s.peak_angle_deg, s.peak_angle_deg - 90.0, 0.0)
            ratio = max(ratio_lo - s.force_ratio, s.force_ratio - ratio_hi, 0.0)
            return math.hypot(angle / 1.0, ratio * 34.3 / 4.0)

        rows.append(
            {
                "inclination_low_deg": a,
                "inclination_high_deg": b,
                "samples": len(band),
                "closed": sum(not s.error for s in band),
                "admissible": len(ok),
                "min_force_ratio": min((s.force_ratio for s in ok), default=math.nan),
                "min_peak_angle_deg": min((s.peak_angle_deg for s in ok), default=math.nan),
                "max_peak_angle_deg": max((s.peak_angle_deg for s in ok), default=math.nan),
                "both_met": sum(miss(s) == 0.0 for s in ok),
                "best_miss": min((miss(s) for s in ok), default=math.nan),
            }
        )
    return rows


def write_reach(samples: Sequence[ReachSample], out_dir: Path) -> list[Path]:
    """reach.csv (one row per sample), reach_table.csv and reach.png into out_dir."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = [f.key for f in REACH_BOX] + ["cable_length_m", "EI_Nm2"]
    columns = [
        "peak_angle_deg",
        "force_ratio",
        "start_force_N",
        "centre_anterior_mm",
        "centre_superior_mm",
        "admissible",
        "error",
    ]
    with (out_dir / "reach.csv").open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(keys + columns)
        for s in samples:
            writer.writerow(
                [f"{s.values.get(k, math.nan):.6g}" for k in keys]
                + [f"{getattr(s, c):.6g}" for c in columns[:5]]
                + [int(s.admissible), s.error]
            )
    table = reach_table(samples)
    with (out_dir / "reach_table.csv").open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: f"{v:.4g}" for k, v in row.items()} for row in table)
    closed = [s for s in samples if not s.error]
    figure, ax = plt.subplots(figsize=(7, 5))
    ratio_target = 4.9 / 34.3
    ax.axhspan(85, 90, color="0.85", zorder=0)
    ax.axvspan(0.65 * ratio_target, 1.35 * ratio_target, color="0.85", zorder=0)
    ax.add_patch(
        plt.Rectangle(
            (0.65 * ratio_target, 85), 0.7 * ratio_target, 5, color="tab:green", alpha=0.4
        )
    )
    for admissible, marker in ((False, "x"), (True, "o")):
        group = [s for s in closed if s.admissible == admissible]
        if not group:
            continue
        points = ax.scatter(
            [s.force_ratio for s in group],
            [s.peak_angle_deg for s in group],
            c=[s.values["shoulder_axis_inclination_deg"] for s in group],
            cmap="viridis",
            vmin=0,
            vmax=25,
            marker=marker,
            s=14 if admissible else 8,
            linewidths=0.6,
            label="admissible" if admissible else "stop or placement missed",
        )
    figure.colorbar(points, ax=ax, label="shoulder axis inclination [deg]")
    ax.set_xlabel("max support B_c 20 / B_c 50 mm (B_a 200 mm)")
    ax.set_ylabel("angle of max support, B_c 50 / B_a 160 mm [deg]")
    ax.set_title("What the mechanism reaches (green: both targets)")
    ax.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    figure.savefig(out_dir / "reach.png", dpi=120)
    plt.close(figure)
    return [out_dir / "reach.csv", out_dir / "reach_table.csv", out_dir / "reach.png"]
