"""The fitted muscle paths: the table, what applying it changes, continuity, and OpenSim."""

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from exosim.errors import ModelError
from exosim.model.coupling import CoupledCoordinates
from exosim.model.muscle_paths import (
    MovingSite,
    MusclePath,
    PathSite,
    PathWrap,
    add_path_tendon,
    apply_muscle_paths,
    element_names,
    load_muscle_paths,
    muscle_paths_toml,
)
from exosim.model.myoarm import load_base_spec, quiet_mujoco
from exosim.model.osim_paths import OSIM_FILE, read_osim_paths, wrap_variants
from exosim.model.path_continuity import path_jumps
from exosim.model.path_fit import base_model, fitting_model
from exosim.model.reference import GridEvaluator, load_reference_paths, path_errors
from tests.model.mobl_reference import REFERENCE_DIR, needs_reference


def test_the_table_reads_back_what_was_written(tmp_path):
    path = MusclePath(
        "DELT1",
        (
            PathSite("humerus_r", (0.01, -0.12, 0.006)),
            PathWrap(
                "sphere", "humerus_r", (0.0, 0.0, 0.006), (1, 0, 0, 0), 0.03, 0.0, (0, 0, 0.1)
            ),
            PathWrap("cylinder", "scapula_r", (0.0, -0.1, 0.0), (0.7, 0.7, 0, 0), 0.01, 0.05, None),
            PathSite("clavicle_r", (-0.014, 0.011, 0.08)),
        ),
    )
    file = tmp_path / "paths.toml"
    file.write_text(muscle_paths_toml({"DELT1": path}, "a header\nof two lines"))
    back = load_muscle_paths(file)["DELT1"]
    assert [type(e) for e in back.elements] == [type(e) for e in path.elements]
    for a, b in zip(back.elements, path.elements, strict=True):
        np.testing.assert_allclose(a.pos_m, b.pos_m, atol=1e-9)
    assert back.elements[2].side_m is None and back.elements[1].radius_m == 0.03


# A moving site on the scapula along a bent curve (rank 2: two slide joints).
CURVE = MovingSite(
    "scapula_r",
    "shoulder_elv",
    ((-0.08, -0.10, -0.02), (-0.004, 0.010, -0.004), (0.0, 0.003, 0.001), (0, 0, 0), (0, 0, 0)),
)
CURVE_PATH = MusclePath(
    "CURVE",
    (PathSite("humerus_r", (0.0, -0.03, 0.0)), CURVE, PathSite("chest_r", (-0.1, -0.17, 0.03))),
)


def _carrier_position(model, side: str, elevation_rad: float) -> np.ndarray:
    """Where the moving site of `CURVE_PATH` is in its carrier's frame at an elevation."""
    from exosim.model.myoarm import side_name

    data = mujoco.MjData(model)
    qpos = model.qpos0.copy()
    qpos[model.jnt_qposadr[model.joint(side_name("shoulder_elv_r", side)).id]] = elevation_rad
    data.qpos[:] = CoupledCoordinates.from_model(model).apply(qpos)
    mujoco.mj_kinematics(model, data)
    site = model.site(element_names("CURVE", 1, side)[0]).id
    body = model.body(side_name("scapula_r", side)).id
    return data.xmat[body].reshape(3, 3).T @ (data.site_xpos[site] - data.xpos[body])


def test_a_moving_site_follows_its_polynomial_on_both_arms():
    spec = load_base_spec()
    for side in ("r", "l"):
        add_path_tendon(spec, CURVE_PATH, side)
    with quiet_mujoco():
        model = spec.compile()
    mirror = np.array([1.0, 1.0, -1.0])
    for q in (0.0, 0.7, 1.9, 2.6):
        hand = np.polynomial.polynomial.polyval(q, np.array(CURVE.coefficients_m))
        np.testing.assert_allclose(_carrier_position(model, "r", q), hand, atol=1e-12)
        np.testing.assert_allclose(_carrier_position(model, "l", q), mirror * hand, atol=1e-12)
    slides = [
        model.joint(j).name for j in range(model.njnt) if "CURVE_path1" in model.joint(j).name
    ]
    assert len(slides) == 4  # two per arm: the curve spans a plane


def test_a_scaled_moving_site_moves_in_proportion():
    from exosim.model.scaling import Subject, scale_spec, segment_factors

    spec = load_base_spec()
    add_path_tendon(spec, CURVE_PATH, "r")
    with quiet_mujoco():
        unscaled = spec.compile()
        subject = Subject(segment_scales=(("shoulder_r", 1.2),))
        scale_spec(spec, unscaled, subject)
        scaled = spec.compile()
    k = segment_factors(unscaled, subject)["shoulder_r"]
    for q in (0.3, 2.0):
        np.testing.assert_allclose(
            _carrier_position(scaled, "r", q), k * _carrier_position(unscaled, "r", q), atol=1e-12
        )


def test_a_moving_site_reads_back_what_was_written(tmp_path):
    file = tmp_path / "paths.toml"
    file.write_text(muscle_paths_toml({"CURVE": CURVE_PATH}, "header"))
    back = load_muscle_paths(file)["CURVE"].elements[1]
    assert back == CURVE


def test_a_path_that_does_not_end_at_a_site_is_refused(tmp_path):
    file = tmp_path / "paths.toml"
    file.write_text(
        '[muscles.DELT1]\npath = [ { wrap = "sphere", body = "humerus_r", pos = [0, 0, 0], '
        "radius = 0.03 } ]\n"
    )
    with pytest.raises(ModelError, match="DELT1's path must start and end at a site"):
        load_muscle_paths(file)


def test_the_fitted_paths_add_no_mass():
    """Wrap geoms of the paths carry no mass: every body's inertia is MyoArm's, and the
    moving sites' bodies add less than a gram in all."""
    base = base_model()
    spec = load_base_spec()
    apply_muscle_paths(spec, load_muscle_paths())
    with quiet_mujoco():
        fitted = spec.compile()
    names = [base.body(b).name for b in range(base.nbody)]
    ids = [fitted.body(n).id for n in names]
    np.testing.assert_array_equal(fitted.body_mass[ids], base.body_mass)
    np.testing.assert_array_equal(fitted.body_inertia[ids], base.body_inertia)
    np.testing.assert_array_equal(fitted.body_ipos[ids], base.body_ipos)
    assert fitted.body_mass.sum() - base.body_mass.sum() < 1e-3


# Paths that still jump, where (README, Known limitations).
JUMPING = {
    # OpenSim's own BIClong swings 18.9 mm/° there (README, "The human model")
    "BIClong": "18.2 mm moment-arm step about the plane, plane 63–64°, elevation 150°",
}


@pytest.mark.parametrize(
    "muscle",
    [
        pytest.param(m, marks=pytest.mark.xfail(strict=True, reason=JUMPING[m]))
        if m in JUMPING
        else m
        for m in sorted(load_muscle_paths())
    ],
)
def test_every_fitted_path_is_continuous(muscle):
    """No jump in length or moment arm over 1° sweeps of the reference grid's box."""
    model = fitting_model([load_muscle_paths()[muscle]])
    jumps = path_jumps(model, model.tendon(f"{muscle}_tendon").id, muscle)
    assert jumps.continuous, jumps


@needs_reference
def test_the_shoulder_rhythm_is_mobl_arms_coupler_constraints():
    """MyoArm's joint couplings are the slopes of MoBL-ARMS's two-point coupler splines."""
    root = ET.parse(REFERENCE_DIR / OSIM_FILE).getroot()
    coupling = CoupledCoordinates.from_model(base_model())
    slopes = dict(
        zip(
            coupling.dependent_joints,
            zip(coupling.driver_joints, coupling.coefficients, strict=True),
            strict=True,
        )
    )
    checked = 0
    for constraint in root.iter("CoordinateCouplerConstraint"):
        dependent = constraint.findtext("dependent_coordinate_name").strip()
        if dependent.startswith("wrist_hand"):
            continue  # MyoArm has no such joints (exosim.mocap.dependent_coordinates)
        function = constraint.find("coupled_coordinates_function")[0]
        x = np.array(function.findtext("x").split(), dtype=float)
        y = np.array(function.findtext("y").split(), dtype=float)
        assert len(x) == 2
        driver, coefficients = slopes[f"{dependent}_r"]
        independent = constraint.findtext("independent_coordinate_names").strip()
        assert driver == f"{independent}_r"
        assert coefficients[1] == pytest.approx((y[1] - y[0]) / (x[1] - x[0]), abs=5e-4)
        assert coefficients[0] == pytest.approx(y[0] - coefficients[1] * x[0], abs=5e-4)
        np.testing.assert_array_equal(coefficients[2:], 0.0)
        checked += 1
    assert checked == 11


@needs_reference
def test_a_path_mujoco_can_hold_exactly_reproduces_opensim():
    """SUPSP in MoBL-ARMS is three points and one sphere (an ellipsoid of equal axes):
    taken from the model file unfitted, MuJoCo's lengths and −dL/dq moment arms are
    OpenSim's on the whole grid. This checks the kinematic chain, the couplings, the
    body frames and the evaluator against OpenSim."""
    reference = load_reference_paths()
    base = base_model()
    osim = read_osim_paths(REFERENCE_DIR, ("SUPSP",))["SUPSP"]
    grid = GridEvaluator(base, reference.poses_deg, ())
    (start,) = wrap_variants(base, grid.qpos[::3], osim)
    model = fitting_model([start])
    paths = GridEvaluator(model, reference.poses_deg, ("SUPSP",)).evaluate()
    errors = path_errors(reference, paths, "SUPSP", column=0)
    assert max(errors.moment_arm_max_mm.values()) < 0.2
    assert errors.length_max_pct < 0.01


@needs_reference
def test_moving_sites_follow_mobl_arms_moving_points():
    """Every MoBL-ARMS point that moves with elevation becomes a moving site on its own
    body that follows the model file's location functions over 0–180° (straight lines
    exactly; DELT2's kinked one within 0.55 mm)."""
    from exosim.model.osim_paths import _as_site, _moving_coordinate, _point_location

    root = ET.parse(REFERENCE_DIR / OSIM_FILE).getroot()
    points = [p for p in root.iter("MovingPathPoint") if _moving_coordinate(p) == "shoulder_elv"]
    assert len(points) == 13
    for point in points:
        site = _as_site(point)
        assert isinstance(site, MovingSite)
        q = np.linspace(0.0, np.pi, 361)
        off = max(np.linalg.norm(site.position_m(v) - _point_location(point, v)) for v in q)
        assert off < (0.55e-3 if point.get("name") == "DELT2-P2" else 0.05e-3), point.get("name")


# Geometry targets for every muscle crossing the shoulder, about each coordinate it
# crosses, on the reference grid: moment-arm RMS and largest error [mm], DELT1–3 about
# elevation RMS [mm], musculotendon length RMS [%]; elbow flexors about the elbow on the
# denser elbow grid, RMS [mm].
TARGET_RMS_MM, TARGET_MAX_MM, DELTOID_ELEVATION_RMS_MM, TARGET_LENGTH_PCT = 5.0, 15.0, 3.0, 3.0
ELBOW_FLEXOR_RMS_MM = 3.0
ELBOW_FLEXORS = ("BIClong", "BICshort", "BRA", "BRD")


@pytest.fixture(scope="module")
def exported_model(tmp_path_factory):
    """The exported MJCF at MoBL-ARMS's size, read back."""
    from exosim.model.export import export_human
    from exosim.model.mobl_inertia import mobl_size_options

    xml = tmp_path_factory.mktemp("export") / "human.xml"
    export_human(xml, mobl_size_options())
    return mujoco.MjModel.from_xml_path(str(xml))


def _grid_errors(model, grid) -> dict:
    """Each muscle's errors on `grid` (those with a valid row), from `model`'s paths."""
    paths = GridEvaluator(model, grid.poses_deg, grid.muscles).evaluate()
    valid = [m for m in grid.muscles if grid.valid[:, grid.muscle(m)].any()]
    return {m: path_errors(grid, paths, m) for m in valid}


@pytest.fixture(scope="module")
def exported_errors(exported_model):
    """The paths' errors recomputed from the exported MJCF: the grid's, the elbow grid's."""
    from exosim.model.reference import load_elbow_reference

    grids = (load_reference_paths(), load_elbow_reference())
    return tuple(_grid_errors(exported_model, grid) for grid in grids)


@needs_reference
def test_the_exported_model_carries_the_fitted_paths(exported_errors):
    """The exported MJCF at MoBL-ARMS's size (built, scaled by 1, written and read back)
    has the errors that the path table's own bare model has."""
    from exosim.model.path_table import path_reports
    from exosim.model.reference import load_elbow_reference

    reports = path_reports(load_muscle_paths(), load_reference_paths(), load_elbow_reference())
    main, elbow = exported_errors
    for muscle, report in reports.items():
        for mine, theirs in ((main[muscle], report.main), (elbow.get(muscle), report.elbow)):
            if theirs is None:
                continue
            for c, rms in theirs.moment_arm_rms_mm.items():
                assert mine.moment_arm_rms_mm[c] == pytest.approx(rms, abs=0.01), (muscle, c)
                assert mine.moment_arm_max_mm[c] == pytest.approx(
                    theirs.moment_arm_max_mm[c], abs=0.01
                ), (muscle, c)
            assert mine.length_rms_pct == pytest.approx(theirs.length_rms_pct, abs=0.001)


def _misses(errors, elbow_errors, muscle) -> list[str]:
    """What `muscle`'s path misses of the geometry targets, in words."""
    e = errors[muscle]
    out = []
    shoulder = [c for c in e.moment_arm_rms_mm if c != "elbow_flexion"]
    for c in shoulder:
        if e.moment_arm_rms_mm[c] > TARGET_RMS_MM:
            out.append(f"{c} RMS {e.moment_arm_rms_mm[c]:.1f} mm")
        if e.moment_arm_max_mm[c] > TARGET_MAX_MM:
            out.append(f"{c} max {e.moment_arm_max_mm[c]:.1f} mm")
    if muscle.startswith("DELT") and e.moment_arm_rms_mm["shoulder_elv"] > DELTOID_ELEVATION_RMS_MM:
        out.append(f"elevation RMS {e.moment_arm_rms_mm['shoulder_elv']:.1f} mm")
    if shoulder and e.length_rms_pct > TARGET_LENGTH_PCT:
        out.append(f"length RMS {e.length_rms_pct:.1f} %")
    if muscle in ELBOW_FLEXORS:
        rms = elbow_errors[muscle].moment_arm_rms_mm["elbow_flexion"]
        if rms > ELBOW_FLEXOR_RMS_MM:
            out.append(f"elbow RMS {rms:.1f} mm")
    return out


def _paths_missing(missing: list[str]) -> list:
    """Every fitted muscle as a test parameter, those in `missing` strictly expected to
    fail."""
    miss = pytest.mark.xfail(strict=True, reason="misses a target")
    return [pytest.param(m, marks=miss) if m in missing else m for m in sorted(load_muscle_paths())]


# Muscles whose fitted paths miss some geometry target (each miss is listed in the
# header of models/human/muscle_paths.toml and in the README's known limitations).
MISSING_TARGETS = "DELT1 SUBSC PECM1 PECM2 PECM3".split()


@needs_reference
@pytest.mark.parametrize("muscle", _paths_missing(MISSING_TARGETS))
def test_the_exported_paths_meet_the_geometry_targets(exported_errors, muscle):
    main, elbow = exported_errors
    assert _misses(main, elbow, muscle) == []


@pytest.fixture(scope="module")
def errors_away_from_jumps(exported_model):
    """The exported paths' errors on the grid less, per muscle, the poses either side of
    each of MoBL-ARMS's own path jumps (`validation/opensim/path_jumps.csv`), where no
    continuous path can match both sides."""
    from exosim.model.reference_jumps import away_from_jumps, load_path_jumps

    away = away_from_jumps(load_reference_paths(), load_path_jumps())
    return _grid_errors(exported_model, away)


# Muscles that miss a target away from MoBL-ARMS's jumps too (the README says why).
MISSING_AWAY_FROM_JUMPS = ["DELT1"]


@needs_reference
@pytest.mark.parametrize("muscle", _paths_missing(MISSING_AWAY_FROM_JUMPS))
def test_the_exported_paths_meet_the_geometry_targets_away_from_mobl_arms_jumps(
    errors_away_from_jumps, exported_errors, muscle
):
    _, elbow = exported_errors
    assert _misses(errors_away_from_jumps, elbow, muscle) == []


@pytest.fixture(scope="module")
def held_out_errors():
    """The paths' errors at the held-out poses, between the grid's, that the fit never sees."""
    from exosim.model.reference import load_held_out_reference

    grid = load_held_out_reference()
    model = fitting_model(list(load_muscle_paths().values()))
    paths = GridEvaluator(model, grid.poses_deg, grid.muscles).evaluate()
    return {m: path_errors(grid, paths, m) for m in grid.muscles}


# Muscles whose RMS targets fail between the grid's poses too (DELT1 about the plane and
# axial rotation), for the reasons the README gives.
MISSING_HELD_OUT = ["DELT1"]


SHOULDER_PATHS = (
    "DELT1 DELT2 DELT3 SUPSP INFSP SUBSC TMIN TMAJ PECM1 PECM2 PECM3 LAT1 LAT2 LAT3 "
    "CORB TRIlong BIClong BICshort"
).split()


def _shoulder_paths_missing(missing: list[str]) -> list:
    """The shoulder-crossing muscles as test parameters, those in `missing` strictly
    expected to fail."""
    miss = pytest.mark.xfail(strict=True, reason="misses a target on the grid")
    return [pytest.param(m, marks=miss) if m in missing else m for m in SHOULDER_PATHS]


@pytest.mark.parametrize("muscle", _shoulder_paths_missing(MISSING_HELD_OUT))
def test_the_paths_meet_the_rms_targets_between_the_grid_poses(held_out_errors, muscle):
    """At 80 poses between the grid's (OpenSim 4.6 on MoBL-ARMS, not fitted), each path's
    moment-arm RMS is within the target about every coordinate it crosses, and its length
    RMS within the length target: the fit holds between the poses it was fitted on."""
    e = held_out_errors[muscle]
    misses = [c for c, rms in e.moment_arm_rms_mm.items() if rms > TARGET_RMS_MM]
    assert misses == [] and e.length_rms_pct <= TARGET_LENGTH_PCT, e


@pytest.fixture(scope="module")
def rotation_reference():
    from exosim.model.reference import load_rotation_reference

    return load_rotation_reference()


def test_the_rotation_table_leaves_out_opensims_wrapping_failures(rotation_reference):
    """OpenSim's TMAJ at plane 90°, elevation 105°, rotation −90° is 2.47 m long (its
    wrap taken the wrong way round, 10 times its length at the grid's rotations); the
    reference's own neighbour test leaves it out."""
    j = rotation_reference.muscle("TMAJ")
    i = rotation_reference.poses_deg.tolist().index([90.0, 105.0, -90.0, 0.0])
    assert rotation_reference.length_m[i, j] > 2.0
    assert not rotation_reference.length_valid[i, j]


@pytest.fixture(scope="module")
def internal_rotation_errors(rotation_reference):
    """The paths' errors at axial rotations +10 and +20° (MoBL-ARMS's range beyond the
    grid's 0°, where the bundled screwing trial's arms are), which the fit never sees."""
    rotations = rotation_reference.poses_deg[:, 2]
    grid = rotation_reference.subset(rotations > 0.0)
    model = fitting_model(list(load_muscle_paths().values()))
    paths = GridEvaluator(model, grid.poses_deg, grid.muscles).evaluate()
    return {m: path_errors(grid, paths, m) for m in grid.muscles}


# Muscles whose RMS targets fail at internal rotations beyond the grid's (DELT1 about
# the plane of elevation, as on the grid).
MISSING_INTERNAL_ROTATION = ["DELT1"]


@pytest.mark.parametrize("muscle", _shoulder_paths_missing(MISSING_INTERNAL_ROTATION))
def test_the_paths_meet_the_rms_targets_at_internal_rotations_beyond_the_grid(
    internal_rotation_errors, muscle
):
    """At 220 poses at axial rotations +10 and +20° (OpenSim 4.6 on MoBL-ARMS, not fitted),
    each path's moment-arm RMS is within the target about every coordinate it crosses,
    and its length RMS within the length target."""
    e = internal_rotation_errors[muscle]
    misses = [c for c, rms in e.moment_arm_rms_mm.items() if rms > TARGET_RMS_MM]
    assert misses == [] and e.length_rms_pct <= TARGET_LENGTH_PCT, e
