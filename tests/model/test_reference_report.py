"""The muscle-path table of `exosim model report`, recomputed a second way, and its CLI."""

import csv
import json

import matplotlib.image
import mujoco
import numpy as np
import pytest

import exosim.model.reference_report as reference_report
from exosim.app.cli import main
from exosim.model import CoupledCoordinates, load_human
from exosim.model.mobl_inertia import mobl_size_options
from exosim.model.reference import DEFAULT_REFERENCE_DIR, load_reference_paths
from exosim.model.reference_report import compare_with_reference, elevation_curves
from exosim.review.path_figures import figure_name

needs_reference = pytest.mark.skipif(
    not DEFAULT_REFERENCE_DIR.is_dir(), reason="MoBL-ARMS reference folder absent"
)
COORDINATES = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def mobl_human():
    return load_human(mobl_size_options())


@pytest.fixture(scope="module")
def comparison(mobl_human):
    return compare_with_reference(mobl_human, load_reference_paths(DEFAULT_REFERENCE_DIR))


def _rows(name):
    with open(DEFAULT_REFERENCE_DIR / name, newline="") as f:
        return list(csv.DictReader(f))


def _pose(row):
    return tuple(float(row[f"{c}_deg"]) for c in COORDINATES)


class _FiniteDifferences:
    """Tendon lengths from data.ten_length and −dL/dq by finite differences.

    The girdle follows through the couplings at each displaced pose. Central
    differences, or where a wrap switches within a step of the pose, 2nd-order one-sided
    differences on the side where the path is smooth (steps h and h/10 agree), as the
    reference's own check does.
    """

    STENCILS = (  # (offsets in steps, weights) of −dL/dq·h
        ((1, -1), (-0.5, 0.5)),
        ((0, 1, 2), (1.5, -2.0, 0.5)),
        ((0, -1, -2), (-1.5, 2.0, -0.5)),
    )

    def __init__(self, human, h_rad=1e-5, agree_m=1e-5):
        self.model, self.h_rad, self.agree_m = human.model, h_rad, agree_m
        self.data = mujoco.MjData(self.model)
        self.coupling = CoupledCoordinates.from_model(self.model)
        self.adr = {c: self.model.jnt_qposadr[self.model.joint(f"{c}_r").id] for c in COORDINATES}

    def length_m(self, muscle, pose_deg, coordinate=None, shift_rad=0.0):
        qpos = self.model.qpos0.copy()
        for c, value in zip(COORDINATES, pose_deg, strict=True):
            qpos[self.adr[c]] = np.deg2rad(value)
        if coordinate is not None:
            qpos[self.adr[coordinate]] += shift_rad
        self.data.qpos[:] = self.coupling.apply(qpos)
        mujoco.mj_fwdPosition(self.model, self.data)
        return float(self.data.ten_length[self.model.tendon(f"{muscle}_tendon").id])

    def moment_arm_m(self, muscle, pose_deg, coordinate):
        for offsets, weights in self.STENCILS:
            estimates = [
                sum(
                    w * self.length_m(muscle, pose_deg, coordinate, k * h) / h
                    for k, w in zip(offsets, weights, strict=True)
                )
                for h in (self.h_rad, self.h_rad / 10)
            ]
            if abs(estimates[0] - estimates[1]) < self.agree_m:
                return estimates[1]
        raise AssertionError(f"{muscle} is not smooth on either side of {pose_deg}")


def _not_shortest(row):
    """OpenSim's moment-arm solver and its −dL/dq differ by more than 5 mm about a
    coordinate whose difference is smooth and within 100 mm (the muscle is no PECM or LAT,
    whose moving points the solver leaves out about shoulder_elv)."""
    for c in COORDINATES:
        fd_m, solver_m = float(row[f"fd_coupled_{c}_m"]), float(row[f"ma_{c}_m"])
        moving = row["muscle"][:3] in ("PEC", "LAT") and c == "shoulder_elv"
        usable = row[f"fd_smooth_{c}"] == "1" and abs(fd_m) <= 0.1
        if usable and not moving and abs(fd_m - solver_m) > 5e-3:
            return True
    return False


def _independent_errors(human, muscle, coordinate):
    """RMS and max moment-arm error [mm] and length RMS [%], from the CSVs and ten_length."""
    fd = _FiniteDifferences(human)
    broken = {(_pose(r), r["muscle"]) for r in _rows("path_discontinuities.csv")}
    broken |= {
        (_pose(r), r["muscle"]) for r in _rows("moment_arms_fd_check.csv") if _not_shortest(r)
    }
    lengths = {
        _pose(r): float(r["mtu_length_m"])
        for r in _rows("moment_arms.csv")
        if r["muscle"] == muscle
    }
    arm_err, length_err = [], []
    for r in _rows("moment_arms_fd_check.csv"):
        pose = _pose(r)
        if r["muscle"] != muscle or (pose, muscle) in broken:
            continue
        length_err.append(fd.length_m(muscle, pose) / lengths[pose] - 1.0)
        reference_m = float(r[f"fd_coupled_{coordinate}_m"])
        # Left out: not smooth, or beyond the README's 100 mm bound for a discontinuity.
        if r[f"fd_smooth_{coordinate}"] == "1" and abs(reference_m) <= 0.1:
            arm = fd.moment_arm_m(muscle, pose, coordinate)
            arm_err.append((arm - reference_m) * 1e3)
    arm_err, length_err = np.array(arm_err), np.array(length_err)
    return (
        np.sqrt(np.mean(arm_err**2)),
        np.abs(arm_err).max(),
        np.sqrt(np.mean(length_err**2)) * 100,
    )


@needs_reference
@pytest.mark.parametrize(
    ("muscle", "coordinate"),
    [("DELT1", "shoulder_elv"), ("DELT1", "elv_angle"), ("DELT3", "shoulder_elv")],
)
def test_errors_match_finite_differences_of_tendon_length(
    mobl_human, comparison, muscle, coordinate
):
    rms_mm, max_mm, length_rms_pct = _independent_errors(mobl_human, muscle, coordinate)
    errors = comparison.muscle(muscle)
    assert errors.moment_arm_rms_mm[coordinate] == pytest.approx(rms_mm, abs=0.1)
    assert errors.moment_arm_max_mm[coordinate] == pytest.approx(max_mm, abs=0.1)
    assert errors.length_rms_pct == pytest.approx(length_rms_pct, abs=0.01)


@needs_reference
def test_left_arm_mirrors_the_right(comparison):
    assert comparison.n_poses == 330
    assert len(comparison.errors) == 22
    assert comparison.left_right_moment_arm_mm < 0.01
    assert comparison.left_right_length_mm < 0.01


@needs_reference
def test_elevation_curves_take_the_reference_grid_at_rotation_and_elbow_zero(mobl_human):
    reference = load_reference_paths(DEFAULT_REFERENCE_DIR)
    curves = elevation_curves(mobl_human, reference, "shoulder_elv")
    np.testing.assert_array_equal(curves.planes_deg, [0, 30, 60, 90, 120])
    np.testing.assert_array_equal(curves.reference_elevation_deg, np.arange(0, 151, 15))
    row = next(
        r
        for r in _rows("moment_arms_fd_check.csv")
        if r["muscle"] == "DELT2" and _pose(r) == (60.0, 45.0, 0.0, 0.0)
    )
    assert curves.reference_mm[2, 3, 1] == pytest.approx(
        float(row["fd_coupled_shoulder_elv_m"]) * 1e3
    )
    assert curves.model_mm.shape == (5, 31, 3)
    assert curves.model_elevation_deg[9] == 45.0
    fd = _FiniteDifferences(mobl_human)
    expected_mm = fd.moment_arm_m("DELT2", (60.0, 45.0, 0.0, 0.0), "shoulder_elv") * 1e3
    assert curves.model_mm[2, 9, 1] == pytest.approx(expected_mm, abs=0.01)


@needs_reference
def test_cli_prints_the_table_and_writes_figures(tmp_path, capsys):
    folder = tmp_path / "figures"
    assert main(["model", "report", "--figures", str(folder)]) == 0
    out = capsys.readouterr().out
    assert "Muscle paths against MoBL-ARMS" in out
    for muscle in ("DELT1", "BRD"):
        assert any(line.split()[:1] == [muscle] for line in out.splitlines())
    assert "left arm against the right" in out
    for coordinate in ("shoulder_elv", "elv_angle"):
        path = folder / figure_name(coordinate)
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        height, width, _ = matplotlib.image.imread(path).shape
        assert width > height > 100
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        figure_name(c) for c in ("elv_angle", "shoulder_elv")
    )


@needs_reference
def test_cli_json_holds_the_table(comparison, capsys):
    assert main(["model", "report", "--json", "--reference", str(DEFAULT_REFERENCE_DIR)]) == 0
    table = json.loads(capsys.readouterr().out)["mobl_arms_paths"]
    delt1 = table["muscles"]["DELT1"]
    expected = comparison.muscle("DELT1").moment_arm_rms_mm["shoulder_elv"]
    assert delt1["moment_arm_rms_mm"]["shoulder_elv"] == pytest.approx(expected, abs=1e-3)
    assert set(delt1["moment_arm_rms_mm"]) == {"elv_angle", "shoulder_elv", "shoulder_rot"}
    assert table["poses"] == 330
    assert table["planes_deg"] == [0.0, 120.0]


@needs_reference
def test_cli_json_holds_the_held_out_table(capsys):
    """The second table is the model at the held-out poses, as an evaluator gives it."""
    from exosim.model.reference import GridEvaluator, load_held_out_reference, path_errors

    assert main(["model", "report", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)["mobl_arms_paths_held_out"]
    held_out = load_held_out_reference()
    assert table["poses"] == len(held_out.poses_deg) == 80
    assert table["planes_deg"] == [15.0, 105.0]
    paths = GridEvaluator(
        load_human(mobl_size_options()).model, held_out.poses_deg, held_out.muscles
    )
    expected = path_errors(held_out, paths.evaluate(), "DELT1").moment_arm_rms_mm["shoulder_rot"]
    assert table["muscles"]["DELT1"]["moment_arm_rms_mm"]["shoulder_rot"] == pytest.approx(
        expected, abs=1e-3
    )


@needs_reference
def test_cli_json_holds_the_grid_away_from_mobl_arms_jumps(capsys):
    """The table after the grid's leaves out, per muscle, the grid poses next to its
    listed jumps, beside those the grid's table leaves out."""
    from exosim.model.reference import load_reference_paths
    from exosim.model.reference_jumps import away_from_jumps, load_path_jumps, next_to_jumps

    assert main(["model", "report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    reference, jumps = load_reference_paths(), load_path_jumps()
    away, near = away_from_jumps(reference, jumps), next_to_jumps(reference, jumps)
    j = reference.muscle("DELT1")
    table = report["mobl_arms_paths_away_from_jumps"]["muscles"]["DELT1"]
    assert (
        table["poses_left_out"] == int((~away.length_valid[:, j]).sum()) >= near[:, j].sum() > 100
    )
    assert table["poses_left_out"] > report["mobl_arms_paths"]["muscles"]["DELT1"]["poses_left_out"]


@needs_reference
def test_cli_json_holds_the_rotation_tables(capsys):
    """The rotation tables split the rotation file at 0°: −90 and −75° on one side, +10
    and +20° on the other, each the model there as an evaluator gives it."""
    from exosim.model.reference import GridEvaluator, load_rotation_reference, path_errors

    assert main(["model", "report", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    rotation = load_rotation_reference()
    rotations = rotation.poses_deg[:, 2]
    for key, side in (("external", rotations < 0), ("internal", rotations > 0)):
        table, grid = report[f"mobl_arms_paths_{key}_rotation"], rotation.subset(side)
        assert table["poses"] == len(grid.poses_deg) == 220
        paths = GridEvaluator(load_human(mobl_size_options()).model, grid.poses_deg, grid.muscles)
        expected = path_errors(grid, paths.evaluate(), "DELT1").moment_arm_rms_mm["elv_angle"]
        assert table["muscles"]["DELT1"]["moment_arm_rms_mm"]["elv_angle"] == pytest.approx(
            expected, abs=1e-3
        )


@needs_reference
def test_cli_compares_up_to_a_plane_of_elevation(comparison, capsys):
    """--max-plane-deg 90 compares on the grid's planes 0–90°: the errors are those of the
    evaluator on that subset."""
    from exosim.model.reference import GridEvaluator, path_errors

    args = ["model", "report", "--json", "--reference", str(DEFAULT_REFERENCE_DIR)]
    assert main([*args, "--max-plane-deg", "90"]) == 0
    table = json.loads(capsys.readouterr().out)["mobl_arms_paths"]
    reference = load_reference_paths()
    sub = reference.subset(reference.poses_deg[:, 0] <= 90)
    assert table["poses"] == len(sub.poses_deg) == 264 and table["planes_deg"] == [0.0, 90.0]
    human = load_human(mobl_size_options())
    paths = GridEvaluator(human.model, sub.poses_deg, sub.muscles).evaluate()
    expected = path_errors(sub, paths, "DELT3").moment_arm_rms_mm["shoulder_elv"]
    assert table["muscles"]["DELT3"]["moment_arm_rms_mm"]["shoulder_elv"] == pytest.approx(
        expected, abs=1e-3
    )


@needs_reference
def test_cli_refuses_a_plane_below_the_grid(capsys):
    args = ["model", "report", "--reference", str(DEFAULT_REFERENCE_DIR), "--max-plane-deg", "-5"]
    assert main(args) == 1
    assert "--max-plane-deg -5 leaves no pose of the reference grid" in capsys.readouterr().err


def test_cli_refuses_a_given_reference_folder_that_is_absent(tmp_path, capsys):
    absent = tmp_path / "absent"
    assert main(["model", "report", "--reference", str(absent)]) == 1
    err = capsys.readouterr().err
    assert err == (
        f"exosim: error: The MoBL-ARMS reference folder {absent} does not exist; give the "
        "folder that holds moment_arms.csv with --reference.\n"
    )


def test_cli_skips_the_section_when_the_default_folder_is_absent(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(reference_report, "DEFAULT_REFERENCE_DIR", tmp_path / "absent")
    assert main(["model", "report"]) == 0
    out = capsys.readouterr().out
    skipped = [line for line in out.splitlines() if "MoBL-ARMS: skipped" in line]
    assert skipped == [
        f"Muscle paths against MoBL-ARMS: skipped, no reference folder at {tmp_path / 'absent'} "
        "(give one with --reference)."
    ]
    assert "left arm against the right" not in out
    assert main(["model", "report", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["mobl_arms_paths"] is None
    for key in ("away_from_jumps", "held_out", "external_rotation", "internal_rotation"):
        assert json.loads(captured.out)[f"mobl_arms_paths_{key}"] is None
    assert "skipped" in captured.err


def test_cli_figures_need_the_reference(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(reference_report, "DEFAULT_REFERENCE_DIR", tmp_path / "absent")
    assert main(["model", "report", "--figures", str(tmp_path / "figures")]) == 1
    assert "--figures draws the model beside the MoBL-ARMS reference" in capsys.readouterr().err
    assert not (tmp_path / "figures").exists()


@needs_reference
def test_cli_leaves_out_the_held_out_table_below_its_planes(capsys):
    """--max-plane-deg 0 keeps the grid's plane 0 and no held-out pose (their planes start
    at 15 deg): the main table alone, and no error."""
    assert main(["model", "report", "--json", "--max-plane-deg", "0"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["mobl_arms_paths"]["planes_deg"] == [0.0, 0.0]
    assert report["mobl_arms_paths_held_out"] is None
