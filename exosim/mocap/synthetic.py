"""The bundled trials: synthetic motion capture generated from the human model.

The study's recording is not public, so exosim ships trials it makes itself:
known joint angles drive the default human model (1.75 m, 75 kg), its
Plug-in-Gait marker sites give the markers, and soft-tissue-like noise and
occlusion gaps are added. Every number below is a choice, made to resemble an
overhead screwing task as the study describes it (arms raised to about
100°–130°, forearm turning a screwdriver) and a slow arm-elevation sweep.

Noise: each marker moves on its own by band-limited Gaussian noise (white noise
through a zero-lag 2 Hz low-pass, scaled to 2 mm RMS in 3D). The values are chosen:
a mild soft-tissue artefact, slow as artefact is, next to the millimetres to
centimetres that Leardini et al. (2005, Gait Posture 21:212-225) review.

`write_bundled_trials(folder)` writes the files listed in `BUNDLED`; the same
seed gives the same files.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from scipy.signal import butter, sosfiltfilt

from exosim.mocap.io import write_c3d
from exosim.mocap.opensim_files import JointAngles, write_mot
from exosim.mocap.trial import Trial
from exosim.model import HumanModel, load_human
from exosim.model.coordinates import coordinate_names, coordinates_from_qpos, qpos_from_coordinates

__all__ = [
    "BUNDLED",
    "SyntheticTrial",
    "arm_elevation_sweep",
    "overhead_screwing",
    "write_bundled_trials",
]

RATE_HZ = 100.0
NOISE_RMS_M = 0.002
NOISE_BANDWIDTH_HZ = 2.0
SEED = 20240613


@dataclass(frozen=True)
class SyntheticTrial:
    """A generated trial and the joint angles that made it."""

    trial: Trial
    truth: JointAngles


def _ramp(t: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    """0 before `start_s`, 1 after `end_s`, a half-cosine in between."""
    x = np.clip((t - start_s) / (end_s - start_s), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def _raised(t: np.ndarray, up: tuple[float, float], down: tuple[float, float]) -> np.ndarray:
    """0 → 1 over `up`, 1 → 0 over `down` [s]."""
    return _ramp(t, *up) - _ramp(t, *down)


def overhead_screwing_angles(t: np.ndarray) -> dict[str, np.ndarray]:
    """Coordinate name -> values [rad, m] of the overhead screwing task at times `t` [s].

    Standing; both arms rise over 3–5 s to 120° (right) and 110° (left) elevation in a
    plane 80° from abduction, elbows flexed to 80° and 60°; held to 16 s with 4° of
    sway; the right forearm turns ±50° at 1 Hz while the left holds the workpiece;
    lowered over 16–18 s; 20 s in all.
    """
    deg = np.deg2rad
    up = _raised(t, (3.0, 5.0), (16.0, 18.0))
    hold = _raised(t, (5.0, 5.5), (15.5, 16.0))
    sway = np.sin(2 * np.pi * 0.25 * t)
    return {
        "pelvis_tx": 0.005 * np.sin(2 * np.pi * 0.2 * t),
        "pelvis_ty": 0.003 * np.sin(2 * np.pi * 0.13 * t + 1.0),
        "pelvis_rotation": deg(2.0) * np.sin(2 * np.pi * 0.1 * t),
        "lumbar_extension": deg(-3.0) * up + deg(1.0) * np.sin(2 * np.pi * 0.15 * t),
        "elv_angle_r": np.full_like(t, deg(80.0)),
        "shoulder_elv_r": deg(10.0) + deg(110.0) * up + deg(4.0) * hold * sway,
        "shoulder_rot_r": deg(10.0) * up,
        "elbow_flexion_r": deg(10.0) + deg(70.0) * up,
        "pro_sup_r": deg(50.0) * hold * np.sin(2 * np.pi * 1.0 * t),
        "elv_angle_l": np.full_like(t, deg(80.0)),
        "shoulder_elv_l": deg(10.0) + deg(100.0) * up + deg(3.0) * hold * np.sin(0.9 * t + 2.0),
        "shoulder_rot_l": deg(5.0) * up,
        "elbow_flexion_l": deg(10.0) + deg(50.0) * up,
        "pro_sup_l": deg(40.0) * up,
    }


def arm_elevation_sweep_angles(t: np.ndarray) -> dict[str, np.ndarray]:
    """Coordinate name -> values [rad, m]: both arms from 20° to 180° flexion and back.

    Plane of elevation 90° (flexion), up over 1–10 s and down over 11–20 s, elbows at
    10°, forearms neutral; 21 s in all.
    """
    deg = np.deg2rad
    elevation = deg(20.0) + deg(160.0) * _raised(t, (1.0, 10.0), (11.0, 20.0))
    return {
        "elv_angle_r": np.full_like(t, deg(90.0)),
        "shoulder_elv_r": elevation,
        "elbow_flexion_r": np.full_like(t, deg(10.0)),
        "elv_angle_l": np.full_like(t, deg(90.0)),
        "shoulder_elv_l": elevation,
        "elbow_flexion_l": np.full_like(t, deg(10.0)),
    }


# (label, start [s], length [s]) of the occlusion gaps of the screwing trial: short
# ones a spline fills, and one (RFIN, 0.3 s) longer than the default fill limit.
SCREWING_GAPS = (
    ("RFIN", 7.3, 0.09),
    ("LWRB", 9.1, 0.08),
    ("RELB", 12.4, 0.05),
    ("RFIN", 14.0, 0.3),
)


def synthesize(
    name: str,
    angles: dict[str, np.ndarray],
    t: np.ndarray,
    *,
    human: HumanModel,
    gaps: tuple[tuple[str, float, float], ...] = (),
    seed: int = SEED,
) -> SyntheticTrial:
    """Markers of `human` driven by `angles` at times `t`, with noise and gaps."""
    model = human.model
    names = tuple(angles)
    values = np.column_stack([angles[n] for n in names])
    qpos = qpos_from_coordinates(
        model, human.coupling, names, values, default_qpos=human.default_qpos()
    )
    labels = human.marker_set.labels
    sites = [model.site(f"marker_{label}").id for label in labels]
    data = mujoco.MjData(model)
    markers = np.empty((t.size, len(labels), 3))
    for frame in range(t.size):
        data.qpos[:] = qpos[frame]
        mujoco.mj_kinematics(model, data)
        markers[frame] = data.site_xpos[sites]
    rng = np.random.default_rng(seed)
    rate_hz = 1.0 / (t[1] - t[0])
    sos = butter(4, NOISE_BANDWIDTH_HZ, fs=rate_hz, output="sos")
    # Filter a longer record and keep its middle: the filter's start-up at the ends
    # would otherwise inflate the noise there (to 12 mm in the first frame).
    margin = int(2.0 * rate_hz)
    white = rng.standard_normal((t.size + 2 * margin, *markers.shape[1:]))
    noise = sosfiltfilt(sos, white, axis=0)[margin:-margin]
    noise *= NOISE_RMS_M / np.sqrt(np.mean(np.sum(noise**2, axis=2)))
    markers += noise
    for label, start_s, length_s in gaps:
        frames = (t >= start_s) & (t < start_s + length_s)
        markers[frames, labels.index(label)] = np.nan
    truth = JointAngles(
        names=coordinate_names(model), times_s=t, values=coordinates_from_qpos(model, qpos)
    )
    trial = Trial(name=name, marker_labels=labels, markers_m=markers, rate_hz=rate_hz)
    return SyntheticTrial(trial=trial, truth=truth)


def overhead_screwing(human: HumanModel | None = None) -> SyntheticTrial:
    """The bundled overhead screwing trial (20 s at 100 Hz)."""
    t = np.arange(int(20.0 * RATE_HZ)) / RATE_HZ
    human = human or load_human()
    return synthesize(
        "overhead_screwing", overhead_screwing_angles(t), t, human=human, gaps=SCREWING_GAPS
    )


def arm_elevation_sweep(human: HumanModel | None = None) -> SyntheticTrial:
    """The bundled arm elevation sweep (21 s at 100 Hz)."""
    t = np.arange(int(21.0 * RATE_HZ)) / RATE_HZ
    human = human or load_human()
    return synthesize("arm_elevation_sweep", arm_elevation_sweep_angles(t), t, human=human)


BUNDLED = {"overhead_screwing": overhead_screwing, "arm_elevation_sweep": arm_elevation_sweep}


def write_bundled_trials(folder: Path) -> list[Path]:
    """Write every bundled trial as NAME.c3d (mm) and NAME_truth.mot (degrees)."""
    folder = Path(folder)
    written = []
    for name, make in BUNDLED.items():
        generated = make()
        write_c3d(folder / f"{name}.c3d", generated.trial, units="mm")
        write_mot(folder / f"{name}_truth.mot", generated.truth, in_degrees=True)
        written += [folder / f"{name}.c3d", folder / f"{name}_truth.mot"]
    return written
