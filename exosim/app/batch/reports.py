"""The batch's reports: ``summary.csv``, ``batch.json`` and ``report.html``."""

from __future__ import annotations

import csv
import io
import json
import sys
from collections.abc import Iterable
from pathlib import Path

from exosim.app.batch.config import BatchConfig
from exosim.app.batch.tasks import TaskRecord, TaskStatus
from exosim.app.provenance import package_version
from exosim.app.trial_job import REPORT_NAME
from exosim.files import atomic_path
from exosim.review.batch_report_html import BatchRow, batch_report_html
from exosim.review.html_page import Provenance

__all__ = [
    "LEADING_COLUMNS",
    "VERSIONED_PACKAGES",
    "batch_json_text",
    "batch_report_text",
    "summary_csv_text",
    "write_text",
]

LEADING_COLUMNS = ("trial", "bc_mm", "ba_mm", "support_mode", "criterion", "status", "error")


VERSIONED_PACKAGES = ("exosim", "mujoco", "myo-sim", "numpy", "dask", "distributed", "tqdm")


def _flat_figures(summary: dict | None) -> dict[str, object]:
    """summary.json's numbers as ``<object>_<field>`` columns (and ``frames``)."""
    out: dict[str, object] = {}
    for key, value in (summary or {}).items():
        if key in ("setting", "stability", "passive_forces"):
            continue  # in the leading columns and batch.json
        if isinstance(value, dict):
            for field_name, number in value.items():
                if isinstance(number, int | float):
                    out[f"{key}_{field_name}"] = number
        elif isinstance(value, int | float) and not isinstance(value, bool):
            out[key] = value
    return out


def summary_csv_text(records: Iterable[TaskRecord]) -> str:
    rows = []
    for r in records:
        s = r.settings
        row: dict[str, object] = {
            "trial": r.trial,
            "bc_mm": f"{s.bc_mm:g}",
            "ba_mm": f"{s.ba_mm:g}",
            "support_mode": s.support_mode.value,
            "criterion": s.criterion.value,
            "status": r.status.value,
            "error": r.error,
        }
        row.update(_flat_figures(r.summary))
        rows.append(row)
    columns = list(LEADING_COLUMNS)
    for row in rows:
        columns += [c for c in row if c not in columns]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n", restval="")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: repr(v) if isinstance(v, float) else v for k, v in row.items()})
    return buffer.getvalue()


def batch_json_text(config: BatchConfig, run: dict, records: list[TaskRecord]) -> str:
    tasks = [
        {
            "trial": r.trial,
            "directory": r.directory,
            "bc_mm": r.settings.bc_mm,
            "ba_mm": r.settings.ba_mm,
            "support_mode": r.settings.support_mode.value,
            "status": r.status.value,
            "error": r.error,
            "reused": r.reused,
            "attempts": r.attempts,
            "timings_s": r.timings_s,
            "worker": r.worker,
        }
        for r in records
    ]
    counts = {
        "tasks": len(records),
        "ok": sum(r.status is TaskStatus.OK for r in records),
        "failed": sum(r.status is TaskStatus.FAILED for r in records),
        "reused": sum(r.reused for r in records),
    }
    data = {
        "config": config.to_json(),
        "versions": {
            "python": sys.version.split()[0],
            **{name: package_version(name) for name in VERSIONED_PACKAGES},
        },
        **run,
        "counts": counts,
        "tasks": tasks,
    }
    return json.dumps(data, indent=2) + "\n"


def batch_report_text(
    config: BatchConfig,
    run: dict,
    records: list[TaskRecord],
    out_dir: Path,
    provenance: Provenance,
) -> str:
    """report.html: every task, linked to its folder's report where there is one."""
    rows = []
    for r in records:
        report = f"{r.directory}/{REPORT_NAME}"
        rows.append(
            BatchRow(
                trial=r.trial,
                directory=r.directory,
                bc_mm=r.settings.bc_mm,
                ba_mm=r.settings.ba_mm,
                support_mode=r.settings.support_mode.value,
                status=r.status.value,
                error=r.error,
                reused=r.reused,
                summary=r.summary,
                report=report if (out_dir / report).is_file() else None,
            )
        )
    return batch_report_html(config.name, rows, provenance, run=run)


def write_text(path: Path, text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
