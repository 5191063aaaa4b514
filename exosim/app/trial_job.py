"""The trial job: a recording (or a .mot of joint angles), Free against Exo, to files.

In the output folder:
- ``frames_free.csv``, ``frames_exo.csv``: per frame ``time_s``, the independent
  joint angles [deg], ``shoulder_flexion_deg`` (and ``_l``), every muscle's
  activation (column named after the muscle), the glenohumeral force components
  ``gh_infero_superior_N``, ``gh_antero_posterior_N``, ``gh_distraction_N``,
  ``gh_magnitude_N`` (and ``gh_l_...``), ``exo_torque_Nm`` (and ``_l``), the reserve
  torques ``reserve_<coordinate>_Nm``, ``status_r``/``status_l``,
  ``residual_r_Nm``/``residual_l_Nm``, ``relaxation_r_N``/``relaxation_l_N`` (how
  far the stability facets' limits were raised in a ``relaxed`` frame, 0 elsewhere)
  and ``flagged``; in the worn modes
  ``frames_exo.csv`` also has ``device_flagged`` and ``device_flag_reason`` (why the
  device's equilibrium is flagged, empty where it is not);
- ``summary.json`` (`exosim.comparison.pipeline.summary`, and ``warnings`` when there are any);
- ``shoulder_angle.png``, ``anterior_deltoid.png``, ``gh_forces.png`` (the study's
  Figures 8, 9 and 10);
- ``report.html``: all of the above on one self-contained page, with the command and
  versions that made it (`exosim.review.report_html`);
- with ``opensim``, OpenSim's files of the results (`exosim.review.opensim_results`).

The files are written to a staging folder (the tables of a trial compared in runs
run by run, as each is done) and moved into the output folder only once all are
written.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from exosim.app.ik_job import IKJob, run_ik_job
from exosim.app.outputs import staging_folder
from exosim.app.preflight import ANGLE_EXTENSIONS
from exosim.comparison.pipeline import (
    ComparisonResult,
    SupportMode,
    TrialSettings,
    compare,
    summary,
)
from exosim.comparison.runs import RUN_FRAMES, compare_in_runs, kept_muscles
from exosim.dynamics.analysis import ARM_JOINTS, ConditionResult
from exosim.errors import SettingError, TrialError
from exosim.mocap.dependent_coordinates import check_dependent_coordinates
from exosim.mocap.emg import compare_to_activation, emg_envelope
from exosim.mocap.io import read_trial
from exosim.mocap.kinematics import (
    AngleMotion,
    MarkerMotion,
    MotionProcessing,
    TrialKinematics,
    angle_motion,
)
from exosim.mocap.mobl_thorax import MOBL_THORAX_DEFAULT_RAD, with_mobl_thorax
from exosim.mocap.opensim_files import JointAngles, read_mot
from exosim.mocap.trial import Trial
from exosim.mocap.vertical import UpAxis
from exosim.model import HumanModel, HumanOptions, Subject, load_human
from exosim.model.mobl_inertia import mobl_human
from exosim.model.myoarm import side_name
from exosim.review.figure_curves import figure_curves
from exosim.review.figure_process import FigureProcess
from exosim.review.html_page import Provenance
from exosim.review.report_html import trial_report_html

__all__ = [
    "REPORT_NAME",
    "PreparedTrial",
    "TrialJob",
    "TrialOutcome",
    "compare_and_write_in_runs",
    "compare_prepared",
    "prepare_trial",
    "run_trial_job",
    "write_trial_outputs",
]

GH_COLUMNS = ("infero_superior", "antero_posterior", "distraction")
REPORT_NAME = "report.html"
FRAMES_CSV = {"free": "frames_free.csv", "exo": "frames_exo.csv"}


@dataclass(frozen=True)
class TrialJob:
    """What to compare: a trial, how to read it, and the comparison's settings.

    Attributes:
        register: register the model's markers to the subject (see `exosim.app.ik_job`).
        emg_map: (analog channel, muscle) pairs to compare with the activations.
        up_axis: the marker files' vertical axis (`exosim.mocap.vertical`).
        mobl_body: compare on MoBL-ARMS's body (`exosim.model.mobl_inertia.mobl_human`)
            instead of the subject's, its thorax reclined 10° as MoBL-ARMS's model file
            locks it where the file gives no trunk tilt (`exosim.mocap.mobl_thorax`):
            joint-angle trials in the ideal support mode only.
    """

    trial_path: Path
    settings: TrialSettings = field(default_factory=TrialSettings)
    marker_set: str | None = None
    subject_name: str | None = None
    subject: Subject = field(default_factory=Subject)
    static_path: Path | None = None
    register: bool = True
    processing: MotionProcessing = field(default_factory=MotionProcessing)
    emg_map: tuple[tuple[str, str], ...] = ()
    up_axis: UpAxis = UpAxis.AUTO
    mobl_body: bool = False

    def __post_init__(self) -> None:
        if not self.mobl_body:
            return
        if Path(self.trial_path).suffix.lower() not in ANGLE_EXTENSIONS:
            raise SettingError(
                "--body mobl-arms takes a joint-angle trial (.mot or .sto): a marker trial "
                "is fitted on its subject's body; leave --body out for it."
            )
        if self.settings.support_mode is not SupportMode.IDEAL:
            raise SettingError(
                "--body mobl-arms compares in the ideal support mode only (the worn device "
                "is built on the subject's body); add --support-mode ideal."
            )
        default = Subject()
        if (self.subject.height_m, self.subject.mass_kg) != (default.height_m, default.mass_kg):
            raise SettingError(
                "--body mobl-arms has MoBL-ARMS's own size and masses; leave out "
                "--subject-height-m and --subject-mass-kg."
            )


@dataclass(frozen=True)
class TrialOutcome:
    """The comparison, the model it ran on, the EMG comparison rows and the trial's warnings."""

    human: HumanModel
    comparison: ComparisonResult
    emg: tuple[dict, ...] = ()
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict:
        """summary.json: `exosim.comparison.pipeline.summary`, with EMG mapped an ``emg`` list, and
        the ``warnings`` sentences when there are any."""
        data = summary(self.comparison)
        if self.emg:
            data["emg"] = list(self.emg)
        if self.warnings:
            data["warnings"] = list(self.warnings)
        return data


@dataclass(frozen=True)
class PreparedTrial:
    """A trial's motion on its model, ready to compare at any device setting.

    Attributes:
        name: the trial's name (file stem).
        human: the model the motion was fitted on.
        motion: the joint motion, made a run of frames at a time: the inverse
            kinematics' or a .mot's (or given whole).
        sides: the arms the trial moves.
        trial: the recording (None for a .mot), for its EMG (and its markers, when
            kept, for the review files).
        warnings: sentences about the input that did not stop it (a .mot's dependent
            coordinates off their couplings).
    """

    name: str
    human: HumanModel
    motion: TrialKinematics | AngleMotion | MarkerMotion
    sides: tuple[str, ...]
    trial: Trial | None
    warnings: tuple[str, ...] = ()

    @functools.cached_property
    def kinematics(self) -> TrialKinematics:
        """The whole trial's joint motion, with its inverse kinematics (computed once)."""
        if isinstance(self.motion, TrialKinematics):
            return self.motion
        whole = self.motion.frames(0, self.motion.times_s.size)
        return dataclasses.replace(whole, ik=self.motion.ik)


def prepare_trial(
    job: TrialJob,
    *,
    progress: Callable[[int, int], None] | None = None,
    keep_markers: bool = True,
) -> PreparedTrial:
    """Read the trial and find its motion: inverse kinematics (`progress` and
    `keep_markers` as `exosim.app.ik_job.run_ik_job` takes them), or the .mot's angles."""
    path = Path(job.trial_path)
    if job.emg_map and path.suffix.lower() in ANGLE_EXTENSIONS:
        raise TrialError(f"{path.name} holds joint angles, no EMG; map EMG on a C3D trial.")
    if path.suffix.lower() in ANGLE_EXTENSIONS:
        if job.mobl_body:
            human = mobl_human(job.subject.sex)
        else:
            human = load_human(HumanOptions(subject=job.subject))
        thorax_default = MOBL_THORAX_DEFAULT_RAD if job.mobl_body else None
        angles = with_mobl_thorax(read_mot(path), default_rad=thorax_default)
        angles, mismatches = check_dependent_coordinates(human, _with_model_names(angles, human))
        warnings = tuple(m.sentence() for m in mismatches)
        motion = angle_motion(human, angles, processing=job.processing)
        sides = tuple(s for s in ("r", "l") if side_name("shoulder_elv_r", s) in angles.names)
        trial = None
    else:
        if job.emg_map:
            _check_emg_map(job.emg_map, read_trial(path, subject=job.subject_name))
        ik = run_ik_job(
            IKJob(
                trial_path=path,
                marker_set=job.marker_set,
                subject_name=job.subject_name,
                subject=job.subject,
                static_path=job.static_path,
                register=job.register,
                processing=job.processing,
                up_axis=job.up_axis,
            ),
            progress=progress,
            keep_markers=keep_markers,
        )
        human, motion, trial = ik.fit.human, ik.motion, ik.trial
        warnings = trial.notes
        held = set(motion.ik.held_coordinates)
        sides = tuple(s for s in ("r", "l") if side_name("shoulder_elv_r", s) not in held)
    if not sides:
        raise TrialError(
            f"{path.name} moves neither shoulder (no shoulder_elv_r or _l); nothing to compare."
        )
    return PreparedTrial(path.stem, human, motion, sides, trial, warnings)


def run_trial_job(job: TrialJob) -> TrialOutcome:
    """Read the trial, find its motion and run the comparison (nothing is written)."""
    return compare_prepared(prepare_trial(job), job.settings, emg_map=job.emg_map)


def compare_prepared(
    prepared: PreparedTrial,
    settings: TrialSettings,
    *,
    emg_map: tuple[tuple[str, str], ...] = (),
    free: ConditionResult | None = None,
    progress: Callable[[int], None] | None = None,
) -> TrialOutcome:
    """The comparison of a prepared trial at one setting (Free reused when given;
    `progress` as `exosim.comparison.pipeline.compare` calls it)."""
    comparison = compare(
        prepared.human,
        prepared.kinematics,
        prepared.name,
        settings,
        sides=prepared.sides,
        free=free,
        progress=progress,
    )
    emg = tuple(
        _emg_row(prepared.trial, comparison, channel, muscle) for channel, muscle in emg_map
    )
    return TrialOutcome(
        human=prepared.human, comparison=comparison, emg=emg, warnings=prepared.warnings
    )


def _check_emg_map(emg_map: tuple[tuple[str, str], ...], trial: Trial) -> None:
    muscles = set(load_human().muscles)  # every subject's model has the same muscles
    for channel, muscle in emg_map:
        if channel not in trial.analog_labels:
            found = ", ".join(trial.analog_labels) or "none"
            raise TrialError(
                f"The EMG mapping names channel {channel!r}, which {trial.name} does not have "
                f"(its analog channels: {found})."
            )
        if muscle not in muscles:
            raise TrialError(
                f"The EMG mapping names muscle {muscle!r}, which the model does not have; use "
                "the model's names (DELT1, DELT1_l, ...)."
            )


def _emg_row(trial: Trial, comparison: ComparisonResult, channel: str, muscle: str) -> dict:
    signal = trial.analogs[:, trial.analog_labels.index(channel)]
    envelope = emg_envelope(signal, trial.analog_rate_hz)
    column = comparison.free.muscles.index(muscle)
    window = comparison.window
    times = comparison.kinematics.times_s[window]
    row: dict = {"channel": channel, "muscle": muscle}
    for label, condition in (("free", comparison.free), ("exo", comparison.exo)):
        result = compare_to_activation(
            envelope, trial.analog_rate_hz, condition.activations[window, column], times
        )
        row[label] = dataclasses.asdict(result)
    return row


def _with_model_names(angles: JointAngles, human: HumanModel) -> JointAngles:
    """MoBL-ARMS names (``shoulder_elv``) become the model's right-side names."""
    model = human.model
    names = tuple(
        f"{name}_r" if not _has_joint(model, name) and _has_joint(model, f"{name}_r") else name
        for name in angles.names
    )
    return JointAngles(names=names, times_s=angles.times_s, values=angles.values)


def _has_joint(model: mujoco.MjModel, name: str) -> bool:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0


def _frames_csv(human: HumanModel, result: ComparisonResult, condition: ConditionResult) -> str:
    buffer = io.StringIO()
    _write_frames(buffer, human, result, condition)
    return buffer.getvalue()


def _write_frames_csv(
    path: Path, human: HumanModel, result: ComparisonResult, condition: ConditionResult
) -> None:
    """The per-frame table, row by row into `path` (the text is never held whole)."""
    with path.open("w", newline="") as file:
        _write_frames(file, human, result, condition)


def _write_frames(
    stream,
    human: HumanModel,
    result: ComparisonResult,
    condition: ConditionResult,
    *,
    header: bool = True,
) -> None:
    """The per-frame table's lines (after its header, with `header`) into `stream`."""
    if header:
        csv.writer(stream, lineterminator="\n").writerow(_frame_columns(human, result, condition))
    stream.writelines(_frame_lines(human, result, condition))


def _joints(human: HumanModel) -> list[str]:
    """The independent hinge coordinates whose angles the per-frame table gives."""
    model = human.model
    return [
        model.joint(model.dof_jntid[d]).name
        for d in human.coupling.independent_dofs
        if model.jnt_type[model.dof_jntid[d]] == mujoco.mjtJoint.mjJNT_HINGE
    ]


def _frame_columns(
    human: HumanModel, result: ComparisonResult, condition: ConditionResult
) -> list[str]:
    """The per-frame table's header."""
    columns = ["time_s", *(f"{j}_deg" for j in _joints(human))]
    columns += ["shoulder_flexion_deg", "shoulder_flexion_l_deg", *condition.muscles]
    for prefix in ("gh", "gh_l"):
        columns += [f"{prefix}_{c}_N" for c in GH_COLUMNS] + [f"{prefix}_magnitude_N"]
    columns += ["exo_torque_Nm", "exo_torque_l_Nm"]
    columns += [f"reserve_{side_name(j, s)}_Nm" for s in ("r", "l") for j in ARM_JOINTS]
    columns += ["status_r", "status_l", "residual_r_Nm", "residual_l_Nm"]
    columns += ["relaxation_r_N", "relaxation_l_N", "flagged"]
    if condition is result.exo and result.device_flag is not None:
        columns += ["device_flagged", "device_flag_reason"]
    return columns


_LINES_AT_ONCE = 1000  # frames whose values are taken out of their arrays at once (chosen)


def _frame_lines(
    human: HumanModel, result: ComparisonResult, condition: ConditionResult
) -> Iterator[str]:
    """One CSV line per frame, in `_frame_columns`' order: each run of numbers formatted
    by one %-format of the frame's values (the digits `format` gives, in a third of the
    time of a value at a time, `benchmarks/bench_tables.py`), the device's reason quoted as
    `csv` does."""
    model = human.model
    device = result.device_flag if condition is result.exo else None
    device_flagged = device.flagged.astype(int) if device is not None else None
    qpos_columns = [model.jnt_qposadr[model.joint(j).id] for j in _joints(human)]
    numbers_format = ",".join(
        ["%.4f"] * (1 + len(qpos_columns) + 2)
        + ["%.6f"] * condition.activations.shape[1]
        + (["%.3f"] * (len(GH_COLUMNS) + 1)) * 2
        + ["%.4f"] * 2
        + ["%.5f"] * condition.reserves_Nm[0].size
    )
    gh_magnitude = condition.gh_magnitude_N  # once: it is computed over every frame
    n_frames = condition.times_s.size
    for first in range(0, n_frames, _LINES_AT_ONCE):
        rows = slice(first, min(n_frames, first + _LINES_AT_ONCE))
        numbers = np.hstack(
            [
                condition.times_s[rows, None],
                np.degrees(result.kinematics.qpos[rows][:, qpos_columns]),
                condition.shoulder_elevation_deg[rows],
                condition.activations[rows],
                *(
                    np.column_stack([condition.gh_N[rows, i], gh_magnitude[rows, i]])
                    for i in range(2)
                ),
                condition.exo_torque_Nm[rows],
                condition.reserves_Nm[rows].reshape(rows.stop - rows.start, -1),
            ]
        ).tolist()
        tail = np.hstack([condition.residual_Nm[rows], condition.relaxation_N[rows]]).tolist()
        flagged = condition.flagged[rows].astype(int).tolist()
        for k, values in enumerate(numbers):
            frame = first + k
            statuses = ",".join(s.value for s in condition.status[frame])
            residual_r, residual_l, relaxation_r, relaxation_l = tail[k]
            line = f"{numbers_format % tuple(values)},{statuses},"
            line += f"{residual_r:.2e},{residual_l:.2e},{relaxation_r:.4g},{relaxation_l:.4g},"
            line += str(flagged[k])
            if device is not None:
                reason = _csv_field(device.reason[frame])
                line += f",{device_flagged[frame]},{reason}"
            yield line + "\n"


def _csv_field(text: str) -> str:
    """`text` as a field of a CSV line, quoted where `csv` quotes it (which it decides
    itself for text that may need it)."""
    if not any(c in text for c in ',"\r\n'):
        return text
    line = io.StringIO()
    csv.writer(line, lineterminator="\n").writerow(["", text])
    return line.getvalue()[1:-1]


def write_trial_outputs(
    outcome: TrialOutcome,
    out_dir: Path,
    *,
    provenance: Provenance,
    opensim: bool = False,
    figures: FigureProcess | None = None,
) -> list[Path]:
    """Write the tables, summary, figures and report into `out_dir` (created if needed),
    and with `opensim` the results in OpenSim's files (`exosim.review.opensim_results`);
    `provenance` (`exosim.app.provenance.provenance`) is what the report says made them;
    the figures drawn by `figures` when given, else in this process."""
    human, result = outcome.human, outcome.comparison
    with staging_folder(Path(out_dir)) as staging:
        _write_frames_csv(staging / FRAMES_CSV["free"], human, result, result.free)
        _write_frames_csv(staging / FRAMES_CSV["exo"], human, result, result.exo)
        return _finish_outputs(
            outcome, staging, Path(out_dir), provenance, opensim=opensim, figures=figures
        )


def compare_and_write_in_runs(
    prepared: PreparedTrial,
    settings: TrialSettings,
    out_dir: Path,
    *,
    provenance: Provenance,
    emg_map: tuple[tuple[str, str], ...] = (),
    progress: Callable[[int], None] | None = None,
    run_frames: int = RUN_FRAMES,
    workers: int = 1,
    figures: FigureProcess | None = None,
) -> tuple[TrialOutcome, list[Path]]:
    """The comparison of a prepared trial run by run (`exosim.comparison.runs`), each
    run's rows written as it is done (on `workers` processes), then the summary,
    figures and report as `write_trial_outputs` writes them (the figures by `figures`
    when given); memory stays bounded whatever the trial's length.

    Returns:
        The outcome (activations kept only of the deltoids and the EMG-mapped muscles),
        and the files written.
    """
    human = prepared.human
    motion = prepared.motion
    out_dir = Path(out_dir)
    with staging_folder(out_dir) as staging:

        def write_run(index: int, result: ComparisonResult) -> None:
            for key, condition in (("free", result.free), ("exo", result.exo)):
                with _run_rows(staging, index, key).open("w", newline="") as file:
                    _write_frames(file, human, result, condition, header=index == 0)

        comparison = compare_in_runs(
            human,
            motion,
            prepared.name,
            settings,
            sides=prepared.sides,
            ik=motion.ik,
            muscles=kept_muscles(prepared.sides, [muscle for _, muscle in emg_map]),
            on_run=write_run,
            progress=progress,
            run_frames=run_frames,
            workers=workers,
        )
        for key, name in FRAMES_CSV.items():
            with (staging / name).open("wb") as table:
                for part in sorted(staging.glob(f"rows-*-{key}.csv")):  # the runs' order
                    with part.open("rb") as rows:
                        shutil.copyfileobj(rows, table)
                    part.unlink()
        emg = tuple(
            _emg_row(prepared.trial, comparison, channel, muscle) for channel, muscle in emg_map
        )
        outcome = TrialOutcome(human, comparison, emg=emg, warnings=prepared.warnings)
        return outcome, _finish_outputs(outcome, staging, out_dir, provenance, figures=figures)


def _run_rows(staging: Path, index: int, key: str) -> Path:
    """Where run `index` writes its rows of condition `key` (``free``, ``exo``); the
    names sort in the runs' order."""
    return staging / f"rows-{index:06d}-{key}.csv"


def _finish_outputs(
    outcome: TrialOutcome,
    staging: Path,
    out_dir: Path,
    provenance: Provenance,
    *,
    opensim: bool = False,
    figures: FigureProcess | None = None,
) -> list[Path]:
    """Beside the per-frame tables in `staging`: the summary, figures (by `figures`
    when given, else in this process), OpenSim's files and the report; then every file
    moved into `out_dir`."""
    human, result = outcome.human, outcome.comparison
    names = [*FRAMES_CSV.values(), "summary.json"]
    summary_data = outcome.summary()
    (staging / "summary.json").write_text(json.dumps(summary_data, indent=2) + "\n")
    if figures is not None:
        figure_names = figures.draw(figure_curves(result), staging)
    else:
        from exosim.review.comparison_figures import plot_comparison  # matplotlib, only here

        figure_names = plot_comparison(result, staging)
    names += figure_names
    if opensim:
        from exosim.review.opensim_results import write_opensim_results

        names += write_opensim_results(human, result, staging)
    report = trial_report_html(
        result,
        summary_data,
        {name: (staging / name).read_bytes() for name in figure_names},
        provenance,
        files=[name for name in names if name not in figure_names],
    )
    (staging / REPORT_NAME).write_text(report, encoding="utf-8")
    names.append(REPORT_NAME)
    for name in names:
        os.replace(staging / name, out_dir / name)
    return [out_dir / name for name in names]
