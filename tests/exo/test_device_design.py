"""The device design: known parameters come back, what cannot be reached is named, the
starts resume and do not depend on the workers."""

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from exosim.errors import SettingError
from exosim.exo import design_starts
from exosim.exo.calibrate import FITTED
from exosim.exo.design_limits import design_limits
from exosim.exo.design_starts import design_device, start_key
from exosim.exo.design_target import DesignTarget, target_grid_deg
from exosim.exo.device_design import (
    DESIGN_KEYS,
    DesignObjective,
    design_bounds,
    design_problem,
    device_from_values,
    device_torque_Nm,
    device_values,
)
from exosim.exo.params import DEFAULT_PARAMS_PATH, load_parameters
from exosim.exo.profile import support_profile
from exosim.exo.skelex import DeviceSetting

GRID_DEG = target_grid_deg(4.0)  # coarse, for speed
CALIBRATED = load_parameters()
TRUE = CALIBRATED.with_values(
    EI_Nm2=CALIBRATED.EI_Nm2 * 1.12, cable_length_m=CALIBRATED.cable_length_m * 0.985
)
"""The known device: E·I 12 % up and the cable 1.5 % shorter, inside the box."""


def torque_of(params, bc_mm, ba_mm, angles=GRID_DEG):
    return support_profile(DeviceSetting.from_mm(bc_mm, ba_mm), angles, params=params)


def target_of(torque_Nm, source="test"):
    return DesignTarget(GRID_DEG, np.asarray(torque_Nm, dtype=float), source)


def fit(problem, tmp_path, *, starts=0, workers=1, seed=0, store="starts", progress=None):
    return design_device(
        problem,
        starts=starts,
        seed=seed,
        workers=workers,
        store_dir=tmp_path / store,
        progress=progress,
    )


def test_the_box_is_the_calibration_box_and_the_published_ranges():
    box = design_bounds(CALIBRATED)
    assert tuple(box) == DESIGN_KEYS
    for f in FITTED:
        if f.key in box:
            assert (box[f.key].low, box[f.key].high) == (f.low, f.high) and f.reason in (
                box[f.key].source
            )
    published = tomllib.loads(DEFAULT_PARAMS_PATH.read_text())["range"]
    assert [box["bc_mm"].low, box["bc_mm"].high] == published["bc_mm"]
    assert [box["ba_mm"].low, box["ba_mm"].high] == published["ba_mm"]


def test_values_round_trip_through_the_device():
    values = device_values(TRUE, 40.0, 180.0)
    params, setting = device_from_values(CALIBRATED, values)
    assert setting == DeviceSetting.from_mm(40.0, 180.0)
    assert params.base_tilt_rad == pytest.approx(TRUE.base_tilt_rad, rel=1e-15)  # via degrees
    assert params.with_values(base_tilt_rad=TRUE.base_tilt_rad) == TRUE


def test_perturbed_EI_and_cable_length_come_back(tmp_path):
    target = target_of(torque_of(TRUE, 40, 180).support_torque_Nm)
    problem = design_problem(
        target, CALIBRATED, bc_mm=40, ba_mm=180, free=("EI_Nm2", "cable_length_m")
    )
    result = fit(problem, tmp_path, starts=1)
    assert result.best.values["EI_Nm2"] == pytest.approx(TRUE.EI_Nm2, rel=1e-4)
    assert result.best.values["cable_length_m"] == pytest.approx(TRUE.cable_length_m, rel=1e-5)
    assert result.best.rms_Nm < 1e-6
    limits = design_limits(problem, result.best_values())
    assert not limits.unreached
    assert all(d.determined for d in limits.determinations)


def test_with_B_c_and_B_a_free_B_a_is_what_the_profile_does_not_determine(tmp_path):
    target = target_of(torque_of(TRUE, 40, 180).support_torque_Nm)
    free = ("EI_Nm2", "cable_length_m", "bc_mm", "ba_mm")
    problem = design_problem(target, CALIBRATED, bc_mm=33, ba_mm=170, free=free)
    result = fit(problem, tmp_path)
    values = result.best_values()
    assert result.best.rms_Nm < 1e-3
    assert values["EI_Nm2"] == pytest.approx(TRUE.EI_Nm2, rel=0.02)
    assert values["cable_length_m"] == pytest.approx(TRUE.cable_length_m, rel=0.02)
    limits = design_limits(problem, values)
    by_key = {d.key: d for d in limits.determinations}
    # B_a only sets the support arm's share of the force on the frame top: T hardly feels it
    assert not by_key["ba_mm"].determined and by_key["ba_mm"].uncertainty > 5.0
    assert by_key["cable_length_m"].determined
    # B_a leads the weakest combination (a tenth of its range), and the model, not the
    # linearisation, changes T by what the report says
    assert max(limits.weakest, key=lambda k: abs(limits.weakest[k])) == "ba_mm"
    assert abs(limits.weakest["ba_mm"]) == pytest.approx(4.0)
    moved = {k: values[k] + limits.weakest.get(k, 0.0) for k in values}
    change = device_torque_Nm(problem, moved) - device_torque_Nm(problem, values)
    assert math.sqrt(np.mean(change**2)) == pytest.approx(limits.weakest_rms_Nm, rel=0.2)
    assert limits.weakest_rms_Nm < 0.01


def test_a_torque_wanted_where_the_cable_is_slack_is_unreached(tmp_path):
    # the calibrated cable at B_c 50 / B_a 160 goes slack above about 192°
    base = torque_of(CALIBRATED, 50, 160)
    assert base.states[-1].cable_slack
    wanted = base.support_torque_Nm + 3.0 * np.exp(-(((GRID_DEG - 200.0) / 8.0) ** 2))
    problem = design_problem(target_of(wanted), CALIBRATED, bc_mm=50, ba_mm=160, free=("EI_Nm2",))
    result = fit(problem, tmp_path)
    limits = design_limits(problem, result.best_values())
    last = limits.unreached[-1]
    assert last.to_deg == 200.0 and last.worst_miss_Nm < -1.0
    assert any("the cable is slack from" in cause for cause in last.causes)


def test_a_negative_target_is_unreached_and_E_I_held_at_its_least(tmp_path):
    problem = design_problem(
        target_of(np.full(GRID_DEG.size, -2.0)),
        CALIBRATED,
        bc_mm=35,
        ba_mm=160,
        free=("EI_Nm2",),
    )
    result = fit(problem, tmp_path)
    assert result.best.values["EI_Nm2"] == pytest.approx(3.0)  # the box's softest frame
    limits = design_limits(problem, result.best_values())
    causes = [c for u in limits.unreached for c in u.causes]
    assert any(c.startswith("the target is negative") for c in causes)
    assert any(c.startswith("EI_Nm2 is held at its lower bound") for c in causes)
    assert limits.determinations[0].at_bound == "low"


def test_a_torque_above_the_stiffest_frame_names_the_E_I_it_would_need(tmp_path):
    wanted = 4 * torque_of(CALIBRATED, 50, 160).support_torque_Nm  # E·I 73 N·m², box ends at 60
    problem = design_problem(target_of(wanted), CALIBRATED, bc_mm=50, ba_mm=160, free=("EI_Nm2",))
    limits = design_limits(problem, fit(problem, tmp_path).best_values())
    needed = [c for u in limits.unreached for c in u.causes if "would need E·I ≈" in c]
    assert needed and all("upper bound 60" in c for c in needed)
    assert float(needed[0].split("≈ ")[1].split(" ")[0]) > 60.0


def test_a_chain_that_cannot_close_is_a_penalty_not_an_error():
    bowed = CALIBRATED.with_values(initial_curvature_per_m=2.0)
    target = target_of(torque_of(CALIBRATED, 50, 160).support_torque_Nm)
    problem = design_problem(target, bowed, bc_mm=50, ba_mm=160, free=("cable_length_m",))
    objective = DesignObjective(problem)
    u_shortest = np.array([0.0])  # with a 200 mm cable the chain cannot close at 20°
    assert objective.torque(u_shortest) is None
    assert objective.torque(np.array([0.5])) is not None
    residual = objective.residual(u_shortest)
    # constant, and a hundred times the cost of a device giving no support at all
    assert np.all(residual == residual[0])
    assert np.sum(residual**2) > 100 * np.mean(target.torque_Nm**2)


def _same(a, b):
    """Two runs' starts alike but for their wall times."""
    assert [dataclasses.replace(s, seconds=0.0) for s in a.starts] == [
        dataclasses.replace(s, seconds=0.0) for s in b.starts
    ]
    assert a.best == b.best or a.best.index == b.best.index


def test_a_rerun_reuses_every_start_and_two_workers_give_what_one_does(tmp_path, monkeypatch):
    target = target_of(torque_of(TRUE, 40, 180).support_torque_Nm)
    problem = design_problem(
        target, CALIBRATED, bc_mm=40, ba_mm=180, free=("EI_Nm2", "cable_length_m"), max_steps=8
    )
    reports = []
    one = fit(problem, tmp_path, starts=2, store="one", progress=lambda *r: reports.append(r))
    two = fit(problem, tmp_path, starts=2, workers=2, store="two")
    _same(one, two)
    assert one.reused == 0 and len(list((tmp_path / "one").glob("start-*.json"))) == 3
    assert reports == [(1, 3)] * 3  # each start counted once, of the three to fit
    reports.clear()

    def no_fit(*args):
        raise AssertionError("a stored start was fitted again")

    monkeypatch.setattr(design_starts, "fit_start", no_fit)
    again = fit(
        problem, tmp_path, starts=2, workers=2, store="one", progress=lambda *r: reports.append(r)
    )
    assert again.reused == 3 and again.evaluations_run == 0 and reports == []
    _same(one, again)


def test_a_start_is_keyed_by_what_it_depends_on():
    target = target_of(torque_of(CALIBRATED, 35, 160).support_torque_Nm)
    problem = design_problem(target, CALIBRATED, bc_mm=35, ba_mm=160)
    assert start_key(problem, 0, 0) == start_key(problem, 7, 0)  # start 0 takes no seed
    assert start_key(problem, 0, 1) != start_key(problem, 7, 1)
    narrowed = design_problem(
        target, CALIBRATED, bc_mm=35, ba_mm=160, narrowed={"EI_Nm2": (10.0, 30.0)}
    )
    other = dataclasses.replace(problem, target=target_of(target.torque_Nm * 1.01))
    assert len({start_key(p, 0, 0) for p in (problem, narrowed, other)}) == 3


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"free": ("EI_Nm2", "stiffness")}, "unknown: stiffness"),
        ({"free": ()}, "must name distinct parameters"),
        ({"narrowed": {"EI_Nm2": (1.0, 30.0)}}, "not a range inside the manufacturable 3–60"),
        ({"narrowed": {"EI_Nm2": (30.0, 20.0)}}, "give low < high"),
        ({"free": ("EI_Nm2",), "narrowed": {"bc_mm": (25, 30)}}, "not a free parameter"),
        ({"bc_mm": 60.0}, "B_c (--bc-mm) = 60 mm is outside the device's range"),
    ],
)
def test_a_bad_problem_is_refused(options, message):
    target = target_of(np.zeros(GRID_DEG.size))
    with pytest.raises(SettingError) as caught:
        design_problem(target, CALIBRATED, **{"bc_mm": 35, "ba_mm": 160, **options})
    assert message in str(caught.value)
