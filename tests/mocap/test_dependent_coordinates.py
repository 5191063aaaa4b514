"""A MoBL-ARMS motion file's dependent coordinates, checked against the couplings."""

import numpy as np
import pytest

from exosim.app.trial_job import _with_model_names
from exosim.mocap.dependent_coordinates import (
    check_dependent_coordinates,
    mobl_wrist_coupling_rad,
)
from exosim.mocap.opensim_files import read_mot

# MoBL_ARMS_module6_7_CMC.osim's CoordinateCouplerConstraints: dependent -> (driver, the
# end knot's driver value, its dependent value) of each two-knot spline through zero [rad].
MOBL_LINEAR = {
    "sternoclavicular_r2": ("shoulder_elv", 2.61799, -0.633555),
    "sternoclavicular_r3": ("shoulder_elv", 3.14159, 0.322013),
    "unrotscap_r2": ("shoulder_elv", 2.61799, 0.633555),
    "unrotscap_r3": ("shoulder_elv", 3.14159, -0.322013),
    "acromioclavicular_r1": ("shoulder_elv", 2.61799, 0.466003),
    "acromioclavicular_r2": ("shoulder_elv", 2.61799, -0.128282),
    "acromioclavicular_r3": ("shoulder_elv", 2.61799, 1.03673),
    "unrothum_r1": ("shoulder_elv", 2.61799, -0.466003),
    "unrothum_r2": ("shoulder_elv", 2.61799, 0.128282),
    "unrothum_r3": ("shoulder_elv", 2.61799, -1.03673),
    "shoulder1_r2": ("elv_angle", 3.14159, -3.14159),
    "wrist_hand_r3": ("flexion", 1.22173, 0.610865),
}
# wrist_hand_r1 follows deviation through the knots (-10°, -15°), (0, 0), (25°, 25°).
WRIST_R1_KNOTS_RAD = ((-0.174533, -0.261799), (0.0, 0.0), (0.436332, 0.436332))
INDEPENDENT = ("elv_angle", "shoulder_elv", "shoulder_rot", "elbow_flexion", "pro_sup")


def _wrist_r1_lagrange_rad(x: np.ndarray) -> np.ndarray:
    """The parabola through WRIST_R1_KNOTS_RAD, in Lagrange's form."""
    (x0, y0), (x1, y1), (x2, y2) = WRIST_R1_KNOTS_RAD
    return (
        y0 * (x - x1) * (x - x2) / ((x0 - x1) * (x0 - x2))
        + y1 * (x - x0) * (x - x2) / ((x1 - x0) * (x1 - x2))
        + y2 * (x - x0) * (x - x1) / ((x2 - x0) * (x2 - x1))
    )


def mobl_motion_deg(n_frames: int = 30, rate_hz: float = 100.0) -> dict[str, np.ndarray]:
    """Coordinate -> (n_frames,) values [deg] of a MoBL-ARMS motion, couplings satisfied.

    The arm rises in the 60° plane from 40° to 90° with the elbow at 45°, the wrist
    deviating from -5° to 20° and flexing from 30° to -10°; time is the key ``time``.
    """
    t = np.arange(n_frames) / rate_hz
    s = t / t[-1]
    independent = {
        "elv_angle": np.full(n_frames, 60.0),
        "shoulder_elv": 40.0 + 50.0 * s,
        "shoulder_rot": np.full(n_frames, -10.0),
        "elbow_flexion": np.full(n_frames, 45.0),
        "pro_sup": np.full(n_frames, 10.0),
        "deviation": -5.0 + 25.0 * s,
        "flexion": 30.0 - 40.0 * s,
    }
    out = {"time": t, **independent}
    for dependent, (driver, x_end, y_end) in MOBL_LINEAR.items():
        out[dependent] = independent[driver] * y_end / x_end
    out["wrist_hand_r1"] = np.degrees(_wrist_r1_lagrange_rad(np.radians(independent["deviation"])))
    return out


def write_opensim_mot(path, columns: dict[str, np.ndarray]) -> None:
    """A .mot laid out as OpenSim's inverse kinematics writes it (degrees)."""
    names = list(columns)
    n_rows = columns["time"].size
    lines = [
        "Coordinates",
        "version=1",
        f"nRows={n_rows}",
        f"nColumns={len(names)}",
        "inDegrees=yes",
        "",
        "Units are S.I. units (second, meters, Newtons, ...)",
        "If the header above contains a line with 'inDegrees', this indicates whether "
        "rotational values are in degrees (yes) or radians (no).",
        "",
        "endheader",
        "\t".join(names),
    ]
    for i in range(n_rows):
        lines.append("\t".join(f"{columns[n][i]:16.8f}" for n in names))
    path.write_text("\n".join(lines) + "\n")


def _checked(human, tmp_path, columns, **kwargs):
    path = tmp_path / "mobl.mot"
    write_opensim_mot(path, columns)
    return check_dependent_coordinates(human, _with_model_names(read_mot(path), human), **kwargs)


def test_wrist_coupling_is_the_parabola_through_mobl_knots():
    x = np.radians(np.linspace(-10.0, 25.0, 15))
    np.testing.assert_allclose(
        mobl_wrist_coupling_rad("wrist_hand_r1", x), _wrist_r1_lagrange_rad(x), atol=1e-12
    )
    for knot_x, knot_y in WRIST_R1_KNOTS_RAD:
        assert mobl_wrist_coupling_rad("wrist_hand_r1", knot_x) == pytest.approx(knot_y, abs=1e-12)
    assert mobl_wrist_coupling_rad("wrist_hand_r3", np.radians(30.0)) == pytest.approx(
        np.radians(15.0), abs=1e-9
    )


def test_model_lacks_the_wrist_hand_joints(human):
    joints = {human.model.joint(j).name for j in range(human.model.njnt)}
    assert not any(j.startswith("wrist_hand") for j in joints)


def test_a_consistent_mobl_file_passes_without_the_wrist_columns(human, tmp_path):
    angles, mismatches = _checked(human, tmp_path, mobl_motion_deg())
    assert mismatches == ()
    assert "wrist_hand_r1" not in angles.names and "wrist_hand_r3" not in angles.names
    assert {"sternoclavicular_r2_r", "shoulder1_r2_r", "deviation_r"} <= set(angles.names)


@pytest.mark.parametrize(
    ("coordinate", "name", "driver"),
    [
        ("wrist_hand_r1", "wrist_hand_r1", "deviation_r"),
        ("wrist_hand_r3", "wrist_hand_r3", "flexion_r"),
        ("acromioclavicular_r3", "acromioclavicular_r3_r", "shoulder_elv_r"),
        ("shoulder1_r2", "shoulder1_r2_r", "elv_angle_r"),
    ],
)
def test_a_coordinate_two_degrees_off_its_coupling_is_reported(
    human, tmp_path, coordinate, name, driver
):
    columns = mobl_motion_deg()
    columns[coordinate] = columns[coordinate] + np.where(np.arange(30) == 12, 2.0, 0.0)
    _, mismatches = _checked(human, tmp_path, columns)
    assert len(mismatches) == 1
    found = mismatches[0]
    assert (found.coordinate, found.driver) == (name, driver)
    # MyoArm's slopes are MoBL-ARMS's to three digits (0.396 for 1.03673 / 2.61799)
    assert found.max_error_deg == pytest.approx(2.0, abs=1e-3)
    assert found.sentence() == (
        f"{name} in the file is up to 2.0° (at 0.12 s) from the value its coupling to "
        f"{driver} gives; the model follows the coupling, so check that the motion was made "
        "with MoBL-ARMS's couplings."
    )


def test_half_a_degree_off_is_within_the_tolerance(human, tmp_path):
    columns = mobl_motion_deg()
    columns["wrist_hand_r1"] = columns["wrist_hand_r1"] + 0.5
    columns["unrothum_r2"] = columns["unrothum_r2"] - 0.5
    assert _checked(human, tmp_path, columns)[1] == ()
    assert len(_checked(human, tmp_path, columns, tolerance_deg=0.4)[1]) == 2


def test_a_missing_driver_counts_at_its_default(human, tmp_path):
    columns = {k: v for k, v in mobl_motion_deg().items() if k != "deviation"}
    _, mismatches = _checked(human, tmp_path, columns)
    assert [m.coordinate for m in mismatches] == ["wrist_hand_r1"]  # deviation held at 0
