"""`exosim device check`: the MJCF device against the equations it was built from.

Per B_c (each at every B_a given):

- chain_error_pct_max, single_revolute_error_pct_max: the fitted hinge chain's and the
  paper's single revolute joint's largest eq. 12 deflection error against the
  co-rotational beam, % of the beam length (exosim.exo.chain_fit);
- mechanism_vs_profile_pct_max: the standalone MJCF device in mechanism mode (cable
  and fitted frame, static equilibrium) against the analytic support torque, the
  largest difference over 30°–180°, % of the analytic maximum there;
- energy_error_pct: in mechanism mode, the arm's work on the device from 200° down to
  20° against the elastic energy the frame stores, |W − ΔU| / ΔU, %;
- with the inclined shoulder axis, out_of_plane_force_N_max and
  out_of_plane_vs_analytic_pct: the largest force the element puts on the frame top
  across the frame's plane, in the MJCF (DeviceState.out_of_plane_force_N), and its
  largest difference from the analytic chain's (ChainState.out_of_plane_force_N), %
  of the analytic maximum (worst B_a).

With human=True, the device worn by the human model in pure flexion 180° → 20° adds,
per setting and mode, the support at the human shoulder against T(θ) (exosim.model.
compose). The figure is the paper's Figure A1 redrawn: the MJCF chain beside the beam.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exosim.exo.chain_deflection import deflection_error_table
from exosim.exo.chain_fit import SINGLE_REVOLUTE_ARC_M, fit_hinge_chain
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import SupportProfile, support_profile
from exosim.exo.skelex import DeviceSetting, SkelexChain
from exosim.model.device import DeviceOptions, SupportMode, fitted_frame
from exosim.model.standalone_device import DeviceSweep, build_device, solve_device

__all__ = [
    "CHECK_ANGLES_DEG",
    "COMPARE_RANGE_DEG",
    "DeviceCheck",
    "HumanCheck",
    "check_device",
    "check_human",
    "main_lines",
    "plot_chain_beside_beam",
]

CHECK_ANGLES_DEG = np.arange(200.0, 19.99, -1.0)
"""The standalone sweep: from the device's most open angle down to its stop (paper 2.3,
3.1), 1° steps, the path of the energy check."""

COMPARE_RANGE_DEG = (30.0, 180.0)
"""Where the mechanism must agree with the analytic profile (within 5 % of
the maximum across 30°–180°)."""

HUMAN_ANGLES_DEG = np.arange(180.0, 19.99, -5.0)
"""Pure flexion of both arms for the check on the human: the human model's shoulder
elevation reaches 180°."""


@dataclasses.dataclass(frozen=True)
class DeviceCheck:
    """The standalone device's check for one B_c, over the B_a values given.

    Attributes:
        bc_mm: cable arm B_c [mm].
        ba_mm: the B_a values checked [mm].
        chain_error_pct_max: fitted chain, largest |eq. 12 error|, % of beam length.
        single_revolute_error_pct_max: the paper's single revolute, the same.
        mechanism_vs_profile_pct_max: largest |T_mechanism − T_analytic| over 30°–180°,
            % of the analytic maximum there (worst B_a).
        energy_error_pct: |W − ΔU| / ΔU along 200° → 20°, % (worst B_a).
        converged: every angle of every sweep converged.
        out_of_plane_force_N_max: inclined axis: largest |out-of-plane force| in the
            MJCF [N] (worst B_a); None for the planar device.
        out_of_plane_vs_analytic_pct: inclined axis: largest |MJCF − analytic| of that
            force, % of the analytic maximum (worst B_a); None for the planar device.
        sweeps: (len(ba_mm),) the mechanism-mode sweeps.
        profiles: (len(ba_mm),) the analytic profiles on the same angles.
    """

    bc_mm: float
    ba_mm: tuple[float, ...]
    chain_error_pct_max: float
    single_revolute_error_pct_max: float
    mechanism_vs_profile_pct_max: float
    energy_error_pct: float
    converged: bool
    sweeps: tuple[DeviceSweep, ...]
    profiles: tuple[SupportProfile, ...]
    out_of_plane_force_N_max: float | None = None
    out_of_plane_vs_analytic_pct: float | None = None

    def summary(self) -> dict[str, float]:
        """The JSON object of `exosim device check --json` (the out-of-plane keys only
        for the inclined axis)."""
        out = {
            "bc_mm": self.bc_mm,
            "chain_error_pct_max": self.chain_error_pct_max,
            "single_revolute_error_pct_max": self.single_revolute_error_pct_max,
            "mechanism_vs_profile_pct_max": self.mechanism_vs_profile_pct_max,
            "energy_error_pct": self.energy_error_pct,
        }
        if self.out_of_plane_force_N_max is not None:
            out["out_of_plane_force_N_max"] = self.out_of_plane_force_N_max
            out["out_of_plane_vs_analytic_pct"] = self.out_of_plane_vs_analytic_pct
        return out


def profile_difference_pct(sweep: DeviceSweep, profile: SupportProfile) -> float:
    """Largest |T_sweep − T_profile| over COMPARE_RANGE_DEG, % of the profile's maximum
    there; the two on the same angles."""
    angles = sweep.angles_deg
    lo, hi = COMPARE_RANGE_DEG
    inside = (angles >= lo - 1e-9) & (angles <= hi + 1e-9)
    reference = profile.support_torque_Nm[inside]
    difference = np.abs(sweep.support_torque_Nm - profile.support_torque_Nm)[inside]
    return float(100 * difference.max() / np.abs(reference).max())


def out_of_plane_difference(sweep: DeviceSweep, profile: SupportProfile) -> tuple[float, float]:
    """The MJCF's largest |out-of-plane force| [N] and its largest difference from the
    analytic chain's, % of the analytic maximum; the two on the same angles."""
    mjcf = sweep.column("out_of_plane_force_N")
    analytic = np.array([state.out_of_plane_force_N for state in profile.states])
    return float(np.abs(mjcf).max()), float(
        100 * np.abs(mjcf - analytic).max() / np.abs(analytic).max()
    )


def energy_error_pct(sweep: DeviceSweep) -> float:
    """|W − ΔU| / |ΔU| along the sweep, % (DeviceSweep.energy_balance)."""
    work, stored = sweep.energy_balance()
    return float(100 * abs(work - stored) / abs(stored))


def check_device(
    bc_mm: Sequence[float],
    ba_mm: Sequence[float] = (160.0, 200.0),
    *,
    n_links: int = 10,
    params: SkelexParameters | None = None,
) -> list[DeviceCheck]:
    """The standalone check for each B_c at every B_a.

    Raises:
        SettingError: a B_c or B_a outside the device's range (checked before solving).
    """
    params = params if params is not None else load_parameters()
    settings = [[DeviceSetting.from_mm(bc, ba) for ba in ba_mm] for bc in bc_mm]
    analytic = SkelexChain(params)
    for row in settings:
        for setting in row:
            analytic.check_setting(setting)
    chain, _ = fitted_frame(params, n_links)
    single, _ = fit_hinge_chain(params, n_links=1, hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,))
    table = deflection_error_table(
        params,
        chain=chain,
        single_revolute=single,
        settings=[s for row in settings for s in row],
    )
    options = DeviceOptions(n_links=n_links, support_mode=SupportMode.MECHANISM)
    checks = []
    for bc, row in zip(bc_mm, settings, strict=True):
        sweeps, profiles = [], []
        for setting in row:
            device = build_device(setting, options=options, params=params)
            sweeps.append(solve_device(device, CHECK_ANGLES_DEG))
            profiles.append(support_profile(setting, CHECK_ANGLES_DEG, params=params))
        key = round(float(bc), 9)
        out_of_plane = {}
        if params.shoulder_axis_inclination_rad != 0.0:
            pairs = [out_of_plane_difference(s, p) for s, p in zip(sweeps, profiles, strict=True)]
            out_of_plane = {
                "out_of_plane_force_N_max": max(force for force, _ in pairs),
                "out_of_plane_vs_analytic_pct": max(pct for _, pct in pairs),
            }
        checks.append(
            DeviceCheck(
                bc_mm=float(bc),
                ba_mm=tuple(float(ba) for ba in ba_mm),
                chain_error_pct_max=table.chain_error_pct_max[key],
                single_revolute_error_pct_max=table.single_revolute_error_pct_max[key],
                mechanism_vs_profile_pct_max=max(
                    profile_difference_pct(s, p) for s, p in zip(sweeps, profiles, strict=True)
                ),
                energy_error_pct=max(energy_error_pct(s) for s in sweeps),
                converged=all(bool(s.converged.all()) for s in sweeps),
                sweeps=tuple(sweeps),
                profiles=tuple(profiles),
                **out_of_plane,
            )
        )
    return checks


# -- on the human ----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class HumanCheck:
    """The device worn by the human in pure flexion, one setting and mode.

    Attributes:
        bc_mm, ba_mm: the setting [mm].
        mode: the support mode.
        converged: every frame converged and none was flagged.
        device_vs_profile_pct_max: the support torque the device makes about its own
            shoulder axis against the analytic T(θ) at the device's angle θ, largest
            difference over 30°–180° of arm elevation, % of the analytic maximum.
        shoulder_vs_profile_pct_max: the cuff force's moment about the human's
            shoulder elevation axis against the same T(θ), % of the maximum.
        energy_error_pct: mechanism mode: the work of the arms on the cuffs against
            the energy stored in the frames and the belt, %; NaN in profile mode.
        ms_per_frame: mean solve time per frame [ms].
        iterations_max: most Newton steps in a frame.
    """

    bc_mm: float
    ba_mm: float
    mode: SupportMode
    converged: bool
    device_vs_profile_pct_max: float
    shoulder_vs_profile_pct_max: float
    energy_error_pct: float
    ms_per_frame: float
    iterations_max: int


def check_human(
    settings: Sequence[DeviceSetting],
    *,
    n_links: int = 10,
    params: SkelexParameters | None = None,
) -> list[HumanCheck]:
    """The pure-flexion check on the human for each setting in both modes (~5 s to
    build the human, then about a second per setting and mode)."""
    from exosim.model.compose import ComposeOptions, build_composed, flexion_pose
    from exosim.model.frame_equilibrium import solve_frames
    from exosim.model.human import HumanOptions, build_human_spec

    params = params if params is not None else load_parameters()
    spec, _ = build_human_spec(HumanOptions())
    lo, hi = COMPARE_RANGE_DEG
    inside = (HUMAN_ANGLES_DEG >= lo) & (HUMAN_ANGLES_DEG <= hi)
    out = []
    for setting in settings:
        full = support_profile(setting, params=params).support_torque_Nm
        peak = float(np.abs(full).max())
        for mode in SupportMode:
            options = ComposeOptions(device=DeviceOptions(n_links=n_links, support_mode=mode))
            composed = build_composed(setting, options, params=params, human_spec=spec.copy())
            poses = [flexion_pose(composed.model, a)[: composed.human_nq] for a in HUMAN_ANGLES_DEG]
            trajectory = solve_frames(composed, np.array(poses))
            theta = trajectory.column("shoulder_angle_deg")
            lo_deg, hi_deg = np.degrees(params.angle_range_rad)
            analytic = support_profile(
                setting, np.clip(theta[:, 0], lo_deg, hi_deg), params=params
            ).support_torque_Nm
            device = trajectory.column("device_torque_Nm")[:, 0]
            shoulder = trajectory.column("elevation_moment_Nm")[:, 0]
            energy = np.nan
            if mode is SupportMode.MECHANISM:
                cuff = trajectory.column("cuff_point_m")
                force = -trajectory.cuff_wrench[:, :, :3]  # the arms' force on the cuffs
                work = float(np.sum((force[1:] + force[:-1]) / 2 * np.diff(cuff, axis=0)))
                stored = trajectory.column("elastic_energy_J")
                energy = 100 * abs(work - (stored[-1] - stored[0])) / abs(stored[-1] - stored[0])
            out.append(
                HumanCheck(
                    bc_mm=setting.bc_m * 1000,
                    ba_mm=setting.ba_m * 1000,
                    mode=mode,
                    converged=bool(not trajectory.flagged.any()),
                    device_vs_profile_pct_max=float(
                        100 * np.abs(device - analytic)[inside].max() / peak
                    ),
                    shoulder_vs_profile_pct_max=float(
                        100 * np.abs(shoulder - analytic)[inside].max() / peak
                    ),
                    energy_error_pct=float(energy),
                    ms_per_frame=float(1000 * np.mean(trajectory.column("seconds"))),
                    iterations_max=int(max(f.status.iterations for f in trajectory.frames)),
                )
            )
    return out


# -- the figure ---------------------------------------------------------------------------


def plot_chain_beside_beam(
    checks: Sequence[DeviceCheck], path: Path, *, every_deg: float = 20.0
) -> None:
    """The paper's Figure A1 from the model: per setting, the co-rotational beam and the
    MJCF chain (its hinges) at every `every_deg` of shoulder angle, in the device's
    trunk frame (x anterior, y superior) [mm]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from exosim.review.figures import save_frame_panels

    pairs = [(s, p) for check in checks for s, p in zip(check.sweeps, check.profiles, strict=True)]
    figure, axes = plt.subplots(
        1, len(pairs), figsize=(4 * len(pairs), 5), squeeze=False, sharey=True
    )
    colours = plt.get_cmap("viridis")
    lo, hi = CHECK_ANGLES_DEG.min(), CHECK_ANGLES_DEG.max()
    for ax, (sweep, profile) in zip(axes[0], pairs, strict=True):
        for state, beam in zip(sweep.states, profile.states, strict=True):
            if not np.isclose(state.angle_deg % every_deg, 0.0):
                continue
            colour = colours((state.angle_deg - lo) / (hi - lo))
            outline = beam.beam.outline_m * 1000
            ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=3, alpha=0.35)
            points = state.points_m * 1000
            ax.plot(points[:, 0], points[:, 1], "o-", color=colour, lw=0.8, ms=2.5)
            centre = state.shoulder_centre_m * 1000
            ax.plot(*centre, "x", color=colour, ms=4)
        ax.set_title(f"{sweep.setting.label}\nbeam (wide), MJCF chain (dots)", fontsize=9)
    save_frame_panels(figure, axes, colours, (lo, hi), "shoulder angle [deg]", path)


# -- the command ------------------------------------------------------------------------


def main_lines(
    bc_mm: Sequence[float] = (20.0, 50.0),
    ba_mm: Sequence[float] = (160.0, 200.0),
    *,
    as_json: bool = False,
    n_links: int = 10,
    figure: Path | None = None,
    human: bool = False,
    params: SkelexParameters | None = None,
) -> list[str]:
    """The output of `exosim device check`, as lines to print.

    Args:
        bc_mm: B_c values [mm], one table row (JSON object) each.
        ba_mm: B_a values [mm] each B_c is checked at; a row reports the worst.
        as_json: one JSON array of objects with keys bc_mm, chain_error_pct_max,
            single_revolute_error_pct_max, mechanism_vs_profile_pct_max,
            energy_error_pct (and, with human, an array "human" beside them).
        n_links: links per frame.
        figure: write the Figure A1 redrawing here (PNG) if given.
        human: also check the device worn by the human in pure flexion (slower).
        params: device parameters; the project's calibrated Skelex 360 by default.

    Raises:
        SettingError: a B_c or B_a outside the device's range.
    """
    params = params if params is not None else load_parameters()
    checks = check_device(bc_mm, ba_mm, n_links=n_links, params=params)
    humans = []
    if human:
        settings = [DeviceSetting.from_mm(bc, ba) for bc in bc_mm for ba in ba_mm]
        humans = check_human(settings, n_links=n_links, params=params)
    if figure is not None:
        Path(figure).parent.mkdir(parents=True, exist_ok=True)
        plot_chain_beside_beam(checks, Path(figure))
    if as_json:
        rows: list[dict] = [check.summary() for check in checks]
        if human:
            return [
                json.dumps({"device": rows, "human": [_human_summary(h) for h in humans]}, indent=2)
            ]
        return [json.dumps(rows, indent=2)]
    ba_text = ", ".join(f"{ba:g}" for ba in ba_mm)
    inclined = params.shoulder_axis_inclination_rad != 0.0
    lines = [
        f"Skelex 360 in MJCF, {n_links} links per frame, worst of B_a = {ba_text} mm",
        f"{'B_c mm':>7} {'chain %':>8} {'1 joint %':>10} {'mech vs profile %':>18} "
        f"{'energy %':>9}  converged" + ("  out of plane N  vs analytic %" if inclined else ""),
    ]
    for c in checks:
        status = "yes" if c.converged else "NO"
        if inclined:
            status = (
                f"{status:<9}  {c.out_of_plane_force_N_max:14.2f}  "
                f"{c.out_of_plane_vs_analytic_pct:13.3f}"
            )
        lines.append(
            f"{c.bc_mm:7g} {c.chain_error_pct_max:8.3f} {c.single_revolute_error_pct_max:10.2f} "
            f"{c.mechanism_vs_profile_pct_max:18.3f} {c.energy_error_pct:9.4f}  {status}"
        )
    lines.append(
        "chain, 1 joint: eq. 12 deflection error, % of beam length; mech vs profile: "
        "30°–180°, % of the maximum; energy: 200° → 20°."
    )
    if inclined:
        lines.append(
            f"shoulder axis inclined {math.degrees(params.shoulder_axis_inclination_rad):g}° "
            f"(direction {math.degrees(params.shoulder_axis_direction_rad):g}°); out of plane: "
            "the element's largest force across the frame's plane and its difference from "
            "the analytic chain's, % of the analytic maximum."
        )
    if human:
        lines.append("")
        lines.append("on the human, pure flexion 180° → 20° (30°–180° compared), % of max T(θ):")
        lines.append(
            f"{'B_c mm':>7} {'B_a mm':>7} {'mode':>10} {'device %':>9} {'shoulder %':>11} "
            f"{'energy %':>9} {'ms/frame':>9}  converged"
        )
        for h in humans:
            energy = "—" if np.isnan(h.energy_error_pct) else f"{h.energy_error_pct:.2f}"
            lines.append(
                f"{h.bc_mm:7g} {h.ba_mm:7g} {h.mode.value:>10} "
                f"{h.device_vs_profile_pct_max:9.2f} {h.shoulder_vs_profile_pct_max:11.2f} "
                f"{energy:>9} {h.ms_per_frame:9.1f}  "
                f"{'yes' if h.converged else 'NO'}"
            )
    if figure is not None:
        lines.append(f"wrote {figure}")
    return lines


def _human_summary(h: HumanCheck) -> dict:
    return {
        "bc_mm": h.bc_mm,
        "ba_mm": h.ba_mm,
        "mode": h.mode.value,
        "converged": h.converged,
        "device_vs_profile_pct_max": h.device_vs_profile_pct_max,
        "shoulder_vs_profile_pct_max": h.shoulder_vs_profile_pct_max,
        "energy_error_pct": None if np.isnan(h.energy_error_pct) else h.energy_error_pct,
        "ms_per_frame": h.ms_per_frame,
    }
