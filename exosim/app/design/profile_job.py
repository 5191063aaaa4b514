"""`exosim design profile`: the support profile T(θ) that minimises an objective over trials.

The trials are prepared as `exosim trial` prepares them; each gets a
`ProfileEvaluator` (its Free condition and Exo's problems, once). Every device setting
is evaluated on every trial first, for the report and for the reference: outside the
elevations the optimised trials cover no frame constrains T, so by default
(``uncovered="best-setting"``, spline form) the spline coefficients those angles decide
(`SplineForm.uncovered`) are held at the fit of the setting with the lowest objective
on the optimised trials. The search (`exosim.comparison.profile_search`) then runs
SLSQP from every device setting's profile and from seeded random starts. Every
evaluation is logged in ``evaluations.jsonl`` in the output folder (kept there: a
rerun replays it and goes on).

In the output folder, written through a staging folder once all are done:
- ``gauss5.json``: the optimum as a five-term Gaussian (`fit_gauss5` of a spline,
  with the fit's errors), for ``exosim trial --support-mode ideal --support-profile``;
- ``profile.csv``: ``shoulder_angle_deg, support_torque_Nm`` of the optimum, 1° steps;
- ``profile.png``: the optimum beside every device setting's T(θ);
- ``design.json``: the inputs, the limits and where they came from, the objective at
  the optimum, at its gauss5 fit and at every device setting per trial (optimised
  and held out), the starts, evaluations and time per evaluation;
- ``summary_<trial>.json``: the comparison at the optimum (`exosim trial`'s
  summary.json) of each trial, its ``setting`` naming the designed profile
  (profile.csv) instead of a B_c and B_a.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from exosim.app.outputs import staging_folder
from exosim.app.trial_job import TrialJob, prepare_trial
from exosim.comparison.objectives import Objective, combined
from exosim.comparison.pipeline import SupportMode, TrialSettings, summary
from exosim.comparison.profile_design import ProfileEvaluator
from exosim.comparison.profile_search import DesignProblem, EvaluationLog, search
from exosim.errors import SettingError
from exosim.exo.params import load_parameters
from exosim.exo.profile import Gauss5, setting_gauss5
from exosim.exo.profile_form import (
    GRID_DEG,
    PassiveLimits,
    ProfileForm,
    device_settings,
    make_form,
)

__all__ = [
    "LOG_NAME",
    "UNCOVERED",
    "ProfileDesignJob",
    "check_uncovered",
    "design_lines",
    "inputs_hash",
    "run_profile_design",
    "trial_evaluator",
]

LOG_NAME = "evaluations.jsonl"
UNCOVERED = ("best-setting", "free")
SOURCE_ROOT = Path(__file__).resolve().parents[2]  # the checkout holding exosim/ and models/
STAGING_PREFIX = ".design-"


@dataclass(frozen=True)
class ProfileDesignJob:
    """What to design, on what, and how hard to search.

    Attributes:
        trials: the trials optimised on; holdout: those only reported.
        objective: name -> weight (`parse_objective`); objective_text its spelling.
        form: ``spline`` or ``gauss5``; knots: the spline's coefficients.
        peak_Nm, max_slope_Nm_per_deg: the limits; None for the device's own.
        starts: seeded random starts beside the device settings'; seed: their seed.
        iterations: SLSQP's iterations per start.
        settings: the comparison's settings (criterion, stability, calibration).
        workers: processes: the starts run at once on them, each evaluation on one.
        uncovered: ``best-setting`` (the spline's default: the coefficients the optimised
            trials' angles barely reach held at the best setting's fit) or ``free``
            (gauss5's only choice); None for the form's default.
        held: the coefficients held, (index, value [N·m]) pairs, once the reference is
            known.
    """

    trials: tuple[Path, ...]
    holdout: tuple[Path, ...] = ()
    objective: Objective | None = None
    objective_text: str = "deltoid"
    form: str = "spline"
    knots: int = 10
    peak_Nm: float | None = None
    max_slope_Nm_per_deg: float | None = None
    starts: int = 2
    seed: int = 0
    iterations: int = 20
    settings: TrialSettings = field(
        default_factory=lambda: TrialSettings(support_mode=SupportMode.IDEAL)
    )
    workers: int = 1
    uncovered: str | None = None
    held: tuple[tuple[int, float], ...] = ()

    def holds(self) -> bool:
        """Whether the coefficients outside the trials' angles are held."""
        return self.form == "spline" and self.uncovered != "free"

    def make_form(self) -> ProfileForm:
        """This job's form, its `held` coefficients fixed."""
        form = make_form(self.form, knots=self.knots)
        return form.holding(dict(self.held)) if self.held else form

    def problem(
        self, evaluators: Sequence[ProfileEvaluator], limits: PassiveLimits
    ) -> DesignProblem:
        """The design problem on `evaluators`' trials: this job's form, and its
        objective (the anterior deltoid's when none is given)."""
        return DesignProblem(evaluators, self.make_form(), limits, self.chosen_objective())

    def chosen_objective(self) -> Objective:
        """The objective given, or the anterior deltoid's."""
        return self.objective or {"deltoid": 1.0}


def check_uncovered(form: str, uncovered: str | None) -> None:
    """Refuse an `uncovered` policy the form cannot follow.

    Raises:
        SettingError: an unknown policy, or ``best-setting`` for the gauss5 form (its
            terms reach every angle: none can be held).
    """
    if uncovered is not None and uncovered not in UNCOVERED:
        raise SettingError(f"Unknown --uncovered {uncovered!r}; choose best-setting or free.")
    if form == "gauss5" and uncovered == "best-setting":
        raise SettingError(
            "--uncovered best-setting needs the spline form: each of gauss5's terms reaches "
            "every angle; give --uncovered free or --form spline."
        )


def _limits(job: ProfileDesignJob) -> tuple[PassiveLimits, dict]:
    """The limits, and where each came from."""
    device = PassiveLimits.of_device(load_parameters(calibration=job.settings.calibration))
    peak = device.peak_Nm if job.peak_Nm is None else job.peak_Nm
    slope = (
        device.max_slope_Nm_per_deg
        if job.max_slope_Nm_per_deg is None
        else job.max_slope_Nm_per_deg
    )
    source = {
        "peak_Nm": "--peak-Nm"
        if job.peak_Nm is not None
        else "largest peak of the device's settings",
        "max_slope_Nm_per_deg": "--max-slope-Nm-per-deg"
        if job.max_slope_Nm_per_deg is not None
        else "steepest slope of the device's settings",
    }
    return PassiveLimits(peak, slope), source


def inputs_hash(job: ProfileDesignJob, limits: PassiveLimits) -> str:
    """SHA-256 of what an evaluation depends on: the trials' bytes, the options, and
    exosim's sources and model files (a log made by other code or models is not
    replayed)."""
    digest = hashlib.sha256()
    sources = sorted(SOURCE_ROOT.glob("exosim/**/*.py")) + sorted(SOURCE_ROOT.glob("models/**/*"))
    for path in (*sources, *job.trials, *job.holdout):
        if not Path(path).is_file():
            continue
        digest.update(Path(path).name.encode() + b"\0" + Path(path).read_bytes())
    if job.settings.calibration is not None:
        digest.update(Path(job.settings.calibration).read_bytes())
    options = [
        job.objective_text,
        job.form,
        job.knots,
        limits.peak_Nm,
        limits.max_slope_Nm_per_deg,
        job.settings.criterion.value,
        job.settings.stability,
        job.settings.passive_forces,
        job.settings.window_s,
    ]
    digest.update(json.dumps(options).encode())
    return digest.hexdigest()


def run_profile_design(
    job: ProfileDesignJob,
    out: Path,
    *,
    provenance: dict,
    progress: Callable[[int], None] | None = None,
    client=None,
) -> tuple[dict, list[Path]]:
    """Design the profile and write its files into `out` (created, locked by the
    caller); `progress` hears of each evaluation; with a Dask `client` the starts run
    on its cluster (`profile_tasks`), otherwise on `job.workers` forked processes.
    Returns design.json's contents and the files written."""
    limits, source = _limits(job)
    params = load_parameters(calibration=job.settings.calibration)
    start = time.perf_counter()
    evaluators = [trial_evaluator(path, job.settings) for path in job.trials]
    held_out = [trial_evaluator(path, job.settings) for path in job.holdout]
    prepared_s = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    inputs = inputs_hash(job, limits)
    log = EvaluationLog(out / LOG_NAME, inputs)
    objective = job.chosen_objective()
    everyone = [*evaluators, *held_out]
    covered = _covered_deg(evaluators)
    settings = device_settings(params)

    def values_at(what: list, torque_of, *, bound_by: float | None = None) -> dict:
        """Each trial's objectives with T = torque_of(angles); with `bound_by` (a gauss5
        fit's largest error [N·m]), the first-order bound on what that error moves its
        objective there, Σ |d f/d T|·bound_by."""

        def compute() -> dict:
            trials, bound = {}, bound_by is not None
            for e in everyone:
                result = e.evaluate(torque_of(e.angles_deg), objective, gradient=bound)
                trials[e.name] = {"values": result.values}
                if bound:
                    trials[e.name]["fit_bound"] = float(np.abs(result.gradient_Nm).sum() * bound_by)
            return {"trials": trials}

        return log.get(what, compute)["trials"]

    rows = []
    for s in settings:
        profile = setting_gauss5(s, params)
        rows.append((s, values_at(["setting", _label(s)], profile.torque_Nm)))
    reference = None
    if job.holds():
        reference = min(rows, key=lambda row: _mean_on(row[1], evaluators, objective))[0]
        job = _holding(job, setting_gauss5(reference, params), covered, limits)
    problem = job.problem(evaluators, limits)
    form = problem.form
    rng = np.random.default_rng(job.seed)
    starts = [(_label(s), form.start(setting_gauss5(s, params), limits)) for s in settings] + [
        (f"seed {job.seed} #{k + 1}", form.random_start(rng, limits)) for k in range(job.starts)
    ]
    before = (log.new, log.seconds)  # the settings' rows, computed or replayed
    runner = None
    if client is not None:
        from exosim.app.design.profile_tasks import ProblemSource, dask_runner

        runner = dask_runner(client, ProblemSource.of(job, limits, inputs))
    found = search(
        problem,
        starts,
        log,
        iterations=job.iterations,
        on_evaluation=(lambda: progress(1)) if progress else None,
        workers=job.workers,
        runner=runner,
    )
    searched = (log.new - before[0], log.seconds - before[1], found.evaluations)
    fit = form.gauss5(found.p)
    optimum = values_at(
        ["optimum", [float(x) for x in found.p]],
        lambda a: form.torque_Nm(found.p, a),
        bound_by=fit.max_error_Nm,
    )
    at_fit = values_at(["fit", fit.terms()], fit.torque_Nm)
    labelled = [(_label(s), trials) for s, trials in rows]
    design = {
        "provenance": provenance,
        "trials": [e.name for e in evaluators],
        "holdout": [e.name for e in held_out],
        "objective": objective,
        "form": form.name,
        "knots": job.knots if form.name == "spline" else None,
        "limits": {
            "peak_Nm": limits.peak_Nm,
            "max_slope_Nm_per_deg": limits.max_slope_Nm_per_deg,
            "source": source,
            "violation": form.violation(found.p, limits),
        },
        "parameters": [float(x) for x in found.p],
        "covered_deg": covered,
        "uncovered": {
            "policy": "best-setting" if job.holds() else "free",
            "reference": None if reference is None else _label(reference),
            "held": [{"coefficient": j, "value_Nm": value} for j, value in job.held],
        },
        "reached_from": found.start,
        "objective_optimised": found.objective,
        "gauss5_fit": {"rms_error_Nm": fit.rms_error_Nm, "max_error_Nm": fit.max_error_Nm},
        "per_trial": {
            e.name: _trial_row(e.name, objective, optimum, at_fit, labelled, held=e in held_out)
            for e in everyone
        },
        "starts": found.starts,
        "evaluations": {
            "search": searched[2],
            "computed": searched[0],
            "replayed": searched[2] - searched[0],
            "seconds_per_evaluation": searched[1] / searched[0] if searched[0] else None,
            "frames_per_evaluation": sum(e.frames for e in evaluators),
            "preparation_s": prepared_s,
            "worker_preparation_s": found.preparation_s,
            "total_s": time.perf_counter() - start,
        },
    }
    written = _write(out, design, form, found.p, fit, params, limits, everyone, objective)
    return design, written


def trial_evaluator(path: Path, settings: TrialSettings) -> ProfileEvaluator:
    """The trial at `path` prepared as `exosim trial` prepares it, and its evaluator."""
    prepared = prepare_trial(TrialJob(trial_path=Path(path), settings=settings))
    return ProfileEvaluator(
        prepared.human, prepared.kinematics, prepared.name, settings, sides=prepared.sides
    )


def _covered_deg(evaluators: list[ProfileEvaluator]) -> list[float]:
    """[lowest, highest] elevation [deg] (held inside 20°–200°) of the optimised trials'
    arms: outside it no frame constrains the profile."""
    sides = {"r": 0, "l": 1}
    angles = np.concatenate(
        [e.angles_deg[:, [sides[s] for s in e.sides]].ravel() for e in evaluators]
    )
    return [float(angles.min()), float(angles.max())]


def _holding(
    job: ProfileDesignJob, reference: Gauss5, covered: list[float], limits: PassiveLimits
) -> ProfileDesignJob:
    """`job` with the spline coefficients `covered` barely reaches held at those of the
    fit of `reference` (a device setting's T)."""
    free = job.make_form()  # nothing held yet
    fit = free.start(reference, limits)
    return replace(job, held=tuple((j, float(fit[j])) for j in free.uncovered(covered)))


def _mean_on(trials: dict, evaluators: list[ProfileEvaluator], objective: Objective) -> float:
    """The mean objective over `evaluators`' trials of one evaluation's `trials` values."""
    return float(np.mean([combined(trials[e.name]["values"], objective) for e in evaluators]))


def _label(setting) -> str:
    return f"B_c {setting.bc_m * 1000:g} / B_a {setting.ba_m * 1000:g} mm"


def _trial_row(name, objective, optimum, at_fit, rows, *, held: bool) -> dict:
    settings = {label: combined(trials[name]["values"], objective) for label, trials in rows}
    best = min(settings, key=settings.get)
    value = combined(optimum[name]["values"], objective)
    return {
        "held_out": held,
        "optimum": value,
        "optimum_values": optimum[name]["values"],
        "gauss5_fit": combined(at_fit[name]["values"], objective),
        "gauss5_fit_bound": optimum[name]["fit_bound"],
        "settings": settings,
        "best_setting": best,
        "below_every_setting": value < settings[best],
    }


def _write(out, design, form, p, fit, params, limits, evaluators, objective) -> list[Path]:
    """The files, staged and then moved into `out`."""
    from exosim.review.design_figures import plot_designed_profile  # matplotlib, only here

    with staging_folder(out, prefix=STAGING_PREFIX) as staging:
        torque = form.torque_Nm(p, GRID_DEG)
        entry = {
            "form": form.name,
            "rms_error_Nm": fit.rms_error_Nm,
            "max_error_Nm": fit.max_error_Nm,
            "terms": fit.terms(),
        }
        (staging / "gauss5.json").write_text(json.dumps(entry, indent=2) + "\n")
        lines = ["shoulder_angle_deg,support_torque_Nm"]
        lines += [f"{a:g},{t:.6f}" for a, t in zip(GRID_DEG, torque, strict=True)]
        (staging / "profile.csv").write_text("\n".join(lines) + "\n")
        curves = [
            (_label(s), setting_gauss5(s, params).torque_Nm(GRID_DEG))
            for s in device_settings(params)
        ]
        plot_designed_profile(
            GRID_DEG,
            torque,
            curves,
            staging / "profile.png",
            peak_Nm=limits.peak_Nm,
            covered_deg=design["covered_deg"],
        )
        (staging / "design.json").write_text(json.dumps(design, indent=2) + "\n")
        names = ["gauss5.json", "profile.csv", "profile.png", "design.json"]
        for evaluator in evaluators:
            result = evaluator.evaluate(form.torque_Nm(p, evaluator.angles_deg), objective)
            name = f"summary_{evaluator.name}.json"
            data = summary(result.comparison)
            data["setting"] = {"support_mode": "ideal", "support_profile": "profile.csv"}
            (staging / name).write_text(json.dumps(data, indent=2) + "\n")
            names.append(name)
        for name in names:
            os.replace(staging / name, out / name)
    return [out / name for name in names]


def design_lines(design: dict) -> list[str]:
    """The printed summary: per trial the optimum against the best device setting."""
    counts = design["evaluations"]
    per = counts["seconds_per_evaluation"]
    lines = [
        f"objective {design['objective']}, form {design['form']}, "
        f"reached from {design['reached_from']}",
        f"evaluations: {counts['search']} in the search ({counts['computed']} computed, "
        f"{counts['replayed']} replayed)"
        + (f", {per:.2f} s each" if per is not None else "")
        + f"; {counts['total_s']:.1f} s in all",
        f"gauss5 fit of the optimum: rms {design['gauss5_fit']['rms_error_Nm']:.3g} N·m, "
        f"max {design['gauss5_fit']['max_error_Nm']:.3g} N·m",
        "the optimised trials' elevations span {:.0f}°–{:.0f}°; ".format(*design["covered_deg"])
        + _uncovered_text(design["uncovered"], design.get("knots")),
    ]
    for name, row in design["per_trial"].items():
        kind = "held out" if row["held_out"] else "optimised"
        best = row["settings"][row["best_setting"]]
        lines.append(
            f"{name} ({kind}): optimum {row['optimum']:.5g} (gauss5 fit {row['gauss5_fit']:.5g}, "
            f"bound ±{row['gauss5_fit_bound']:.2g}), "
            f"best setting {row['best_setting']} {best:.5g}"
        )
    return lines


def _uncovered_text(uncovered: dict, knots: int | None) -> str:
    """What the profile does outside the covered angles, in words."""
    held = [row["coefficient"] + 1 for row in uncovered["held"]]
    if uncovered["policy"] == "free" or not held:
        return "outside, no frame constrains the profile"
    return (
        f"the spline coefficients they barely reach ({', '.join(map(str, held))} of {knots}) "
        f"are held at those of {uncovered['reference']}, the best setting on them"
    )
