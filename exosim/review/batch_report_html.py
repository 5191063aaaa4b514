"""A batch's one-page report, ``report.html``: every task in one table, sortable by any
column (a click on its header), each row linking to its task's own report."""

from __future__ import annotations

import urllib.parse
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from exosim.comparison.study import STUDY_BC_MM, STUDY_REDUCTIONS_PCT
from exosim.review.html_page import Provenance, number_cell, page, provenance_section, text

__all__ = ["BatchRow", "batch_report_html"]

# (header, summary object, field, format) of the numeric columns
RESULT_COLUMNS = (
    ("deltoid red. % right", "anterior_deltoid", "reduction_pct_mean", ".1f"),
    ("left", "anterior_deltoid_l", "reduction_pct_mean", ".1f"),
    ("GH force red. % right", "gh_magnitude", "reduction_pct_mean", ".1f"),
    ("left", "gh_l_magnitude", "reduction_pct_mean", ".1f"),
    ("Free deltoid right", "anterior_deltoid", "free_mean", ".3f"),
    ("flagged Exo", "flagged_frames", "exo", "d"),
    ("failed Exo", "failed_frames", "exo", "d"),
    ("device flagged", "flagged_frames", "device", "d"),
    ("IK RMS mm", "inverse_kinematics", "marker_rms_mean_mm", ".1f"),
)

# Sorts the rows of a table.sortable by the clicked column: by each cell's data-value
# where it has one (numbers; empty ones last), else by its text; a second click reverses.
SORT_SCRIPT = """
document.querySelectorAll("table.sortable th").forEach((header, column) => {
  header.addEventListener("click", () => {
    const table = header.closest("table");
    const ascending = header.dataset.order !== "asc";
    table.querySelectorAll("th").forEach((h) => delete h.dataset.order);
    header.dataset.order = ascending ? "asc" : "desc";
    const key = (row) => {
      const cell = row.cells[column];
      return cell.dataset.value !== undefined ? cell.dataset.value : cell.textContent.trim();
    };
    const rows = Array.from(table.tBodies[0].rows);
    rows.sort((a, b) => {
      const x = key(a), y = key(b);
      if (x === "" || y === "") return (x === "") - (y === "");
      const order = isNaN(x) || isNaN(y) ? x.localeCompare(y) : Number(x) - Number(y);
      return ascending ? order : -order;
    });
    table.tBodies[0].append(...rows);
  });
});
"""


@dataclass(frozen=True)
class BatchRow:
    """One task as the batch report shows it.

    Attributes:
        directory: the task folder, relative to the batch folder.
        status: ``ok`` or ``failed``.
        error: a failed task's one-sentence error.
        summary: the task's summary.json contents (None if it failed).
        report: the task report's path relative to the batch folder, None if there is none.
    """

    trial: str
    directory: str
    bc_mm: float
    ba_mm: float
    support_mode: str
    status: str
    error: str = ""
    reused: bool = False
    summary: Mapping | None = None
    report: str | None = None


def batch_report_html(
    name: str,
    rows: Sequence[BatchRow],
    provenance: Provenance,
    *,
    run: Mapping,
) -> str:
    """The batch's report.

    Args:
        name: the batch's name.
        rows: one per task, in the batch's order.
        provenance: how the batch was run.
        run: ``started``, ``finished`` (ISO times), ``seconds``, ``executor``, ``workers``.
    """
    title = f"exosim batch: {name}"
    failed = sum(r.status != "ok" for r in rows)
    reused = sum(r.reused for r in rows)
    deltoid = STUDY_REDUCTIONS_PCT["anterior_deltoid"]
    summary_line = (
        f"{len(rows)} tasks: {len(rows) - failed} ok ({reused} reused from an earlier run), "
        f"{failed} failed. Run {run['started']} to {run['finished']} ({run['seconds']:.1f} s) "
        f"on the {run['executor']} executor."
    )
    note = (
        "Reductions: the mean per-frame relative reduction of each task's summary "
        f"(its report explains it); the study found {deltoid.mean_pct:.2f} % for the "
        f"anterior deltoid at B_c {STUDY_BC_MM:g} mm. Click a column's header to sort by it."
    )
    headers = ["trial", "B_c mm", "B_a mm", "support", "status"]
    headers += [column[0] for column in RESULT_COLUMNS] + ["task"]
    head = "".join(f"<th>{text(h)}</th>" for h in headers)
    body = "".join(_row(r) for r in rows)
    sections = [
        f"<h1>{text(title)}</h1>",
        f"<p>{text(summary_line)}</p>",
        f'<table class="sortable" id="tasks"><thead><tr>{head}</tr></thead>'
        f"<tbody>{body}</tbody></table>",
        f'<p class="note">{text(note)}</p>',
        provenance_section(provenance),
    ]
    return page(title, "\n".join(sections), script=SORT_SCRIPT)


def _row(row: BatchRow) -> str:
    cells = [
        f"<td>{text(row.trial)}</td>",
        number_cell(row.bc_mm, "g"),
        number_cell(row.ba_mm, "g"),
        f"<td>{text(row.support_mode)}</td>",
        f"<td>{text(row.status)}{' (reused)' if row.reused else ''}</td>",
    ]
    summary = row.summary or {}
    for _, key, field_name, fmt in RESULT_COLUMNS:
        cells.append(number_cell(summary.get(key, {}).get(field_name), fmt))
    if row.report is not None:
        href = urllib.parse.quote(row.report)
        cells.append(f'<td><a href="{text(href)}">{text(row.directory)}</a></td>')
    else:
        cells.append(f'<td class="error">{text(row.error or row.directory)}</td>')
    css = ' class="failed"' if row.status != "ok" else ""
    return f"<tr{css}>{''.join(cells)}</tr>"
