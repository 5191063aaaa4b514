"""A trial's one-page report, ``report.html``: readable offline, every image inline.

What it holds: the setting, the summary table beside the study's published reductions
(`exosim.comparison.study`), the figures, the flagged and failed frames as time
intervals, the inverse kinematics' residuals, the warnings, and how it was made (the
command line, exosim's commit and the packages' versions, `html_page.Provenance`).
Its numbers are summary.json's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from exosim.comparison.pipeline import ComparisonResult
from exosim.comparison.study import STUDY_BC_MM, STUDY_REDUCTIONS_PCT
from exosim.dynamics.analysis import ConditionResult
from exosim.dynamics.recruitment import SolveStatus
from exosim.mocap.ik import IKResult
from exosim.model.frame_equilibrium import FrameStatus
from exosim.review.html_page import (
    Provenance,
    number_cell,
    page,
    png_img,
    provenance_section,
    text,
)

__all__ = ["FrameGroup", "frame_groups", "frame_intervals", "trial_report_html"]

SHOWN_INTERVALS = 5  # time intervals listed per kind of frame; the rest are counted
WORST_MARKERS = 5  # markers named with their mean error
FIGURE_CAPTIONS = {
    "shoulder_angle.png": "Shoulder elevation, Free and Exo (the study's Figure 8).",
    "anterior_deltoid.png": "Anterior deltoid (DELT1) activation (Figure 9).",
    "gh_forces.png": "Glenohumeral reaction components (Figure 10).",
}
SOLVER_KINDS = (
    (SolveStatus.FAILED, "failed: no activations, left out of the means"),
    (SolveStatus.RELAXED, "relaxed: the stability cone out of reach, its limits raised"),
    (SolveStatus.FALLBACK, "fallback: solved by the interior-point method"),
    (SolveStatus.MAX_ITERATIONS, "short of optimal: the interior point's iteration cap"),
)
DEVICE_KINDS = (
    (FrameStatus.NOT_CONVERGED, "device equilibrium not converged"),
    (FrameStatus.CUFF_UNREACHABLE, "a cuff cannot reach the arm"),
)
QUANTITIES = (  # (right arm's summary key, label)
    ("anterior_deltoid", "anterior deltoid activation"),
    ("gh_infero_superior", "GH infero-superior [N]"),
    ("gh_antero_posterior", "GH antero-posterior [N]"),
    ("gh_distraction", "GH distraction [N]"),
    ("gh_magnitude", "GH magnitude [N]"),
)


@dataclass(frozen=True)
class FrameGroup:
    """The frames of one kind in one source (Free, Exo, device, inverse kinematics).

    Attributes:
        intervals_s: runs of consecutive frames as (first, last) times [s].
    """

    source: str
    kind: str
    count: int
    intervals_s: tuple[tuple[float, float], ...]


def frame_intervals(mask: np.ndarray, times_s: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Runs of consecutive True frames of `mask` (n,) as (first, last) times (n,) [s]."""
    index = np.flatnonzero(mask)
    if index.size == 0:
        return ()
    breaks = np.flatnonzero(np.diff(index) > 1)
    starts = index[np.concatenate([[0], breaks + 1])]
    ends = index[np.concatenate([breaks, [index.size - 1]])]
    return tuple((float(times_s[a]), float(times_s[b])) for a, b in zip(starts, ends, strict=True))


def frame_groups(result: ComparisonResult) -> list[FrameGroup]:
    """Flagged, failed, relaxed, fallback and short-of-optimal frames per condition, the
    device's flagged equilibria, inside the window (as summary.json counts them); the
    inverse kinematics' flagged frames over the whole trial."""
    times, window = result.free.times_s, result.window
    groups = []

    def add(source: str, kind: str, mask: np.ndarray) -> None:
        groups.append(FrameGroup(source, kind, int(mask.sum()), frame_intervals(mask, times)))

    for source, condition in (("Free", result.free), ("Exo", result.exo)):
        flagged = condition.flagged & window
        add(source, "flagged: a side not converged, relaxed, or on its reserves", flagged)
        for status, kind in SOLVER_KINDS:
            add(source, kind, _any_side(condition, status) & window)
    if result.device_flag is not None:
        status = np.array(result.device_flag.status)
        for device_status, kind in DEVICE_KINDS:
            add("device", kind, (status == device_status.value) & window)
    ik = result.kinematics.ik
    if ik is not None:
        flagged = np.asarray(ik.flagged, dtype=bool)
        add("inverse kinematics", "flagged: marker RMS over the limit or not converged", flagged)
    return groups


def _any_side(condition: ConditionResult, status: SolveStatus) -> np.ndarray:
    return (condition.status == status).any(axis=1)


def trial_report_html(
    result: ComparisonResult,
    summary: Mapping,
    figures: Mapping[str, bytes],
    provenance: Provenance,
    *,
    files: Sequence[str] = (),
) -> str:
    """The report of one comparison.

    Args:
        result: the comparison (for its frames).
        summary: its summary.json contents (for every number in the tables).
        figures: PNG bytes by file name, in the order shown.
        provenance: how the results were made.
        files: the other files written beside the report, linked by relative name.
    """
    title = f"exosim: {summary['trial']}"
    sections = [
        f"<h1>{text(title)}</h1>",
        _setting_paragraph(summary, result),
        _summary_section(summary),
        _figure_section(figures),
        _frames_section(frame_groups(result), summary),
        _ik_section(summary.get("inverse_kinematics"), result.kinematics.ik),
        _warning_section(summary.get("warnings", [])),
        _files_section(files),
        provenance_section(provenance),
    ]
    return page(title, "\n".join(s for s in sections if s))


def _setting_paragraph(summary: Mapping, result: ComparisonResult) -> str:
    s = summary["setting"]
    parts = [
        f"B_c {s['bc_mm']:g} mm, B_a {s['ba_mm']:g} mm, {s['support_mode']} support",
        f"criterion {summary['criterion']}",
        "stability constraint on" if summary["stability"] else "no stability constraint",
        "passive forces acting" if summary["passive_forces"] else "passive forces left out",
    ]
    if result.settings.support_profile is not None:
        parts.append(f"support profile {result.settings.support_profile}")
    if result.settings.calibration is not None:
        parts.append(f"device calibration {result.settings.calibration}")
    start, end = summary["window_s"]
    return (
        f"<p>{text('; '.join(parts))}.<br>{summary['frames']} frames, {start:.2f}–{end:.2f} s. "
        f"{text(_selection_sentence(summary['selection']))}</p>"
    )


def _selection_sentence(selection: Mapping) -> str:
    names = {"r": "right", "l": "left"}
    counts = ", ".join(
        f"{names[s]} {selection[f'frames_{s}']}" for s in "rl" if f"frames_{s}" in selection
    )
    if selection["rule"] == "window":
        return f"Summarised: every frame of the time window ({counts} frames)."
    low, high = selection["elevation_range_deg_low"], selection["elevation_range_deg_high"]
    return (
        f"Summarised: the task phase, the frames whose shoulder elevation is within the "
        f"device's range {low:g}–{high:g}° ({counts} frames)."
    )


def _summary_section(summary: Mapping) -> str:
    header = (
        "<tr><th>quantity</th><th>Free mean</th><th>Exo mean</th><th>reduction %</th>"
        "<th>SD</th><th>of means %</th><th>below floor</th><th>study's reduction %</th></tr>"
    )
    rows = []
    for side, suffix in (("right", ""), ("left", "_l")):
        for key, label in QUANTITIES:
            side_key = (
                key + suffix if key == "anterior_deltoid" else key.replace("gh", f"gh{suffix}")
            )
            if side_key not in summary:
                continue
            row = summary[side_key]
            study = STUDY_REDUCTIONS_PCT.get(key)
            study_cell = '<td class="num">—</td>'
            if study is not None:
                study_cell = f'<td class="num">{study.mean_pct:.2f} (SD {study.sd_pct:.2f})</td>'
            digits = ".3f" if key == "anterior_deltoid" else ".1f"
            rows.append(
                f'<tr data-key="{text(side_key)}"><td>{text(label)}, {side}</td>'
                + number_cell(row["free_mean"], digits)
                + number_cell(row["exo_mean"], digits)
                + number_cell(row["reduction_pct_mean"], ".1f")
                + number_cell(row["reduction_pct_sd"], ".1f")
                + number_cell(row["reduction_pct_of_means"], ".1f")
                + number_cell(row["below_floor"], "d")
                + study_cell
                + "</tr>"
            )
    selection = summary["selection"]
    setting = summary["setting"]
    other = "" if setting["bc_mm"] == STUDY_BC_MM else f", not this run's {setting['bc_mm']:g} mm"
    note = (
        "Free and Exo: means of the signed values; reduction % and SD: the per-frame relative "
        "reduction 100·(|Free| − |Exo|)/|Free|, leaving out frames whose Free value is below "
        f"{selection['floor_activation']:g} (activation) or {selection['floor_force_N']:g} N, "
        "counted under below floor; of means %: the reduction of the mean magnitudes. The "
        "study's values are its own subject's recorded task on AnyBody's shoulder at B_c "
        f"{STUDY_BC_MM:g} mm{other} (paper, section 3.2)."
    )
    return (
        "<h2>Free against Exo</h2>\n"
        f'<table id="summary">{header}{"".join(rows)}</table>\n<p class="note">{text(note)}</p>'
    )


def _figure_section(figures: Mapping[str, bytes]) -> str:
    blocks = [
        f"<figure>{png_img(png, name)}<figcaption>{text(FIGURE_CAPTIONS.get(name, name))}"
        "</figcaption></figure>"
        for name, png in figures.items()
    ]
    return "<h2>Figures</h2>\n" + "\n".join(blocks) if blocks else ""


def _frames_section(groups: Sequence[FrameGroup], summary: Mapping) -> str:
    rows = []
    for group in groups:
        when = "; ".join(_interval_text(a, b) for a, b in group.intervals_s[:SHOWN_INTERVALS])
        more = len(group.intervals_s) - SHOWN_INTERVALS
        if more > 0:
            when += f"; and {more} more"
        count_class = "num warn" if group.count else "num"
        rows.append(
            f"<tr><td>{text(group.source)}</td><td>{text(group.kind)}</td>"
            f'<td class="{count_class}">{group.count}</td><td>{text(when or "—")}</td></tr>'
        )
    relaxation, reserve = summary["relaxation_max_N"], summary["reserve_max_Nm"]
    note = (
        f"Counted inside the time window; the inverse kinematics over the whole trial. Largest "
        f"relaxation: Free {relaxation['free']:.1f} N, Exo {relaxation['exo']:.1f} N; largest "
        f"reserve torque: Free {_number_text(reserve['free'])} N·m, Exo "
        f"{_number_text(reserve['exo'])} N·m. Each frame's status is in frames_free.csv and "
        "frames_exo.csv (the device's reason in device_flag_reason)."
    )
    return (
        '<h2>Flagged and failed frames</h2>\n<table id="frames"><tr><th>source</th>'
        f"<th>frames</th><th>count</th><th>when</th></tr>{''.join(rows)}</table>\n"
        f'<p class="note">{text(note)}</p>'
    )


def _interval_text(start_s: float, end_s: float) -> str:
    return f"{start_s:.2f} s" if start_s == end_s else f"{start_s:.2f}–{end_s:.2f} s"


def _number_text(value: float) -> str:
    return f"{value:.2f}" if np.isfinite(value) else "—"


def _ik_section(ik: Mapping | None, ik_result: IKResult | None) -> str:
    """The residuals (summary.json's) and, per marker, the mean error of the worst."""
    if ik is None:
        return "<h2>Inverse kinematics</h2>\n<p>None: the trial gives joint angles.</p>"
    rows = [
        ("mean marker RMS [mm]", number_cell(ik["marker_rms_mean_mm"], ".2f")),
        ("largest marker RMS [mm]", number_cell(ik["marker_rms_max_mm"], ".2f")),
        ("at [s]", number_cell(ik["marker_rms_max_at_s"], ".2f")),
        ("largest marker error [mm]", number_cell(ik["marker_error_max_mm"], ".2f")),
        ("flagged frames", number_cell(ik["flagged_frames"], "d")),
        ("frames", number_cell(ik["frames"], "d")),
    ]
    table = "".join(f"<tr><th>{text(label)}</th>{cell}</tr>" for label, cell in rows)
    section = f'<h2>Inverse kinematics</h2>\n<table id="ik">{table}</table>'
    if ik_result is not None:
        section += "\n" + _marker_paragraph(ik_result)
    return section


def _marker_paragraph(ik: IKResult) -> str:
    """The markers used, the largest mean errors, and the coordinates no marker sees."""
    error_mm = 1000.0 * ik.marker_error_m
    seen = np.isfinite(error_mm)
    frames_seen = seen.sum(axis=0)
    mean_mm = np.where(seen, error_mm, 0.0).sum(axis=0) / np.maximum(frames_seen, 1)
    order = [i for i in np.argsort(-mean_mm) if frames_seen[i] > 0][:WORST_MARKERS]
    worst = ", ".join(f"{ik.marker_labels[i]} {mean_mm[i]:.1f} mm" for i in order)
    lines = [
        f"Markers used ({len(ik.marker_labels)}): {', '.join(ik.marker_labels)}.",
        f"Largest mean errors: {worst}." if worst else "",
        (
            f"Held (no marker determines them): {', '.join(ik.held_coordinates)}."
            if ik.held_coordinates
            else ""
        ),
    ]
    return f'<p class="note">{text(" ".join(line for line in lines if line))}</p>'


def _warning_section(warnings: Sequence[str]) -> str:
    if not warnings:
        return "<h2>Warnings</h2>\n<p>None.</p>"
    items = "".join(f"<li>{text(w)}</li>" for w in warnings)
    return f"<h2>Warnings</h2>\n<ul>{items}</ul>"


def _files_section(files: Sequence[str]) -> str:
    if not files:
        return ""
    links = ", ".join(f'<a href="{text(name)}">{text(name)}</a>' for name in files)
    return f"<h2>Files</h2>\n<p>{links}</p>"
