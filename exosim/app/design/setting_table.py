"""The design table: each device setting's objectives over the trials, and the best ones.

A setting's objective is the mean over the trials of each trial's value (summary.json's
``objectives``, `exosim.comparison.objectives`), each trial weighing the same whatever
its length. A setting with a failed task has no values (NaN): it is reported with its
failures, never averaged over fewer trials, and cannot be best.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from exosim.app.batch.tasks import TaskRecord, TaskStatus
from exosim.comparison.objectives import OBJECTIVES, Objective, combined
from exosim.comparison.support_mode import SupportMode

__all__ = ["COMBINED", "SettingRow", "best_settings", "deltoid_reduction_pct", "setting_rows"]

COMBINED = "combined"
"""The name of the weighted sum of the chosen objectives, beside `OBJECTIVES`."""


@dataclass(frozen=True)
class SettingRow:
    """One device setting over every trial.

    Attributes:
        bc_mm, ba_mm: the setting [mm].
        support_mode: how the device acts.
        source: ``grid`` (the options' levels) or ``refine`` (a point of the 1-D search).
        trials: the trials the setting ran on.
        failed: how many of its tasks failed.
        objectives: every objective of `OBJECTIVES`, the mean over the trials (NaN if
            any task failed).
        deltoid_reduction_pct: the study's anterior-deltoid reduction [%]
            (``reduction_pct_mean``), the mean over each trial's arms, then over the trials.
        combined: the chosen objective's weighted sum of `objectives`.
    """

    bc_mm: float
    ba_mm: float
    support_mode: SupportMode
    source: str
    trials: int
    failed: int
    objectives: dict[str, float]
    deltoid_reduction_pct: float
    combined: float

    @property
    def complete(self) -> bool:
        """Every task succeeded and the combined objective is a number."""
        return self.failed == 0 and math.isfinite(self.combined)

    def value(self, name: str) -> float:
        """An objective of `OBJECTIVES`, or `COMBINED`."""
        return self.combined if name == COMBINED else self.objectives[name]


def deltoid_reduction_pct(summary: dict) -> float:
    """The mean of a task summary's arms' ``anterior_deltoid*.reduction_pct_mean`` [%]."""
    values = [
        summary[key]["reduction_pct_mean"]
        for key in ("anterior_deltoid", "anterior_deltoid_l")
        if key in summary
    ]
    return sum(values) / len(values) if values else math.nan


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else math.nan


def setting_rows(
    records: Iterable[TaskRecord], objective: Objective, *, source: str
) -> list[SettingRow]:
    """A row per setting of `records` (a batch's, every trial of each setting), in the
    order the settings first appear."""
    groups: dict[tuple[float, float, SupportMode], list[TaskRecord]] = {}
    for record in records:
        s = record.settings
        groups.setdefault((s.bc_mm, s.ba_mm, s.support_mode), []).append(record)
    rows = []
    for (bc_mm, ba_mm, mode), group in groups.items():
        failed = sum(r.status is TaskStatus.FAILED for r in group)
        summaries = [r.summary for r in group if r.summary is not None]
        if failed:
            values = dict.fromkeys(OBJECTIVES, math.nan)
            reduction = math.nan
        else:
            values = {
                name: _mean([s["objectives"][name] for s in summaries]) for name in OBJECTIVES
            }
            reduction = _mean([deltoid_reduction_pct(s) for s in summaries])
        rows.append(
            SettingRow(
                bc_mm=bc_mm,
                ba_mm=ba_mm,
                support_mode=mode,
                source=source,
                trials=len(group),
                failed=failed,
                objectives=values,
                deltoid_reduction_pct=reduction,
                combined=combined(values, objective),
            )
        )
    return rows


def best_settings(rows: Iterable[SettingRow]) -> dict[str, SettingRow | None]:
    """Per objective of `OBJECTIVES` and `COMBINED`, the complete row of least value (ties:
    the first), None if no row is complete."""
    complete = [r for r in rows if r.complete]
    best: dict[str, SettingRow | None] = {}
    for name in (*OBJECTIVES, COMBINED):
        finite = [r for r in complete if math.isfinite(r.value(name))]
        best[name] = min(finite, key=lambda r: r.value(name)) if finite else None
    return best
