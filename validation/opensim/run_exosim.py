"""Run exosim on this folder's OpenSim cases and set the results beside OpenSim's.

    python validation/opensim/run_exosim.py [--out DIR] [--mobl-body] [CASE ...]

Each CASE.mot (default: every case) is copied with a ``pelvis_tilt`` column of −10°
(the trunk reclined 10°, as MoBL-ARMS's locked ``r_z``) and run with
``exosim trial --support-mode ideal --support-profile support_gauss.json --criterion
poly2 --no-stability`` (OpenSim's static optimisation has no stability constraint);
then `compare_exosim.py` prints the table. Uses the ``exosim`` on PATH. With
``--mobl-body`` each trial runs with ``--body mobl-arms`` (MoBL-ARMS's size and segment
inertia, `exosim.model.mobl_inertia.mobl_human`, instead of exosim's default subject),
as `tests/test_opensim_cases.py` runs them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
CASES = ("overhead", "rest", "flexion", "abduction", "rotation", "reach", "across")
TRUNK_RECLINE_DEG = -10.0


def reclined_copy(mot: Path, out: Path) -> Path:
    """`mot` with a constant ``pelvis_tilt`` column added, written into folder `out`."""
    lines = mot.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    header = [
        f"nColumns={int(line.split('=')[1]) + 1}" if line.startswith("nColumns") else line
        for line in lines[: end + 1]
    ]
    labels = lines[end + 1] + "\tpelvis_tilt"
    rows = [f"{row}\t{TRUNK_RECLINE_DEG:g}" for row in lines[end + 2 :] if row.strip()]
    target = out / mot.name
    target.write_text("\n".join([*header, labels, *rows]) + "\n")
    return target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", default=list(CASES))
    parser.add_argument("--out", type=Path, default=Path("results/opensim_cases"))
    parser.add_argument(
        "--mobl-body",
        action="store_true",
        help="MoBL-ARMS's size and inertia, not exosim's subject",
    )
    args = parser.parse_args()
    pairs = []
    with tempfile.TemporaryDirectory() as scratch:
        for case in args.cases:
            mot = reclined_copy(HERE / f"{case}.mot", Path(scratch))
            out = args.out / case
            pairs.append(f"{case}={out}")
            body = ["--body", "mobl-arms"] if args.mobl_body else []
            subprocess.run(
                [
                    "exosim",
                    "trial",
                    str(mot),
                    "--support-mode",
                    "ideal",
                    "--support-profile",
                    str(HERE / "support_gauss.json"),
                    "--criterion",
                    "poly2",
                    "--no-stability",
                    "--out",
                    str(out),
                    *body,
                ],
                check=True,
                stdout=subprocess.DEVNULL,
            )
    subprocess.run([sys.executable, str(HERE / "compare_exosim.py"), *pairs], check=True)


if __name__ == "__main__":
    main()
