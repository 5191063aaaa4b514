"""The inclined calibration's bookkeeping and the map of what the mechanism reaches."""

import math
import shutil

import numpy as np
import pytest

from exosim.exo.calibrate import FITTED_AXIS, write_calibration
from exosim.exo.params import DEFAULT_PARAMS_PATH, load_parameters
from exosim.exo.reach import REACH_BOX, reach_map, reach_table, write_reach
from exosim.exo.skelex import DeviceSetting, SkelexChain


def test_inclined_calibration_round_trips_and_planar_files_stay_as_they_were(tmp_path):
    shutil.copy(DEFAULT_PARAMS_PATH, tmp_path / "params.toml")
    planar = load_parameters()
    write_calibration(planar, [], path=tmp_path / "calibrated.toml")
    assert "shoulder_axis" not in (tmp_path / "calibrated.toml").read_text()
    tilted = planar.with_values(
        shoulder_axis_inclination_rad=math.radians(12.5),
        shoulder_axis_direction_rad=math.radians(100.0),
    )
    write_calibration(tilted, [], path=tmp_path / "calibrated.toml")
    again = load_parameters(tmp_path / "params.toml")
    assert math.degrees(again.shoulder_axis_inclination_rad) == pytest.approx(12.5)
    assert math.degrees(again.shoulder_axis_direction_rad) == pytest.approx(100.0)


def test_forces_scale_with_stiffness_and_the_shape_does_not():
    # The map leans on this: E·I changes neither the frame's shape nor the ratios.
    params = load_parameters().with_values(shoulder_axis_inclination_rad=math.radians(15.0))
    setting, theta = DeviceSetting.from_mm(40, 180), math.radians(70.0)
    a = SkelexChain(params).solve(setting, theta)
    b = SkelexChain(params.with_values(EI_Nm2=2 * params.EI_Nm2)).solve(setting, theta)
    assert b.support_force_N == pytest.approx(2 * a.support_force_N, rel=1e-9)
    assert b.beam.nodes_m == pytest.approx(a.beam.nodes_m, abs=1e-12)


def test_reach_box_holds_the_axis_and_its_stated_range():
    box = {f.key: f for f in REACH_BOX}
    for axis in FITTED_AXIS:
        assert box[axis.key] is axis and axis.reason
    assert (
        box["shoulder_axis_inclination_deg"].low,
        box["shoulder_axis_inclination_deg"].high,
    ) == (
        0.0,
        25.0,
    )
    assert "EI_Nm2" not in box and "cable_length_m" not in box


def test_reach_map_of_two_samples_is_written(tmp_path):
    samples = reach_map(load_parameters(), 2, seed=1, step_deg=5.0)
    planar = reach_map(load_parameters(), 2, seed=1, step_deg=5.0, planar=True)
    assert [s.values["shoulder_axis_inclination_deg"] for s in planar] == [0.0, 0.0]
    for s in samples + planar:
        assert s.error or (np.isfinite(s.peak_angle_deg) and s.force_ratio > 0)
    rows = reach_table(samples + planar)
    assert sum(r["samples"] for r in rows) == 4
    written = write_reach(samples + planar, tmp_path)
    assert [p.name for p in written] == ["reach.csv", "reach_table.csv", "reach.png"]
    assert len((tmp_path / "reach.csv").read_text().splitlines()) == 5
