"""OpenSim 4.6 reference values for exosim's Free/Exo comparison on MoBL-ARMS.

Run with a Python that has the `opensim` package (4.6), not exosim's:

    python make_reference.py [--model MoBL_ARMS_model_for_mujoco.osim] [--out DIR]
                             [--cases overhead rest ...] [--work DIR] [--jobs 2]
                             [--reuse-so]

For every case it writes the motion as a .mot (MoBL-ARMS coordinate names, degrees,
100 Hz; independent and coupled coordinates), then for Free and Exo runs OpenSim's
StaticOptimization and, on its muscle and reserve forces, JointReaction for the
glenohumeral joint (`shoulder2`, humerus in its parent), and writes:

- `<case>.mot`: the motion.
- `activations.csv`: case, condition, muscle, mean_activation, max_activation.
- `summary.csv`: case, condition, frames, the 22 shoulder/elbow muscles' mean
  activation, GH force magnitude (mean, max), reserves' largest magnitude, support
  torque (mean), seconds per frame of StaticOptimization.
- `frames.csv`: per frame, shoulder_elv, DELT1-3, SUPSP, INFSP, GH force, reserves, support.
- `forces.csv`: every 10th frame, the GH force magnitude and the 22 muscles' forces
  [N] that StaticOptimization gave JointReaction.
- `gh_force.csv`: case, condition, mean GH force components on the humerus, in
  ground and in the scapula frame.

This file imports no exosim code.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import math
import multiprocessing
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

HERE = Path(__file__).resolve().parent
DEFAULT_MODEL = (
    HERE.parents[2] / "shared" / "reference" / "mobl-arms" / "MoBL_ARMS_model_for_mujoco.osim"
)
RATE_HZ = 100.0
INDEPENDENT = (
    "elv_angle",
    "shoulder_elv",
    "shoulder_rot",
    "elbow_flexion",
    "pro_sup",
    "deviation",
    "flexion",
)
MUSCLES_22 = (
    "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 "
    "CORB TRIlong TRIlat TRImed BIClong BICshort BRA BRD"
).split()
PER_FRAME_MUSCLES = ("DELT1", "DELT2", "DELT3", "SUPSP", "INFSP")
FORCES_EVERY_FRAMES = 10  # forces.csv: every 10th frame (0.1 s)
RESERVE_OPTIMAL_FORCE_NM = 1.0
GH_JOINT = "shoulder2"  # humphant1 -> humerus; the phantoms before it weigh 1e-4 kg
# Support torque about shoulder_elv, θ in degrees: A·exp(−((θ − B)/C)²).
SUPPORT_A_NM, SUPPORT_B_DEG, SUPPORT_C_DEG = 6.5, 87.0, 45.0
SUPPORT_NAME = "exo_support_shoulder_elv"


@dataclass(frozen=True)
class Case:
    """One motion: independent coordinates [deg] as functions of time [s]."""

    name: str
    description: str
    duration_s: float
    angles_deg: Callable[[np.ndarray], dict[str, np.ndarray]]


def _const(t: np.ndarray, value: float) -> np.ndarray:
    return np.full_like(t, value)


def _ramp(t: np.ndarray, start: float, end: float, duration_s: float) -> np.ndarray:
    """Half-cosine from start to end over duration_s (zero speed at both ends)."""
    return start + (end - start) * 0.5 * (1.0 - np.cos(np.pi * t / duration_s))


def _pose(t: np.ndarray, **angles: np.ndarray | float) -> dict[str, np.ndarray]:
    out = {name: _const(t, 0.0) for name in INDEPENDENT}
    for name, value in angles.items():
        out[name] = value if isinstance(value, np.ndarray) else _const(t, value)
    return out


CASES = (
    Case(
        "overhead",
        "overhead work: elv_angle 70, shoulder_elv 110 ± 10 (sinusoid, 0.25 Hz), elbow 90",
        4.0,
        lambda t: _pose(
            t,
            elv_angle=70.0,
            shoulder_elv=110.0 + 10.0 * np.sin(2 * np.pi * 0.25 * t),
            elbow_flexion=90.0,
        ),
    ),
    Case(
        "rest",
        "arm at rest: elv_angle 70, shoulder_elv 20, elbow 20, held",
        2.0,
        lambda t: _pose(t, elv_angle=70.0, shoulder_elv=20.0, elbow_flexion=20.0),
    ),
    Case(
        "flexion",
        "sagittal flexion: elv_angle 90, shoulder_elv 30 -> 150 (half-cosine), elbow 20",
        4.0,
        lambda t: _pose(
            t, elv_angle=90.0, shoulder_elv=_ramp(t, 30.0, 150.0, 4.0), elbow_flexion=20.0
        ),
    ),
    Case(
        "abduction",
        "coronal abduction: elv_angle 0, shoulder_elv 30 -> 150 (half-cosine), elbow 20",
        4.0,
        lambda t: _pose(
            t, elv_angle=0.0, shoulder_elv=_ramp(t, 30.0, 150.0, 4.0), elbow_flexion=20.0
        ),
    ),
    Case(
        "rotation",
        "axial rotation: elv_angle 20, shoulder_elv 90, shoulder_rot -60 -> 10 (half-cosine), "
        "elbow 90",
        4.0,
        lambda t: _pose(
            t,
            elv_angle=20.0,
            shoulder_elv=90.0,
            shoulder_rot=_ramp(t, -60.0, 10.0, 4.0),
            elbow_flexion=90.0,
        ),
    ),
    Case(
        "reach",
        "forward reach: elv_angle 30 -> 100, shoulder_elv 40 -> 120, shoulder_rot -30, "
        "elbow 90 -> 30 (half-cosines)",
        4.0,
        lambda t: _pose(
            t,
            elv_angle=_ramp(t, 30.0, 100.0, 4.0),
            shoulder_elv=_ramp(t, 40.0, 120.0, 4.0),
            shoulder_rot=-30.0,
            elbow_flexion=_ramp(t, 90.0, 30.0, 4.0),
        ),
    ),
    Case(
        "across",
        "across the body: elv_angle 110, shoulder_elv 60 -> 105 (half-cosine), "
        "shoulder_rot -20, elbow 90",
        4.0,
        lambda t: _pose(
            t,
            elv_angle=110.0,
            shoulder_elv=_ramp(t, 60.0, 105.0, 4.0),
            shoulder_rot=-20.0,
            elbow_flexion=90.0,
        ),
    ),
)


def support_torque_Nm(theta_deg: np.ndarray) -> np.ndarray:
    """The Exo support torque about shoulder_elv [N·m] at shoulder_elv [deg]."""
    return SUPPORT_A_NM * np.exp(-(((theta_deg - SUPPORT_B_DEG) / SUPPORT_C_DEG) ** 2))


# --------------------------------------------------------------------------- model


def patched_model(model_path: Path) -> osim.Model:
    """The model with max_contraction_velocity 0 replaced by 10 (0 makes F–V singular)."""
    model = osim.Model(str(model_path))
    muscles = model.updMuscles()
    for i in range(muscles.getSize()):
        muscle = muscles.get(i)
        if muscle.getMaxContractionVelocity() == 0.0:
            muscle.setMaxContractionVelocity(10.0)
    return model


def add_reserves(model: osim.Model) -> list[str]:
    """A CoordinateActuator of 1 N·m optimal force on each independent coordinate."""
    names = []
    for coord in INDEPENDENT:
        actuator = osim.CoordinateActuator(coord)
        name = f"reserve_{coord}"
        actuator.setName(name)
        actuator.setOptimalForce(RESERVE_OPTIMAL_FORCE_NM)
        actuator.setMinControl(-math.inf)
        actuator.setMaxControl(math.inf)
        model.addForce(actuator)
        names.append(name)
    return names


def add_support(model: osim.Model) -> None:
    """The support torque as a prescribed generalized force on shoulder_elv.

    ExpressionBasedCoordinateForce is a Force, not an Actuator: StaticOptimization
    treats it as known (like gravity and the passive forces), it does not optimise it.
    """
    deg = 180.0 / math.pi
    expression = f"{SUPPORT_A_NM}*exp(-((q*{deg:.15g}-{SUPPORT_B_DEG})/{SUPPORT_C_DEG})^2)"
    force = osim.ExpressionBasedCoordinateForce("shoulder_elv", expression)
    force.setName(SUPPORT_NAME)
    model.addForce(force)


def coupled_coordinates(
    model: osim.Model, angles_deg: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """The dependent coordinates [deg] from the model's CoordinateCouplerConstraints."""
    out = {}
    constraints = model.getConstraintSet()
    for i in range(constraints.getSize()):
        coupler = osim.CoordinateCouplerConstraint.safeDownCast(constraints.get(i))
        if coupler is None:
            continue
        independent = coupler.getIndependentCoordinateNames().get(0)
        function = coupler.getFunction()
        x = np.radians(angles_deg[independent])
        values = [function.calcValue(osim.Vector(1, float(v))) for v in x]
        out[coupler.getDependentCoordinateName()] = np.degrees(np.asarray(values))
    return out


# --------------------------------------------------------------------------- files


def write_mot(path: Path, name: str, times_s: np.ndarray, columns: dict[str, np.ndarray]) -> None:
    labels = ["time", *columns]
    lines = [
        name,
        "version=1",
        f"nRows={len(times_s)}",
        f"nColumns={len(labels)}",
        "inDegrees=yes",
        "endheader",
        "\t".join(labels),
    ]
    for k, t in enumerate(times_s):
        lines.append("\t".join([f"{t:.4f}", *(f"{columns[c][k]:.6f}" for c in columns)]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def read_sto(path: Path) -> tuple[list[str], np.ndarray]:
    """Column labels and the (n_rows, n_columns) data of an OpenSim .sto file."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader") + 1
    labels = lines[start].split("\t")
    data = np.array(
        [[float(v) for v in line.split("\t")] for line in lines[start + 1 :] if line.strip()]
    )
    return labels, data


def actuator_columns(src: Path, dst: Path, model: osim.Model) -> None:
    """Copy StaticOptimization's force file keeping only the model's actuators.

    The file also lists the passive forces (with several columns all named
    PotentialEnergy) and the support; given to JointReaction as it is, that gives
    NaN reactions at some frames (every frame when a column is constant, as in a
    held pose). The passive forces and the support are not actuators: JointReaction
    computes them from the state either way.
    """
    actuators = model.getActuators()
    names = {actuators.get(i).getName() for i in range(actuators.getSize())}
    lines = src.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    labels = lines[end + 1].split("\t")
    keep = [j for j, label in enumerate(labels) if j == 0 or label in names]
    header = [
        f"nColumns={len(keep)}" if line.startswith("nColumns") else line
        for line in lines[: end + 1]
    ]
    body = ["\t".join(row.split("\t")[j] for j in keep) for row in lines[end + 1 :] if row.strip()]
    dst.write_text("\n".join(header + body) + "\n", encoding="utf-8")


# --------------------------------------------------------------------------- tools


def run_static_optimization(
    model_file: Path, mot: Path, work: Path, name: str, t_end: float
) -> None:
    tool = osim.AnalyzeTool()
    tool.setName(name)
    tool.setModelFilename(str(model_file))
    tool.setCoordinatesFileName(str(mot))
    tool.setLowpassCutoffFrequency(-1)  # the motions are analytic; no filtering
    tool.setInitialTime(0.0)
    tool.setFinalTime(t_end)
    tool.setResultsDir(str(work))
    so = osim.StaticOptimization()
    so.setName("StaticOptimization")
    so.setStartTime(0.0)
    so.setEndTime(t_end)
    so.setStepInterval(1)
    so.setUseModelForceSet(True)
    so.setActivationExponent(2)  # poly2, OpenSim's default
    so.setUseMusclePhysiology(True)
    so.setConvergenceCriterion(1e-4)
    so.setMaxIterations(100)
    tool.getAnalysisSet().cloneAndAppend(so)
    setup = work / f"{name}_so_setup.xml"
    tool.printToXML(str(setup))
    osim.AnalyzeTool(str(setup)).run()


def run_joint_reaction(
    model_file: Path, mot: Path, forces: Path, work: Path, name: str, t_end: float
) -> None:
    tool = osim.AnalyzeTool()
    tool.setName(name)
    tool.setModelFilename(str(model_file))
    tool.setCoordinatesFileName(str(mot))
    tool.setLowpassCutoffFrequency(-1)
    tool.setInitialTime(0.0)
    tool.setFinalTime(t_end)
    tool.setResultsDir(str(work))
    for frame in ("ground", "scapula"):
        jr = osim.JointReaction()
        jr.setName(f"JR_{frame}")
        jr.setStartTime(0.0)
        jr.setEndTime(t_end)
        jr.setForcesFileName(str(forces))
        joints = osim.ArrayStr()
        joints.append(GH_JOINT)
        on = osim.ArrayStr()
        on.append("child")
        in_frame = osim.ArrayStr()
        in_frame.append(frame)
        jr.setJointNames(joints)
        jr.setOnBody(on)
        jr.setInFrame(in_frame)
        tool.getAnalysisSet().cloneAndAppend(jr)
    setup = work / f"{name}_jr_setup.xml"
    tool.printToXML(str(setup))
    osim.AnalyzeTool(str(setup)).run()


# --------------------------------------------------------------------------- one case


def write_case_mot(case: Case, model_path: Path, out: Path) -> Path:
    """The case's motion as `<case>.mot`: independent and coupled coordinates [deg]."""
    times = case_times(case)
    angles = case.angles_deg(times)
    columns = {**angles, **coupled_coordinates(patched_model(model_path), angles)}
    mot = out / f"{case.name}.mot"
    write_mot(mot, case.name, times, columns)
    return mot


def case_times(case: Case) -> np.ndarray:
    """(n,) sample times [s] at RATE_HZ over the case's duration."""
    return np.arange(round(case.duration_s * RATE_HZ) + 1) / RATE_HZ


def run_condition(
    case_name: str, condition: str, model_path: Path, mot: Path, work: Path, reuse_so: bool
) -> dict:
    """StaticOptimization and JointReaction for one case and condition ("free"/"exo").

    With reuse_so, a StaticOptimization result already in `work` is used again.
    """
    osim.Logger.setLevelString("error")
    case = next(c for c in CASES if c.name == case_name)
    times = case_times(case)
    model = patched_model(model_path)
    reserves = add_reserves(model)
    if condition == "exo":
        add_support(model)
    model.finalizeConnections()
    name = f"{case.name}_{condition}"
    model_file = work / f"{name}.osim"
    model.printToXML(str(model_file))

    timing = work / f"{name}_so_seconds.txt"
    if not (reuse_so and timing.exists()):
        start = time.perf_counter()
        run_static_optimization(model_file, mot, work, name, times[-1])
        timing.write_text(f"{time.perf_counter() - start:.3f}\n")
    so_s = float(timing.read_text())
    forces = work / f"{name}_actuator_forces.sto"
    actuator_columns(work / f"{name}_StaticOptimization_force.sto", forces, model)
    run_joint_reaction(model_file, mot, forces, work, name, times[-1])

    act_labels, act = read_sto(work / f"{name}_StaticOptimization_activation.sto")
    f_labels, f = read_sto(forces)
    reserve_Nm = np.column_stack([f[:, f_labels.index(r)] for r in reserves])
    jr = {}
    for frame in ("ground", "scapula"):
        labels, data = read_sto(work / f"{name}_JR_{frame}_ReactionLoads.sto")
        prefix = f"{GH_JOINT}_on_humerus_in_{frame}_f"
        jr[frame] = np.column_stack([data[:, labels.index(prefix + ax)] for ax in "xyz"])
    gh_N = np.linalg.norm(jr["ground"], axis=1)
    theta_deg = np.interp(act[:, 0], times, case.angles_deg(times)["shoulder_elv"])
    support = support_torque_Nm(theta_deg) if condition == "exo" else np.zeros_like(theta_deg)
    row = {
        "case": case.name,
        "condition": condition,
        "frames": len(act),
        "so_s_per_frame": so_s / len(act),
        "gh_mean_N": np.nanmean(gh_N),
        "gh_max_N": np.nanmax(gh_N),
        "gh_nan_frames": int(np.isnan(gh_N).sum()),
        "reserve_max_abs_Nm": np.abs(reserve_Nm).max(),
        "reserve_frames_over_1Nm": int((np.abs(reserve_Nm).max(axis=1) > 1.0).sum()),
        "reserve_max_coordinate": reserves[int(np.argmax(np.abs(reserve_Nm).max(axis=0)))],
        "support_mean_Nm": support.mean(),
        "activations": {
            m: (act[:, act_labels.index(m)].mean(), act[:, act_labels.index(m)].max())
            for m in act_labels[1:]
            if m not in reserves
        },
        "gh_components": {frame: np.nanmean(jr[frame], axis=0) for frame in jr},
        "per_frame": {
            "time_s": act[:, 0],
            "shoulder_elv_deg": theta_deg,
            **{m: act[:, act_labels.index(m)] for m in PER_FRAME_MUSCLES},
            "gh_force_N": gh_N,
            **{f"gh_scapula_f{ax}_N": jr["scapula"][:, k] for k, ax in enumerate("xyz")},
            "reserve_max_abs_Nm": np.abs(reserve_Nm).max(axis=1),
            "support_torque_Nm": support,
        },
        "forces": {
            "time_s": f[::FORCES_EVERY_FRAMES, 0],
            "gh_force_N": gh_N[::FORCES_EVERY_FRAMES],
            **{m: f[::FORCES_EVERY_FRAMES, f_labels.index(m)] for m in MUSCLES_22},
        },
    }
    print(
        f"{case.name:10s} {condition:4s} frames {len(act)}  "
        f"SO {so_s / len(act) * 1000:.0f} ms/frame  "
        f"DELT1 {row['activations']['DELT1'][0]:.3f}  INFSP {row['activations']['INFSP'][0]:.3f}  "
        f"GH {row['gh_mean_N']:.0f} N  reserve max {row['reserve_max_abs_Nm']:.3f} N·m",
        flush=True,
    )
    return row


def write_tables(rows: list[dict], out: Path) -> None:
    with open(out / "summary.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(
            ["case", "condition", "frames"]
            + [f"{m}_mean" for m in MUSCLES_22]
            + [
                "gh_force_mean_N",
                "gh_force_max_N",
                "gh_force_nan_frames",
                "reserve_max_abs_Nm",
                "reserve_frames_over_1Nm",
                "reserve_max_coordinate",
                "support_torque_mean_Nm",
                "so_seconds_per_frame",
            ]
        )
        for r in rows:
            w.writerow(
                [r["case"], r["condition"], r["frames"]]
                + [f"{r['activations'][m][0]:.4f}" for m in MUSCLES_22]
                + [
                    f"{r['gh_mean_N']:.1f}",
                    f"{r['gh_max_N']:.1f}",
                    r["gh_nan_frames"],
                    f"{r['reserve_max_abs_Nm']:.4f}",
                    r["reserve_frames_over_1Nm"],
                    r["reserve_max_coordinate"].removeprefix("reserve_"),
                    f"{r['support_mean_Nm']:.3f}",
                    f"{r['so_s_per_frame']:.3f}",
                ]
            )
    with open(out / "activations.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["case", "condition", "muscle", "mean_activation", "max_activation"])
        for r in rows:
            for m, (mean, peak) in r["activations"].items():
                w.writerow([r["case"], r["condition"], m, f"{mean:.4f}", f"{peak:.4f}"])
    with open(out / "frames.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        keys = list(rows[0]["per_frame"])
        w.writerow(["case", "condition", *keys])
        for r in rows:
            columns = [r["per_frame"][k] for k in keys]
            for values in zip(*columns, strict=True):
                w.writerow([r["case"], r["condition"], *(f"{v:.4g}" for v in values)])
    with open(out / "forces.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        keys = list(rows[0]["forces"])
        named = [k if k.endswith(("_s", "_N")) else f"{k}_N" for k in keys]
        w.writerow(["case", "condition", *named])
        for r in rows:
            columns = [r["forces"][k] for k in keys]
            for values in zip(*columns, strict=True):
                w.writerow([r["case"], r["condition"], *(f"{v:.6g}" for v in values)])
    with open(out / "gh_force.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["case", "condition", "frame", "fx_mean_N", "fy_mean_N", "fz_mean_N"])
        for r in rows:
            for frame, v in r["gh_components"].items():
                w.writerow([r["case"], r["condition"], frame, *(f"{x:.1f}" for x in v)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    parser.add_argument("--out", type=Path, default=HERE)
    parser.add_argument("--cases", nargs="*", default=[c.name for c in CASES])
    parser.add_argument("--work", type=Path, default=None, help="keep OpenSim's files here")
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument(
        "--reuse-so", action="store_true", help="use StaticOptimization results already in --work"
    )
    args = parser.parse_args()
    osim.Logger.setLevelString("error")
    print(osim.GetVersionAndDate(), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="osim-ref-")) if args.work is None else args.work
    work.mkdir(parents=True, exist_ok=True)
    cases = [c for c in CASES if c.name in args.cases]
    try:
        mots = {c.name: write_case_mot(c, args.model, args.out) for c in cases}
        tasks = [
            (c.name, cond, args.model, mots[c.name], work)
            for c in cases
            for cond in ("free", "exo")
        ]
        tasks = [(*task, args.reuse_so) for task in tasks]
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(args.jobs, mp_context=context) as pool:
            rows = list(pool.map(run_condition, *zip(*tasks, strict=True)))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    write_tables(rows, args.out)


if __name__ == "__main__":
    main()
