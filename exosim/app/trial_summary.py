"""The trial's summary as printed on the terminal by `exosim trial` and `exosim demo`."""

from __future__ import annotations

from exosim.app.trial_job import GH_COLUMNS, TrialOutcome
from exosim.comparison.pipeline import SIDE_PREFIX
from exosim.mocap.emg import MAX_LAG_S

__all__ = ["summary_lines"]


def summary_lines(outcome: TrialOutcome) -> list[str]:
    """The summary as a table for the terminal."""
    result = outcome.comparison
    data = outcome.summary()
    s = data["setting"]
    lines = [
        f"{data['trial']}: {data['frames']} frames, {data['window_s'][0]:.2f}–"
        f"{data['window_s'][1]:.2f} s; B_c {s['bc_mm']:g} mm, B_a {s['ba_mm']:g} mm, "
        f"{s['support_mode']} support, {data['criterion']}"
        + (", stability constraint" if data["stability"] else "")
        + (", passive forces" if data["passive_forces"] else ""),
        _selection_line(data["selection"], result.sides),
        f"{'':26}{'Free':>10}{'Exo':>10}{'reduction %':>13}{'SD':>7}{'of means %':>12}"
        f"{'below floor':>13}",
    ]
    for side in result.sides:
        suffix = SIDE_PREFIX[side]
        gh = "gh" if side == "r" else "gh_l"
        rows = [(f"anterior deltoid{suffix}", f"anterior_deltoid{suffix}")]
        rows += [(f"{gh} {c.replace('_', '-')} N", f"{gh}_{c}") for c in (*GH_COLUMNS, "magnitude")]
        for label, key in rows:
            row = data[key]
            lines.append(
                f"{label:26}{row['free_mean']:10.3f}{row['exo_mean']:10.3f}"
                f"{row['reduction_pct_mean']:13.1f}{row['reduction_pct_sd']:7.1f}"
                f"{row['reduction_pct_of_means']:12.1f}{row['below_floor']:13d}"
            )
    selection = data["selection"]
    lines.append(
        "reduction %, SD: the per-frame relative reduction, leaving out frames whose Free value "
        f"is below {selection['floor_activation']:g} (activation) or "
        f"{selection['floor_force_N']:g} N (force), counted under 'below floor'; of means %: "
        "the reduction of the mean magnitudes over every frame summarised"
    )
    flagged = data["flagged_frames"]
    device = ""
    if "device" in flagged:
        device = (
            f", device equilibrium {flagged['device']} (not converged "
            f"{flagged['device_not_converged']}, cuff cannot reach the arm "
            f"{flagged['device_cuff_unreachable']}; each frame's reason in frames_exo.csv)"
        )
    lines.append(f"flagged frames: Free {flagged['free']}, Exo {flagged['exo']}{device}")
    failed = data["failed_frames"]
    lines.append(
        f"failed frames (no activations, left out of the means): "
        f"Free {failed['free']}, Exo {failed['exo']}"
    )
    relaxed, relaxation = data["relaxed_frames"], data["relaxation_max_N"]
    lines.append(
        "relaxed frames (no activations meet the stability cone: its limits raised by the "
        f"least amount, in the means): Free {relaxed['free']} (up to {relaxation['free']:.1f} "
        f"N), Exo {relaxed['exo']} (up to {relaxation['exo']:.1f} N)"
    )
    ik = data.get("inverse_kinematics")
    if ik is not None:
        lines.append(
            f"inverse kinematics: marker RMS mean {ik['marker_rms_mean_mm']:.1f} mm, largest "
            f"{ik['marker_rms_max_mm']:.1f} mm (at {ik['marker_rms_max_at_s']:.2f} s), "
            f"{ik['flagged_frames']} of {ik['frames']} frames flagged"
        )
    lines += [f"warning: {sentence}" for sentence in outcome.warnings]
    for row in data.get("emg", []):
        for label in ("free", "exo"):
            c = row[label]
            edge = (
                f" (the edge of the ±{MAX_LAG_S * 1000:.0f} ms search: the best lag may lie "
                "beyond it)"
                if c["lag_at_search_edge"]
                else ""
            )
            lines.append(
                f"EMG {row['channel']} vs {row['muscle']} ({label}): r = {c['correlation']:.2f} "
                f"at lag {c['lag_s'] * 1000:.0f} ms{edge}, r = {c['zero_lag_correlation']:.2f} "
                f"at zero lag, RMS difference {c['rms_difference']:.3f}"
            )
    return lines


def _selection_line(selection: dict, sides: tuple[str, ...]) -> str:
    """Which frames the table is taken over, and how many were left out and why."""
    names = {"r": "right", "l": "left"}
    counts = ", ".join(f"{names[side]} {selection[f'frames_{side}']}" for side in sides)
    if selection["rule"] == "window":
        return f"summarised: every frame of the window (--window-s), {counts} frames"
    low, high = selection["elevation_range_deg_low"], selection["elevation_range_deg_high"]
    left_out = ", ".join(
        f"{names[side]} {selection[f'below_range_{side}']} below {low:g}° and "
        f"{selection[f'above_range_{side}']} above {high:g}°"
        for side in sides
    )
    return (
        f"summarised: the task phase, frames whose shoulder elevation is within the device's "
        f"range {low:g}–{high:g}° ({counts} frames; left out: {left_out}); --window-s START END "
        "takes a time window instead"
    )
