"""One trial, Free against Exo: the study's comparison for any motion.

The trial's joint motion (inverse kinematics of its markers, or a .mot of joint
angles) is analysed twice (`exosim.dynamics.analysis`): without the device (Free)
and with it at one setting (Exo). The summary gives, for the anterior deltoid
(DELT1) and each glenohumeral force component, the mean in both conditions and
the reduction in % as the mean and SD of the per-frame relative reduction
100·(|Free| − |Exo|)/|Free|, components by absolute value (the study's way, its
section 3.2), and beside it the reduction of the mean magnitudes. By default each
arm's figures are taken over its task phase (`exosim.comparison.reduction`: the frames whose
shoulder elevation is inside the device's range), or over every frame of a time
window when one is given; frames with a near-zero Free value are left out of the
per-frame ratio. What was left out, and why, is counted in the summary.

Support modes:
- ``profile`` (the study's method) and ``mechanism``: the device is worn
  (`exosim.model.compose`): per frame its static equilibrium on the prescribed human
  pose gives its wrench on each upper arm at the cuff and on the sacrum at the belt,
  and those loads enter the inverse dynamics. In ``profile`` the five-term Gaussian
  T(θ) acts at the shoulder-element hinge; in ``mechanism`` the cable and the
  fitted back frame make the support.
- ``ideal``: T(θ) about each shoulder's elevation coordinate, θ the elevation in
  degrees held inside the device's range 20°–200° (below 20° the device rests on
  its mechanical stop, paper section 3.1). T is the device model's five-term
  Gaussian fit at the setting, or a file in `gauss5.json`'s format.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exosim.comparison.objectives import design_objectives
from exosim.comparison.reduction import FLOOR_ACTIVATION, FLOOR_FORCE_N, reduction, task_phase
from exosim.comparison.support_mode import SupportMode
from exosim.dynamics.analysis import (
    ConditionLoads,
    ConditionResult,
    IdealTorque,
    analyse_condition,
    analyse_conditions,
)
from exosim.dynamics.inverse import BodyWrench, dynamics_model
from exosim.dynamics.recruitment import Criterion, RecruitmentSettings, SolveStatus
from exosim.errors import SettingError, TrialError
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import Gauss5, read_gauss5
from exosim.exo.skelex import DeviceSetting, check_setting_mm
from exosim.mocap.ik import IKResult
from exosim.mocap.kinematics import TrialKinematics
from exosim.model import HumanModel
from exosim.model.compose import ComposedModel, ComposeOptions
from exosim.model.composed_cache import load_composed
from exosim.model.device import DeviceOptions
from exosim.model.device import SupportMode as DeviceSupportMode
from exosim.model.device_frames import DeviceFrames, device_frames
from exosim.model.equilibrium_steps import solve_frames_in_step
from exosim.model.frame_equilibrium import FrameStatus, Trajectory
from exosim.model.gauss5_cache import cached_setting_gauss5
from exosim.model.myoarm import side_name

__all__ = [
    "SIDE_PREFIX",
    "ComparisonResult",
    "DeviceFlags",
    "SupportMode",
    "TrialSettings",
    "compare",
    "comparison_frames",
    "device_loads",
    "free_condition",
    "prepare_support",
    "selected_frames",
    "summary",
    "support_torque",
    "trial_window",
]

DEVICE_RANGE_DEG = (20.0, 200.0)  # paper 3.1: mechanical stop at 20°; recorded to 200°
SIDE_PREFIX = {"r": "", "l": "_l"}
GH_COMPONENTS = ("infero_superior", "antero_posterior", "distraction")


@dataclass(frozen=True)
class TrialSettings:
    """The comparison's settings.

    Attributes:
        bc_mm, ba_mm: the device setting [mm].
        support_mode: how the support acts.
        criterion, stability, passive_forces: static optimisation (see
            `RecruitmentSettings`).
        window_s: (start, end) of the frames summarised [s]; None for all.
        support_profile: a gauss5.json-format file to use as T(θ) instead of the
            device model's fit (ideal mode).
        calibration: the device's calibrated values from this file (calibrated.toml's
            format, e.g. calibrated_inclined.toml); None for models/skelex/calibrated.toml.
    """

    bc_mm: float = 35.0
    ba_mm: float = 160.0
    support_mode: SupportMode = SupportMode.PROFILE
    criterion: Criterion = Criterion.POLY3
    stability: bool = True
    passive_forces: bool = False
    window_s: tuple[float, float] | None = None
    support_profile: Path | None = None
    calibration: Path | None = None

    def __post_init__(self) -> None:
        check_setting_mm(self.bc_mm, self.ba_mm, self.device_parameters())
        if self.support_profile is not None and self.support_mode is not SupportMode.IDEAL:
            raise SettingError(
                "--support-profile sets T(θ) of the ideal mode; use --support-mode ideal with it."
            )
        if self.window_s is not None and not self.window_s[0] < self.window_s[1]:
            raise SettingError(
                f"The window {self.window_s[0]}–{self.window_s[1]} s is empty; give START < END."
            )

    def device_parameters(self) -> SkelexParameters:
        """The device's parameters, from `calibration` when given.

        Raises:
            ModelError: the calibration file is missing or malformed.
        """
        return load_parameters(calibration=self.calibration)


@dataclass(frozen=True)
class ComparisonResult:
    """Both conditions of one trial, and what was compared."""

    name: str
    settings: TrialSettings
    kinematics: TrialKinematics
    free: ConditionResult
    exo: ConditionResult
    window: np.ndarray  # (n,) frames inside the window
    sides: tuple[str, ...]
    device_flag: DeviceFlags | None = None  # worn modes
    device: DeviceFrames | None = None  # worn modes: the device's geometry per frame

    @property
    def device_flagged(self) -> np.ndarray | None:
        """(n,) the device's equilibrium is not clean (worn modes), else None."""
        return None if self.device_flag is None else self.device_flag.flagged


@dataclass(frozen=True)
class DeviceFlags:
    """Per frame, what became of the worn device's equilibrium.

    Attributes:
        status: (n,) `FrameStatus` values (``converged``, ``not converged``, ``cuff
            cannot reach the arm``).
        reason: (n,) why the frame is flagged, one sentence; empty when it is not.
    """

    status: tuple[str, ...]
    reason: tuple[str, ...]

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory) -> DeviceFlags:
        """The flags of each frame of a solved trajectory."""
        status = tuple(frame.flag.value for frame in trajectory.frames)
        reason = tuple(
            ""
            if frame.flag is FrameStatus.CONVERGED
            else frame.message or "the device's equilibrium did not converge"
            for frame in trajectory.frames
        )
        return cls(status=status, reason=reason)

    @property
    def flagged(self) -> np.ndarray:
        """(n,) True where the frame is flagged."""
        return np.array([s != FrameStatus.CONVERGED.value for s in self.status], dtype=bool)


def support_torque(settings: TrialSettings) -> Gauss5:
    """T(θ) for the ideal mode: the given file's fit, or the device model's at the setting.

    Raises:
        SettingError: the file cannot be read or is not in gauss5.json's format.
    """
    if settings.support_profile is not None:
        return read_gauss5(settings.support_profile)
    return cached_setting_gauss5(
        DeviceSetting.from_mm(settings.bc_mm, settings.ba_mm), settings.device_parameters()
    )


def free_condition(human: HumanModel, kinematics: TrialKinematics, settings: TrialSettings):
    """The Free condition: the motion without the device (shared by every setting)."""
    return analyse_condition(
        human,
        kinematics.qpos,
        kinematics.qvel,
        kinematics.qacc,
        kinematics.times_s,
        settings=_recruitment(settings),
    )


def _recruitment(settings: TrialSettings) -> RecruitmentSettings:
    return RecruitmentSettings(
        criterion=settings.criterion,
        stability=settings.stability,
        passive_forces=settings.passive_forces,
    )


def compare(
    human: HumanModel,
    kinematics: TrialKinematics,
    name: str,
    settings: TrialSettings,
    *,
    sides: tuple[str, ...] = ("r", "l"),
    free: ConditionResult | None = None,
    progress: Callable[[int], None] | None = None,
    window: np.ndarray | None = None,
    device_geometry: bool = True,
) -> ComparisonResult:
    """Analyse the motion without and with the device.

    Args:
        free: the Free condition if already computed (same criterion and stability).
        progress: called with the number of frames done: of the worn device's
            equilibrium, then of the analysis (`comparison_frames` in all).
        window: (n,) the motion's frames inside the settings' window, when the motion
            is a run of a longer trial (`trial_window` of the whole trial checked it);
            None to compute and check it here.
        device_geometry: in the worn modes, the device's geometry at each frame (for
            the review files) in the result; False leaves it out (None).

    Raises:
        TrialError: the window holds no frame of the trial.
    """
    times = kinematics.times_s
    if window is None:
        window = trial_window(times, settings.window_s)
    motion = (kinematics.qpos, kinematics.qvel, kinematics.qacc, times)
    device_flag = device = None
    if settings.support_mode is SupportMode.IDEAL:
        fit = support_torque(settings)
        low, high = DEVICE_RANGE_DEG
        ideal = IdealTorque(torque_Nm=lambda theta: fit.torque_Nm(np.clip(theta, low, high)))
        load = ConditionLoads(ideal=ideal)
    else:
        wrenches, trajectory = device_loads(human, kinematics, settings, progress=progress)
        if device_geometry:
            device = device_frames(_worn_model(human, settings), kinematics.qpos, trajectory)
        device_flag = DeviceFlags.from_trajectory(trajectory)
        load = ConditionLoads(wrenches=wrenches)
    loads = (load,) if free is not None else (ConditionLoads(), load)  # Free shares the frames
    *computed, exo = analyse_conditions(
        human, *motion, settings=_recruitment(settings), loads=loads, progress=progress
    )
    free = free if free is not None else computed[0]
    return ComparisonResult(
        name=name,
        settings=settings,
        kinematics=kinematics,
        free=free,
        exo=exo,
        window=window,
        sides=sides,
        device_flag=device_flag,
        device=device,
    )


def trial_window(times_s: np.ndarray, window_s: tuple[float, float] | None) -> np.ndarray:
    """(n,) the frames inside the time window (every frame without one).

    Raises:
        TrialError: the window holds no frame.
    """
    if window_s is None:
        return np.ones(times_s.size, bool)
    start, end = window_s
    window = (times_s >= start) & (times_s <= end)
    if not window.any():
        raise TrialError(
            f"The window {start}–{end} s holds no frame of the trial, which runs "
            f"{times_s[0]:.2f}–{times_s[-1]:.2f} s; choose a window inside it."
        )
    return window


def comparison_frames(n_frames: int, settings: TrialSettings) -> int:
    """The frames `compare` reports to its `progress`: the analysis's, and in the worn
    modes the device's equilibrium's before them."""
    return n_frames * (1 if settings.support_mode is SupportMode.IDEAL else 2)


def device_loads(
    human: HumanModel,
    kinematics: TrialKinematics,
    settings: TrialSettings,
    *,
    progress: Callable[[int], None] | None = None,
) -> tuple[tuple[BodyWrench, ...], Trajectory]:
    """The worn device's wrenches on the humeri (cuffs) and the sacrum (belt), per frame.

    Returns:
        The three wrenches, and the device's equilibria (their flags and messages).
    """
    composed = _worn_model(human, settings)
    trajectory = solve_frames_in_step(composed, kinematics.qpos, progress=progress)
    cuff_points = trajectory.column("cuff_point_m")  # (n, 2, 3)
    cuffs = trajectory.cuff_wrench  # (n, 2, 6)
    belt = trajectory.belt_wrench  # (n, 6)
    cuff_wrenches = [
        BodyWrench(
            body=side_name("humerus_r", side),
            force_N=cuffs[:, i, :3],
            torque_Nm=cuffs[:, i, 3:],
            point_m=cuff_points[:, i],
        )
        for i, side in enumerate(("r", "l"))
    ]
    belt_wrench = BodyWrench(
        body="sacrum",
        force_N=belt[:, :3],
        torque_Nm=belt[:, 3:],
        point_m=trajectory.column("belt_point_m"),
    )
    wrenches = (*cuff_wrenches, belt_wrench)
    return wrenches, trajectory


def _worn_model(human: HumanModel, settings: TrialSettings) -> ComposedModel:
    """The human wearing the device at the setting (`load_composed`, cached)."""
    options = ComposeOptions(
        device=DeviceOptions(support_mode=DeviceSupportMode(settings.support_mode.value)),
        human=human.options,
    )
    return load_composed(
        DeviceSetting.from_mm(settings.bc_mm, settings.ba_mm),
        options,
        params=settings.device_parameters(),
    )


def prepare_support(human: HumanModel, settings: TrialSettings) -> None:
    """Make, once, what every comparison at `settings` reads, into its caches: the
    dynamics model, and the ideal mode's T(θ) or the worn device's model. Processes
    forked after it inherit them."""
    dynamics_model(human)
    if settings.support_mode is SupportMode.IDEAL:
        support_torque(settings)
    else:
        _worn_model(human, settings)


def _failed(condition: ConditionResult) -> np.ndarray:
    """(n,) a side's optimisation FAILED in the frame (its activations are NaN)."""
    return (condition.status == SolveStatus.FAILED).any(axis=1)


def _relaxed(condition: ConditionResult) -> np.ndarray:
    """(n,) a side's frame was solved with its stability facets relaxed (RELAXED)."""
    return (condition.status == SolveStatus.RELAXED).any(axis=1)


def _largest(values: np.ndarray) -> float:
    """The largest finite |value| (FAILED frames are NaN), NaN when there is none."""
    finite = np.abs(values[np.isfinite(values)])
    return float(finite.max()) if finite.size else float("nan")


def summary(result: ComparisonResult) -> dict:
    """The summary.json contents (keys as documented in the README)."""
    w = result.window
    times = result.kinematics.times_s[w]
    selected = selected_frames(result)
    out: dict = {
        "trial": result.name,
        "frames": int(w.sum()),
        "window_s": [float(times[0]), float(times[-1])],
        "setting": {
            "bc_mm": result.settings.bc_mm,
            "ba_mm": result.settings.ba_mm,
            "support_mode": result.settings.support_mode.value,
        },
        "criterion": result.settings.criterion.value,
        "stability": result.settings.stability,
        "passive_forces": result.settings.passive_forces,
        "selection": _selection(result, selected),
    }
    for i, side in enumerate(("r", "l")):
        if side not in result.sides:
            continue
        suffix = SIDE_PREFIX[side]
        s = selected[:, i]
        deltoid = result.free.muscles.index(f"DELT1{suffix}")
        out[f"anterior_deltoid{suffix}"] = reduction(
            result.free.activations[s, deltoid],
            result.exo.activations[s, deltoid],
            floor=FLOOR_ACTIVATION,
        )
        gh = "gh" if side == "r" else "gh_l"
        for c, component in enumerate(GH_COMPONENTS):
            out[f"{gh}_{component}"] = reduction(
                result.free.gh_N[s, i, c], result.exo.gh_N[s, i, c], floor=FLOOR_FORCE_N
            )
        out[f"{gh}_magnitude"] = reduction(
            result.free.gh_magnitude_N[s, i], result.exo.gh_magnitude_N[s, i], floor=FLOOR_FORCE_N
        )
    out["objectives"] = design_objectives(result, selected)
    out["flagged_frames"] = {
        "free": int(result.free.flagged[w].sum()),
        "exo": int(result.exo.flagged[w].sum()),
    }
    if result.device_flag is not None:
        status = np.array(result.device_flag.status)[w]
        out["flagged_frames"]["device"] = int(result.device_flag.flagged[w].sum())
        out["flagged_frames"]["device_not_converged"] = int(
            (status == FrameStatus.NOT_CONVERGED.value).sum()
        )
        out["flagged_frames"]["device_cuff_unreachable"] = int(
            (status == FrameStatus.CUFF_UNREACHABLE.value).sum()
        )
    out["failed_frames"] = {
        "free": int(_failed(result.free)[w].sum()),
        "exo": int(_failed(result.exo)[w].sum()),
    }
    out["relaxed_frames"] = {
        "free": int(_relaxed(result.free)[w].sum()),
        "exo": int(_relaxed(result.exo)[w].sum()),
    }
    out["relaxation_max_N"] = {
        "free": float(result.free.relaxation_N[w].max(initial=0.0)),
        "exo": float(result.exo.relaxation_N[w].max(initial=0.0)),
    }
    out["reserve_max_Nm"] = {
        "free": _largest(result.free.reserves_Nm[w]),
        "exo": _largest(result.exo.reserves_Nm[w]),
    }
    if result.kinematics.ik is not None:
        out["inverse_kinematics"] = _ik_summary(result.kinematics.ik, result.kinematics.times_s)
    return out


def _ik_summary(ik: IKResult, times_s: np.ndarray) -> dict:
    """How closely the model's markers follow the measured ones, over the whole trial."""
    rms_mm = 1000.0 * ik.rms_m
    finite = np.isfinite(rms_mm)
    worst = int(np.argmax(np.where(finite, rms_mm, -np.inf))) if finite.any() else 0
    return {
        "frames": int(rms_mm.size),
        "marker_rms_mean_mm": float(np.mean(rms_mm[finite])) if finite.any() else float("nan"),
        "marker_rms_max_mm": float(rms_mm[worst]) if finite.any() else float("nan"),
        "marker_rms_max_at_s": float(times_s[worst]),
        "marker_error_max_mm": _largest(1000.0 * ik.max_m),
        "flagged_frames": int(ik.flagged.sum()),
    }


def selected_frames(result: ComparisonResult) -> np.ndarray:
    """(n, 2) the frames each arm's figures are taken over.

    With a time window, every frame inside it; without, the task phase
    (`exosim.comparison.reduction.task_phase`: the arm's elevation inside the device's range).
    """
    if result.settings.window_s is not None:
        return np.repeat(result.window[:, None], 2, axis=1)
    return task_phase(result.free.shoulder_elevation_deg, DEVICE_RANGE_DEG) & result.window[:, None]


def _selection(result: ComparisonResult, selected: np.ndarray) -> dict:
    """What was summarised and what was left out: a flat dict (one batch column each)."""
    low, high = DEVICE_RANGE_DEG
    out: dict = {
        "rule": "window" if result.settings.window_s is not None else "task_phase",
        "elevation_range_deg_low": low,
        "elevation_range_deg_high": high,
        "floor_activation": FLOOR_ACTIVATION,
        "floor_force_N": FLOOR_FORCE_N,
    }
    elevation = result.free.shoulder_elevation_deg
    for i, side in enumerate(("r", "l")):
        if side not in result.sides:
            continue
        left_out = result.window & ~selected[:, i]
        out[f"frames_{side}"] = int(selected[:, i].sum())
        out[f"below_range_{side}"] = int((left_out & (elevation[:, i] < low)).sum())
        out[f"above_range_{side}"] = int((left_out & (elevation[:, i] > high)).sum())
    return out
