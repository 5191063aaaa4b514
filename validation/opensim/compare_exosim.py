"""Set `exosim trial` results beside this folder's OpenSim reference (standard library only).

    python compare_exosim.py [--max-elevation-deg 120] CASE=RESULTS_DIR [CASE=RESULTS_DIR ...]

RESULTS_DIR is the `--out` folder of `exosim trial CASE.mot --support-mode ideal
--support-profile support_gauss.json --criterion poly2 ...` (frames_free.csv,
frames_exo.csv); CASE may carry a suffix after `_` (`overhead_reclined`) to tell
variants apart. Prints a Markdown table: per case, the right arm's mean DELT1 and INFSP
activation, mean GH force magnitude and largest reserve, Free and Exo, and the
reduction 1 − mean Exo / mean Free [%], for OpenSim (frames.csv) and exosim, and the
root mean square of exosim's per-frame value less OpenSim's (frames matched by time). With
--max-elevation-deg, only frames with shoulder_elv at or below it count.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

HERE = Path(__file__).resolve().parent
# label, OpenSim frames.csv column, exosim frames_*.csv column
QUANTITIES = (
    ("DELT1", "DELT1", "DELT1"),
    ("INFSP", "INFSP", "INFSP"),
    ("GH force N", "gh_force_N", "gh_magnitude_N"),
)


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def _reduction(free: float, exo: float) -> str:
    """1 − exo / free [%], or "–" where free is below the table's last digit."""
    return f"{100 * (1 - exo / free):.0f}" if free >= 5e-4 else "–"


def _series(rows: list[dict], time_key: str, columns: dict[str, str]) -> dict[int, dict]:
    """Per frame (keyed by its time in ms), each label's value."""
    return {
        round(1000 * float(r[time_key])): {label: float(r[col]) for label, col in columns.items()}
        for r in rows
    }


def _summary(series: dict[int, dict], reserve: float) -> dict[str, float]:
    out = {label: _mean([frame[label] for frame in series.values()]) for label, _, _ in QUANTITIES}
    out["reserve"], out["frames"], out["series"] = reserve, len(series), series
    return out


def opensim_means(case: str, condition: str, max_elv_deg: float) -> dict[str, float]:
    with open(HERE / "frames.csv", encoding="utf-8") as fh:
        rows = [
            r
            for r in csv.DictReader(fh)
            if r["case"] == case
            and r["condition"] == condition
            and float(r["shoulder_elv_deg"]) <= max_elv_deg
        ]
    series = _series(rows, "time_s", {label: col for label, col, _ in QUANTITIES})
    return _summary(series, max(float(r["reserve_max_abs_Nm"]) for r in rows))


def exosim_means(results: Path, condition: str, max_elv_deg: float) -> dict[str, float]:
    with open(results / f"frames_{condition}.csv", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["shoulder_elv_r_deg"]) <= max_elv_deg]
    series = _series(rows, "time_s", {label: col for label, _, col in QUANTITIES})
    reserves = [c for c in rows[0] if c.startswith("reserve_") and c.endswith("_r_Nm")]
    return _summary(series, max(abs(float(r[c])) for r in rows for c in reserves))


def rms_difference(ours: dict, theirs: dict, label: str) -> float:
    """Root mean square of exosim's value less OpenSim's over the frames both have."""
    times = ours["series"].keys() & theirs["series"].keys()
    squares = [(ours["series"][t][label] - theirs["series"][t][label]) ** 2 for t in times]
    return math.sqrt(_mean(squares))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="CASE=RESULTS_DIR")
    parser.add_argument("--max-elevation-deg", type=float, default=math.inf)
    args = parser.parse_args()
    print(
        "| case | quantity | OpenSim Free | OpenSim Exo | OpenSim red. % "
        "| exosim Free | exosim Exo | exosim red. % | RMS per frame Free | Exo |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run in args.runs:
        case, _, folder = run.partition("=")
        base = case.split("_")[0]
        limit = args.max_elevation_deg
        of, oe = opensim_means(base, "free", limit), opensim_means(base, "exo", limit)
        ef, ee = exosim_means(Path(folder), "free", limit), exosim_means(Path(folder), "exo", limit)
        for label, _, _ in QUANTITIES:
            fmt = "{:.0f}" if label.startswith("GH") else "{:.3f}"
            cells = [fmt.format(x) for x in (of[label], oe[label], ef[label], ee[label])]
            red_o, red_e = _reduction(of[label], oe[label]), _reduction(ef[label], ee[label])
            rms = [fmt.format(rms_difference(e, o, label)) for e, o in ((ef, of), (ee, oe))]
            print(
                f"| {case} | {label} | {cells[0]} | {cells[1]} | {red_o} "
                f"| {cells[2]} | {cells[3]} | {red_e} | {rms[0]} | {rms[1]} |"
            )
        print(
            f"| {case} | largest reserve N·m | {of['reserve']:.2f} | {oe['reserve']:.2f} | "
            f"| {ef['reserve']:.2f} | {ee['reserve']:.2f} | | | |"
        )
        if of["frames"] != ef["frames"]:
            print(f"| {case} | frames | {of['frames']} | | | {ef['frames']} | | | | |")


if __name__ == "__main__":
    main()
