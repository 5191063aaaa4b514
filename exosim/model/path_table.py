"""The fitted path table: each path's errors against the reference and its jumps, in the
header of ``models/human/muscle_paths.toml``, and writing the table."""

from dataclasses import dataclass
from pathlib import Path

from exosim.files import atomic_path
from exosim.model.muscle_paths import DEFAULT_PATHS_PATH, MusclePath, muscle_paths_toml
from exosim.model.path_continuity import PathJumps, path_jumps
from exosim.model.path_fit import fitting_model, path_errors_of
from exosim.model.reference import GridEvaluator, PathErrors, ReferencePaths


@dataclass(frozen=True)
class PathReport:
    """A path's errors on the reference grid and on the elbow grid (None if it has not the
    muscle), and its largest jumps."""

    main: PathErrors
    elbow: PathErrors | None
    jumps: PathJumps


def path_reports(
    paths: dict[str, MusclePath], reference: ReferencePaths, extra: ReferencePaths | None
) -> dict[str, PathReport]:
    """Muscle -> the report of its path in `paths`."""
    model = fitting_model(list(paths.values()))
    grids = [(reference, GridEvaluator(model, reference.poses_deg, ()))]
    if extra is not None:
        grids.append((extra, GridEvaluator(model, extra.poses_deg, ())))
    out = {}
    for muscle in paths:
        tendon = model.tendon(f"{muscle}_tendon").id
        main, *more = (
            path_errors_of(evaluator, grid, tendon, muscle)
            if muscle in grid.muscles and grid.valid[:, grid.muscle(muscle)].any()
            else None
            for grid, evaluator in grids
        )
        out[muscle] = PathReport(main, more[0] if more else None, path_jumps(model, tendon, muscle))
    return out


def _error_text(e: PathErrors) -> str:
    arms = ", ".join(
        f"{c} {e.moment_arm_rms_mm[c]:.1f} ({e.moment_arm_max_mm[c]:.1f})"
        for c in e.moment_arm_rms_mm
    )
    return f"{arms}; length {e.length_rms_pct:.1f} ({e.length_max_pct:.1f}) %"


def path_table_header(reports: dict[str, PathReport]) -> str:
    """The comment header of ``muscle_paths.toml``: source, method, command and each path."""
    lines = [
        "Muscle paths fitted to MoBL-ARMS (Saul et al. 2015; Holzbaur et al. 2005) as OpenSim 4.6",
        "computes it: musculotendon lengths and -dL/dq moment arms on 330 arm poses",
        "(shared/reference/mobl-arms, read by exosim.model.reference) and, for the muscles",
        "crossing the elbow, on 42 more poses at elbow flexion 0-130 deg",
        "(validation/opensim/elbow_moment_arms.csv). Starts: MoBL-ARMS's own paths from its",
        "model file (exosim.model.osim_paths) and MyoArm's (myo-sim); method and weights:",
        "exosim.model.path_fit. Right arm, body frames of MyoArm (those of MoBL-ARMS) [m]; the",
        "left arm mirrors it. The MoBL-ARMS model is under its own licence (BSD 3-clause,",
        "non-commercial use; see the reference folder).",
        "",
        "Regenerate: exosim model fit-paths --write --jobs 2 (or --muscles M,... --write to",
        "refit some and keep the others).",
        "",
        "Errors of each path: moment arms RMS (max) in mm about each coordinate crossed and",
        "length RMS (max) in %, on the reference grid, then on the elbow grid; the largest",
        "length jump and moment-arm step over 1-deg sweeps of the grid's box [mm]",
        "(exosim.model.path_continuity):",
    ]
    for muscle, r in reports.items():
        lines.append(f"  {muscle}: {_error_text(r.main)}")
        if r.elbow is not None:
            lines.append(f"    elbow grid: {_error_text(r.elbow)}")
        lines.append(
            f"    jump {r.jumps.length_m * 1e3:.2f} mm, step {r.jumps.moment_arm_m * 1e3:.1f} mm"
            + ("" if r.jumps.continuous else f" at {list(r.jumps.where_deg)} deg: NOT CONTINUOUS")
        )
    return "\n".join(lines)


def write_path_table(
    paths: dict[str, MusclePath], reports: dict[str, PathReport], out: Path = DEFAULT_PATHS_PATH
) -> None:
    """Write `paths` with their `reports` in the header to `out` (atomically)."""
    text = muscle_paths_toml(paths, path_table_header(reports))
    with atomic_path(out) as temporary:
        temporary.write_text(text)
