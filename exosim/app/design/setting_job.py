"""`exosim design setting`: the device setting that minimises an objective over trials.

Every (B_c, B_a) of the grid is a task of one batch (`exosim.app.batch.run_batch`, into
``DIR/batch/``), so the executors, resuming by task hash, failure recording and the
progress bar are the batch's. Each setting's objectives are the mean over the trials
(`exosim.app.design.setting_table`).

With ``refine``, B_c is searched as continuous within the device's range: for each
B_a, a golden-section search (`exosim.app.design.bracket_search`) of the combined
objective between the best grid level's neighbours (the range's end where the level
has none on one side), to `REFINE_TOLERANCE_MM`, at points rounded to
`REFINE_RESOLUTION_MM`. The searches of every B_a advance together: each round's
points are one more batch into the same folder (each setting a task per trial, in
parallel, reused by a rerun). A last batch of every setting evaluated, all reused,
leaves ``DIR/batch/summary.csv``, ``batch.json`` and ``report.html`` listing them all.
Nothing is random: the same trials and options give the same settings.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from exosim.app.batch.config import BatchConfig
from exosim.app.batch.run import BatchResult, run_batch
from exosim.app.design.bracket_search import BracketSearch
from exosim.app.design.setting_files import (
    STAGING_PREFIX,
    best_json_data,
    table_lines,
    write_design_files,
)
from exosim.app.design.setting_table import SettingRow, best_settings, setting_rows
from exosim.app.outputs import output_folder
from exosim.app.preflight import check_trial_path, check_window
from exosim.comparison.objectives import Objective
from exosim.comparison.pipeline import TrialSettings
from exosim.comparison.support_mode import SupportMode
from exosim.dynamics.criterion import Criterion
from exosim.errors import SettingError
from exosim.exo.params import load_parameters
from exosim.exo.skelex import check_setting_mm
from exosim.model import Subject

__all__ = [
    "BATCH_DIR",
    "REFINE_RESOLUTION_MM",
    "REFINE_TOLERANCE_MM",
    "DesignResult",
    "SettingDesign",
    "check_design",
    "run_design_setting",
]

BATCH_DIR = "batch"
REFINE_TOLERANCE_MM = 1.0  # the search's last bracket round the best B_c, at most [mm]
REFINE_RESOLUTION_MM = 0.01  # the searched B_c are multiples of this [mm]
OPTION_NAMES = ("B_c (--bc-mm)", "B_a (--ba-mm)")


@dataclass(frozen=True)
class SettingDesign:
    """What to search: the trials, the grid, how each setting is compared, the objective.

    Attributes:
        trials: the trial files (each named by its stem, so stems must differ).
        bc_mm, ba_mm: the grid's cable and support arms [mm].
        support_mode: how the device acts in Exo.
        objective: {objective name: weight}, minimised (`exosim.comparison.objectives`).
        refine: search B_c as continuous after the grid (see the module's docstring).
        criterion, window_s, stability: the comparison's (`TrialSettings`).
        subject: the body size of the person recorded.
    """

    trials: tuple[Path, ...]
    bc_mm: tuple[float, ...]
    ba_mm: tuple[float, ...]
    support_mode: SupportMode = SupportMode.PROFILE
    objective: Objective = field(default_factory=lambda: {"deltoid": 1.0})
    refine: bool = False
    criterion: Criterion = Criterion.POLY3
    window_s: tuple[float, float] | None = None
    stability: bool = True
    subject: Subject = field(default_factory=Subject)

    def settings(self, bc_mm: float, ba_mm: float) -> TrialSettings:
        return TrialSettings(
            bc_mm=bc_mm,
            ba_mm=ba_mm,
            support_mode=self.support_mode,
            criterion=self.criterion,
            stability=self.stability,
            window_s=self.window_s,
        )


@dataclass(frozen=True)
class DesignResult:
    """A finished design: every setting's row (sorted by B_a, then B_c), the best per
    objective and combined, the files written and the tasks that failed."""

    rows: tuple[SettingRow, ...]
    best: dict[str, SettingRow | None]
    files: tuple[Path, ...]
    failed_tasks: int
    batch_dir: Path

    def lines(self) -> list[str]:
        return table_lines(self.rows, self.best)


def check_design(design: SettingDesign) -> None:
    """Refuse what cannot run, before anything is written.

    Raises:
        SettingError: no trial, two trials of one name, an empty grid, a value listed
            twice, or a setting outside the device's range.
        TrialError: a trial that is missing or not a trial file, or a window outside it.
    """
    if not design.trials:
        raise SettingError("No trial given; name one or more trial files (.c3d, .mot, ...).")
    names: dict[str, Path] = {}
    for trial in design.trials:
        check_trial_path(trial)
        if trial.stem in names:
            raise SettingError(
                f"Two trials are named {trial.stem!r} ({names[trial.stem]} and {trial}); "
                "results are filed by name, so rename one."
            )
        names[trial.stem] = trial
    for option, values in (("--bc-mm", design.bc_mm), ("--ba-mm", design.ba_mm)):
        if not values:
            raise SettingError(f"{option} lists no value; give at least one, e.g. 20,30.")
        for value in values:
            if values.count(value) > 1:
                raise SettingError(f"{option} lists {value:g} twice; give each value once.")
    params = load_parameters()
    for bc, ba in itertools.product(design.bc_mm, design.ba_mm):
        check_setting_mm(bc, ba, params, names=OPTION_NAMES)
    for trial in design.trials:
        check_window(trial, design.window_s)


def _batch(
    design: SettingDesign,
    settings: Sequence[TrialSettings],
    out_dir: Path,
    name: str,
    run_options: dict,
) -> BatchResult:
    config = BatchConfig(
        path=out_dir.absolute(),  # no file: the design's folder
        name=name,
        trials=tuple(sorted((t.absolute() for t in design.trials), key=lambda p: p.stem)),
        settings=tuple(settings),
        subject=design.subject,
    )
    return run_batch(config, out_dir=out_dir / BATCH_DIR, **run_options)


def _searches(design: SettingDesign, grid: list[SettingRow]) -> dict[float, BracketSearch]:
    """Per B_a, the search between the best grid level's neighbours (see the module)."""
    lo_mm, hi_mm = (v * 1000 for v in load_parameters().bc_range_m)
    levels = sorted(design.bc_mm)
    searches = {}
    for ba in design.ba_mm:
        rows = [r for r in grid if r.ba_mm == ba]
        complete = [r for r in rows if r.complete]
        if not complete:
            continue
        best = min(complete, key=lambda r: r.combined).bc_mm
        i = levels.index(best)
        lo = levels[i - 1] if i > 0 else lo_mm
        hi = levels[i + 1] if i + 1 < len(levels) else hi_mm
        if not lo < hi:
            continue  # a single level at a one-point range: nothing to search
        known = {r.bc_mm: r.combined if r.complete else math.nan for r in rows}
        searches[ba] = BracketSearch(
            lo, hi, known, tolerance=REFINE_TOLERANCE_MM, resolution=REFINE_RESOLUTION_MM
        )
    return searches


def _refine(
    design: SettingDesign, grid: list[SettingRow], out_dir: Path, run_options: dict
) -> list[SettingRow]:
    """The refine rounds' rows, in the order evaluated."""
    searches = _searches(design, grid)
    found: list[SettingRow] = []
    for round_number in itertools.count(1):
        points = {ba: s.next_point() for ba, s in searches.items()}
        points = {ba: bc for ba, bc in points.items() if bc is not None}
        if not points:
            return found
        settings = [design.settings(bc, ba) for ba, bc in points.items()]
        result = _batch(
            design, settings, out_dir, f"design-setting refine {round_number}", run_options
        )
        rows = setting_rows(result.records, design.objective, source="refine")
        for row in rows:
            searches[row.ba_mm].add(row.bc_mm, row.combined if row.complete else math.nan)
        found += rows


def run_design_setting(
    design: SettingDesign,
    *,
    out_dir: str | Path,
    executor: str = "local",
    scheduler: str | None = None,
    workers: int | None = None,
    quiet: bool = False,
    command: Sequence[str] | None = None,
) -> DesignResult:
    """Run the grid (and the refine rounds), then write settings.csv, best.json and
    tradeoff.png into `out_dir`; the batches go to ``out_dir/batch``.

    Args:
        executor, scheduler, workers, quiet, command: as `run_batch`'s.

    Raises:
        ExosimError: a bad design or option (`check_design`, `run_batch`), or another run
            writing to the folder (nothing is written then).
    """
    check_design(design)
    run_options = {
        "executor": executor,
        "scheduler": scheduler,
        "workers": workers,
        "quiet": quiet,
        "command": command,
    }
    out_dir = Path(out_dir)
    with output_folder(out_dir, stale=(f"{STAGING_PREFIX}*",)) as out_dir:
        grid_settings = [
            design.settings(bc, ba) for bc, ba in itertools.product(design.bc_mm, design.ba_mm)
        ]
        result = _batch(design, grid_settings, out_dir, "design-setting", run_options)
        rows = setting_rows(result.records, design.objective, source="grid")
        refine = None
        if design.refine:
            refined = _refine(design, rows, out_dir, run_options)
            if refined:  # the batch's reports, listing every setting evaluated
                every = grid_settings + [design.settings(r.bc_mm, r.ba_mm) for r in refined]
                result = _batch(design, every, out_dir, "design-setting", run_options)
            rows += refined
            refine = {
                "tolerance_mm": REFINE_TOLERANCE_MM,
                "resolution_mm": REFINE_RESOLUTION_MM,
                "evaluated": len(refined),
            }
        rows.sort(key=lambda r: (r.ba_mm, r.bc_mm))
        best = best_settings(rows)
        data = best_json_data(rows, best, design.objective, trials=design.trials, refine=refine)
        files = write_design_files(out_dir, rows, best, data)
    return DesignResult(
        rows=tuple(rows),
        best=best,
        files=tuple(files),
        failed_tasks=sum(r.failed for r in rows),
        batch_dir=out_dir / BATCH_DIR,
    )
