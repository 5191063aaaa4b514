"""What `exosim design setting` writes: settings.csv, best.json, tradeoff.png, the table.

The three files are written to a hidden staging folder in the output folder and renamed
into place together at the end, so none is ever half-written.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from exosim.app.design.setting_table import COMBINED, SettingRow
from exosim.comparison.objectives import OBJECTIVES, Objective

__all__ = [
    "BEST_JSON",
    "SETTINGS_COLUMNS",
    "SETTINGS_CSV",
    "STAGING_PREFIX",
    "TRADEOFF_PNG",
    "best_json_data",
    "settings_csv_text",
    "table_lines",
    "write_design_files",
]

SETTINGS_CSV, BEST_JSON, TRADEOFF_PNG = "settings.csv", "best.json", "tradeoff.png"
STAGING_PREFIX = ".design-"
SETTINGS_COLUMNS = (
    "bc_mm",
    "ba_mm",
    "support_mode",
    "source",
    "trials",
    "failed",
    *OBJECTIVES,
    COMBINED,
    "deltoid_reduction_pct",
)


def _number(value: float) -> str:
    """A float as Python's shortest round-trip text; empty for NaN (no value)."""
    return "" if math.isnan(value) else repr(value)


def settings_csv_text(rows: Sequence[SettingRow]) -> str:
    """One line per setting, columns `SETTINGS_COLUMNS`."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SETTINGS_COLUMNS)
    for r in rows:
        writer.writerow(
            [
                f"{r.bc_mm:g}",
                f"{r.ba_mm:g}",
                r.support_mode.value,
                r.source,
                r.trials,
                r.failed,
                *(_number(r.objectives[name]) for name in OBJECTIVES),
                _number(r.combined),
                _number(r.deltoid_reduction_pct),
            ]
        )
    return buffer.getvalue()


def _json_number(value: float) -> float | None:
    """A float for JSON: None (null) for NaN, which JSON has no word for."""
    return None if math.isnan(value) else value


def _setting_json(row: SettingRow, name: str) -> dict:
    return {
        "bc_mm": row.bc_mm,
        "ba_mm": row.ba_mm,
        "support_mode": row.support_mode.value,
        "source": row.source,
        "value": _json_number(row.value(name)),
        "objectives": {key: _json_number(v) for key, v in row.objectives.items()},
        COMBINED: _json_number(row.combined),
        "deltoid_reduction_pct": _json_number(row.deltoid_reduction_pct),
    }


def best_json_data(
    rows: Sequence[SettingRow],
    best: dict[str, SettingRow | None],
    objective: Objective,
    *,
    trials: Sequence[Path],
    refine: dict | None,
) -> dict:
    """best.json: the objective's weights, the trials, the best setting per objective
    (None where no setting is complete) and the settings with failed tasks."""
    return {
        "objective": objective,
        "trials": [str(t) for t in trials],
        "settings": len(rows),
        "refine": refine,
        "best": {
            name: (_setting_json(row, name) if row is not None else None)
            for name, row in best.items()
        },
        "failed_settings": [
            {"bc_mm": r.bc_mm, "ba_mm": r.ba_mm, "failed": r.failed} for r in rows if r.failed
        ],
    }


def table_lines(rows: Sequence[SettingRow], best: dict[str, SettingRow | None]) -> list[str]:
    """The printed table: every setting with its objectives, then the best per objective."""
    header = f"{'B_c mm':>7}{'B_a mm':>7}  {'source':7}" + "".join(
        f"{name:>11}" for name in (*OBJECTIVES, COMBINED)
    )
    lines = [header + f"{'deltoid red. %':>15}{'failed':>7}"]
    for r in rows:
        values = "".join(f"{r.value(name):11.4g}" for name in (*OBJECTIVES, COMBINED))
        lines.append(
            f"{r.bc_mm:7g}{r.ba_mm:7g}  {r.source:7}{values}"
            f"{r.deltoid_reduction_pct:15.1f}{r.failed:7d}"
        )
    for name, row in best.items():
        if row is None:
            lines.append(f"best {name}: none (every setting has a failed task)")
        else:
            lines.append(
                f"best {name}: B_c {row.bc_mm:g} mm, B_a {row.ba_mm:g} mm ({row.value(name):.4g})"
            )
    return lines


@contextlib.contextmanager
def _staging(out_dir: Path) -> Iterator[Path]:
    staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out_dir))
    try:
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def write_design_files(
    out_dir: Path,
    rows: Sequence[SettingRow],
    best: dict[str, SettingRow | None],
    best_json: dict,
) -> list[Path]:
    """settings.csv, best.json and tradeoff.png into `out_dir` (staged, then renamed)."""
    from exosim.review.tradeoff_figure import TradeoffPoint, plot_tradeoff

    chosen = best[COMBINED]
    points = [
        TradeoffPoint(
            label=f"{r.bc_mm:g}/{r.ba_mm:g}",
            group=f"B_a {r.ba_mm:g} mm",
            deltoid_reduction_pct=r.deltoid_reduction_pct,
            opposition=r.objectives["opposition"],
            best=r is chosen,
        )
        for r in rows
        if r.complete
    ]
    weights = ", ".join(f"{name}={weight:g}" for name, weight in best_json["objective"].items())
    title = f"labels B_c/B_a [mm]; best by {weights}"
    with _staging(out_dir) as staging:
        (staging / SETTINGS_CSV).write_text(settings_csv_text(rows), encoding="utf-8")
        (staging / BEST_JSON).write_text(
            json.dumps(best_json, indent=2, allow_nan=False) + "\n", encoding="utf-8"
        )
        plot_tradeoff(points, staging / TRADEOFF_PNG, title=title)
        names = (SETTINGS_CSV, BEST_JSON, TRADEOFF_PNG)
        for name in names:
            os.replace(staging / name, out_dir / name)
    return [out_dir / name for name in names]
