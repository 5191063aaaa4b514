"""Fitting MuJoCo muscle paths to MoBL-ARMS's lengths and moment arms.

Per muscle, the candidate starts are MoBL-ARMS's own path mapped to MuJoCo's
site–wrap–site form in each combination of its wrap objects (`exosim.model.osim_paths`),
on request (`--turned-sides`) the first of them with each wrap's side site turned to six
other sides of its object (which side a wrap holds the path on is not a continuous
parameter the solver can move across), MyoArm's path, and the path the table holds now
(so that a refit keeps a continuous path it has found before: from MoBL-ARMS's and
MyoArm's starts alone, the cheapest fit can jump). Each candidate's geometry — every via
site's position (a moving site's whole curve shifts; its shape stays MoBL-ARMS's), every
wrap object's centre and radius, and its side site's offset from the centre (which side
MuJoCo wraps on) — is fitted by least squares to the reference's musculotendon lengths
and −dL/dq moment arms about every coordinate the muscle crosses, on the reference's
pose grid (`exosim.model.reference`). On request (`restarts`), two screened fits (the
best continuous one and the cheapest of all) are refined, then fitted again from random
shifts of their geometry, seeded, bounded and pulled as their own fits are (the wrapping makes
the cost rough, and a least-squares fit stops in the nearest of its many minima). The
best of all with no jump over fine sweeps of the grid's box
(`exosim.model.path_continuity`) is refined further, and kept refined if it stays
continuous. The fit works on the unscaled model, which has MoBL-ARMS's size.

Residuals, per valid grid row, less the muscle's rows next to one of MoBL-ARMS's own
path jumps (`exosim.model.reference_jumps`: no continuous path matches both sides of a
jump, and fitted to both, PECM3's path held worse between the grid's poses): moment-arm
error / 1 mm and length error / 0.5 % of the reference length (chosen: a 0.5 % length
error moves a fibre of 0.1 m optimal length by about 1 % of L0, as much as 1 mm of
moment arm moves the joint moment at typical 20 mm arms by 5 %, the same order), under
a soft-L1 loss beyond 3 units, so that jumps neither list holds do not pull the fit;
and a weak pull of each parameter towards its start, shift / 20 mm, so that
geometry the data does not see stays where MoBL-ARMS has it; and steep penalties on the
two states that make a MuJoCo path jump at a wrap object, at every pose of the
continuity sweeps (`exosim.model.wrap_guards`): per site next to or siding a wrap
object, its coming within 1 mm of the object's surface; per wrap with a side site, a
site's direction from the centre coming near opposite the side site's. Each is the norm
over the poses of the shortfall, or of the radius times the depth in the crossing's
band, / 0.05 mm (chosen: one pose 0.05 mm short costs as much as 1 mm of moment arm at
one grid pose); the soft-L1 loss does not soften them. Bounds: via sites within 15 mm of
their start (about the scatter of muscle attachment centroids between specimens),
wrap centres within 25 mm, side-site offsets within 30 mm (enough to turn a side site
three radii out on a 10 mm object by 90°), radii 4–60 mm (or half to 1.5 times a
larger or smaller start).
"""

import concurrent.futures
import functools
import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from scipy.optimize import least_squares

from exosim.model.muscle_paths import (
    MovingSite,
    MusclePath,
    PathSite,
    PathWrap,
    add_path_tendon,
    element_names,
    moving_body_name,
)
from exosim.model.myoarm import load_base_spec, quiet_mujoco
from exosim.model.osim_paths import read_osim_paths, turned_sides, wrap_variants
from exosim.model.path_continuity import PathJumps, path_jumps, sweep_poses
from exosim.model.reference import (
    COORDINATES,
    CROSSED,
    REFERENCE_MUSCLES,
    GridEvaluator,
    PathErrors,
    ReferencePaths,
    coupled_qpos,
    path_errors,
)
from exosim.model.reference_jumps import away_from_jumps, load_path_jumps
from exosim.model.wrap_guards import CLEARANCE_M, WrapGuards

MOMENT_ARM_SCALE_M = 1e-3
LENGTH_SCALE = 0.005
PRIOR_SCALE_M = 0.02
SITE_BOUND_M = 0.015
WRAP_BOUND_M = 0.025
SIDE_BOUND_M = 0.03
RADIUS_BOUNDS_M = (0.004, 0.06)
ROBUST_SCALE = 3.0
GUARD_SCALE_M = 0.05e-3  # the wrap guards' penalties (see above)
CHECK_POSE_STRIDE = 3  # every third grid pose decides which segments a wrap object cuts
SCREEN_EVALUATIONS = 40
MAX_STARTS = 8  # MoBL-ARMS-derived starts screened per muscle, beside MyoArm's
REFINE_EVALUATIONS = 300
# Restarts (`--restarts`): two screened fits, refined, their geometry shifted at random
# (each coordinate by a normal deviate of one of these sizes, in turn; chosen: a fifth to
# two thirds of the via sites' bound) and their radii scaled by a log-normal factor
# (spread chosen: 15 %), then screened for twice as long as a start.
RESTART_BASES = 2
RESTART_SCALES_M = (0.003, 0.006, 0.01)
RESTART_RADIUS_SPREAD = 0.15
RESTART_EVALUATIONS = 2 * SCREEN_EVALUATIONS
_WRAP_TYPES = {
    int(mujoco.mjtWrap.mjWRAP_SPHERE): "sphere",
    int(mujoco.mjtWrap.mjWRAP_CYLINDER): "cylinder",
}


def path_from_model(model: mujoco.MjModel, muscle: str) -> MusclePath:
    """`muscle`'s right-arm tendon path in `model`, as a `MusclePath`."""
    tendon = model.tendon(f"{muscle}_tendon").id
    adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
    elements = []
    for k in range(adr, adr + num):
        obj = model.wrap_objid[k]
        if model.wrap_type[k] == mujoco.mjtWrap.mjWRAP_SITE:
            body = model.body(model.site_bodyid[obj]).name
            elements.append(PathSite(body, tuple(model.site_pos[obj].tolist())))
            continue
        side = int(model.wrap_prm[k])
        elements.append(
            PathWrap(
                kind=_WRAP_TYPES[int(model.wrap_type[k])],
                body=model.body(model.geom_bodyid[obj]).name,
                pos_m=tuple(model.geom_pos[obj].tolist()),
                quat=tuple(model.geom_quat[obj].tolist()),
                radius_m=float(model.geom_size[obj][0]),
                half_length_m=float(model.geom_size[obj][1]),
                side_m=None if side < 0 else tuple(model.site_pos[side].tolist()),
            )
        )
    return MusclePath(muscle, tuple(elements))


@functools.cache
def _bare_base_spec() -> mujoco.MjSpec:
    """MyoArm without meshes, actuators and tendons: quick to copy and compile."""
    spec = load_base_spec()
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    meshes = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]
    for element in [*meshes, *spec.meshes, *spec.actuators, *spec.tendons]:
        spec.delete(element)
    return spec


def base_model() -> mujoco.MjModel:
    """MyoArm with its own paths, unscaled (MoBL-ARMS's size)."""
    with quiet_mujoco():
        return load_base_spec().compile()


def fitting_model(paths: list[MusclePath]) -> mujoco.MjModel:
    """MyoArm, unscaled, with only the right-arm tendons of `paths`, each on its path."""
    spec = _bare_base_spec().copy()
    for path in paths:
        add_path_tendon(spec, path, "r")
    with quiet_mujoco():
        return spec.compile()


@dataclass
class _Parameters:
    """Where each parameter of one muscle's path lives in the compiled model."""

    sites: list[int]  # site ids of the via sites
    bodies: list[int]  # body ids of the moving sites (their position at q = 0)
    geoms: list[int]  # geom ids of the wrap objects
    sides: list[int]  # site ids of the side sites (their offset from the geom is fitted)
    side_geom: list[int]  # index into `geoms` of each side site's object


def _locate(model: mujoco.MjModel, path: MusclePath) -> _Parameters:
    sites, bodies, geoms, sides, side_geom = [], [], [], [], []
    for k, e in enumerate(path.elements):
        site, geom, side = element_names(path.muscle, k, "r")
        if isinstance(e, PathSite):
            sites.append(model.site(site).id)
            continue
        if isinstance(e, MovingSite):
            bodies.append(model.body(moving_body_name(path.muscle, k, "r")).id)
            continue
        geoms.append(model.geom(geom).id)
        if e.side_m is not None:
            sid = model.site(side).id
            sides.append(sid)
            side_geom.append(len(geoms) - 1)
    return _Parameters(sites, bodies, geoms, sides, side_geom)


def _vector_of(model: mujoco.MjModel, where: _Parameters) -> np.ndarray:
    parts = [model.site_pos[s] for s in where.sites] + [model.body_pos[b] for b in where.bodies]
    for g in where.geoms:
        parts += [model.geom_pos[g], model.geom_size[g][:1]]
    for s, g in zip(where.sides, where.side_geom, strict=True):
        parts.append(model.site_pos[s] - model.geom_pos[where.geoms[g]])
    return np.concatenate(parts)


def _write(model: mujoco.MjModel, where: _Parameters, x: np.ndarray) -> None:
    k = 0
    for s in where.sites:
        model.site_pos[s] = x[k : k + 3]
        k += 3
    for b in where.bodies:
        model.body_pos[b] = x[k : k + 3]
        k += 3
    for g in where.geoms:
        model.geom_pos[g] = x[k : k + 3]
        model.geom_size[g][0] = x[k + 3]
        k += 4
    for s, g in zip(where.sides, where.side_geom, strict=True):
        model.site_pos[s] = model.geom_pos[where.geoms[g]] + x[k : k + 3]
        k += 3


def _bounds(where: _Parameters, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n_points = len(where.sites) + len(where.bodies)
    width = np.concatenate(
        [np.full(3 * n_points, SITE_BOUND_M)]
        + [np.array([WRAP_BOUND_M] * 3 + [np.inf]) for _ in where.geoms]
        + [np.full(3 * len(where.sides), SIDE_BOUND_M)]
    )
    lo, hi = x0 - width, x0 + width
    radius = 3 * n_points + 3 + 4 * np.arange(len(where.geoms))
    lo[radius] = np.minimum(RADIUS_BOUNDS_M[0], 0.5 * x0[radius])
    hi[radius] = np.maximum(RADIUS_BOUNDS_M[1], 1.5 * x0[radius])
    return lo, hi


def _path_of(model: mujoco.MjModel, start: MusclePath) -> MusclePath:
    """`start` with the geometry now in `model`."""
    elements = []
    for k, e in enumerate(start.elements):
        site, geom, side = element_names(start.muscle, k, "r")
        if isinstance(e, PathSite):
            elements.append(replace(e, pos_m=tuple(model.site_pos[model.site(site).id].tolist())))
            continue
        if isinstance(e, MovingSite):
            origin = model.body_pos[model.body(moving_body_name(start.muscle, k, "r")).id]
            coefficients = (tuple(origin.tolist()), *e.coefficients_m[1:])
            elements.append(replace(e, coefficients_m=coefficients))
            continue
        g = model.geom(geom).id
        elements.append(
            replace(
                e,
                pos_m=tuple(model.geom_pos[g].tolist()),
                radius_m=float(model.geom_size[g][0]),
                side_m=None
                if e.side_m is None
                else tuple(model.site_pos[model.site(side).id].tolist()),
            )
        )
    return MusclePath(start.muscle, tuple(elements))


@dataclass(frozen=True)
class MuscleFit:
    """One muscle's fit: the path, its errors before and after, the solver's function
    evaluations and final cost, which candidate start it came from and, if it came
    from a restart around that start's screened fit, which restart."""

    path: MusclePath
    before: PathErrors
    after: PathErrors
    evaluations: int
    cost: float
    start: int = 0
    jumps: PathJumps | None = None
    restart: int | None = None


def _residual_function(
    model: mujoco.MjModel,
    evaluator: GridEvaluator,
    reference: ReferencePaths,
    muscle: str,
    tendon: int,
    where: _Parameters,
    x0: np.ndarray,
    guards: WrapGuards,
) -> Callable[[np.ndarray], np.ndarray]:
    j = reference.muscle(muscle)
    tendons = np.array([tendon])
    columns = [COORDINATES.index(c) for c in CROSSED[muscle]]
    valid = reference.valid[:, j, columns]
    target_arm = reference.moment_arm_m[:, j, columns][valid]
    length_ok = reference.length_valid[:, j]
    target_length = reference.length_m[length_ok, j]

    def residual(x: np.ndarray) -> np.ndarray:
        _write(model, where, x)
        paths = evaluator.evaluate(tendons)
        arm = paths.moment_arm_m[:, 0, columns][valid]
        length = paths.length_m[length_ok, 0]
        clearance, crossing = guards.distances_m(model)
        inside = np.maximum(CLEARANCE_M - clearance, 0.0)
        return np.concatenate(
            [
                _soft_l1((arm - target_arm) / MOMENT_ARM_SCALE_M),
                _soft_l1((length - target_length) / target_length / LENGTH_SCALE),
                (x - x0) / PRIOR_SCALE_M,
                np.linalg.norm(inside, axis=0) / GUARD_SCALE_M,
                np.linalg.norm(crossing, axis=0) / GUARD_SCALE_M,
            ]
        )

    return residual


def _soft_l1(f: np.ndarray) -> np.ndarray:
    """Residuals `f` whose squares are the soft-L1 loss C² ρ((f / C)²), ρ(z) = 2(√(1 + z) − 1),
    C = `ROBUST_SCALE`: quadratic within C, linear beyond."""
    c = ROBUST_SCALE
    return np.sign(f) * c * np.sqrt(2.0 * (np.sqrt(1.0 + (f / c) ** 2) - 1.0))


def _wraps(model: mujoco.MjModel, tendon: int) -> np.ndarray:
    """(k, 4) per wrap geom of `tendon`: its id, the ids of the sites before and after
    it, and its side site's id (−1: none)."""
    adr, num = model.tendon_adr[tendon], model.tendon_num[tendon]
    rows = [
        (model.wrap_objid[k], model.wrap_objid[k - 1], model.wrap_objid[k + 1], model.wrap_prm[k])
        for k in range(adr, adr + num)
        if model.wrap_type[k] in _WRAP_TYPES
    ]
    return np.array(rows, dtype=int).reshape(-1, 4)


def start_guards(model: mujoco.MjModel, start: MusclePath, muscle: str) -> WrapGuards:
    """The wrap guards of `start`'s tendon in `model` over `muscle`'s continuity sweeps.
    Built once per tendon: they follow its sites and wrap objects wherever the fit moves
    them."""
    tendon = model.tendon(f"{start.muscle}_tendon").id
    return WrapGuards(model, _wraps(model, tendon), sweep_poses(muscle))


def fit_muscle(
    model: mujoco.MjModel,
    evaluator: GridEvaluator,
    reference: ReferencePaths,
    start: MusclePath,
    muscle: str,
    *,
    max_evaluations: int,
    anchor: np.ndarray | None = None,
    guards: WrapGuards | None = None,
) -> MuscleFit:
    """Fit `start`'s geometry in `model` (changed in place) to reference muscle `muscle`,
    from the geometry the model holds.

    `start.muscle` names the tendon in `model`; the result carries `muscle`. The bounds
    and the pull towards the start are about `anchor` (a parameter vector) when given,
    else about the geometry the fit starts from. `guards` are the tendon's wrap guards
    (`start_guards`; built here when not given: they hold for any geometry of the path).
    """
    where = _locate(model, start)
    x_first = _vector_of(model, where)
    x0 = x_first if anchor is None else anchor
    tendon = model.tendon(f"{start.muscle}_tendon").id

    def errors() -> PathErrors:
        return path_errors_of(evaluator, reference, tendon, muscle)

    before = errors()
    if guards is None:
        guards = start_guards(model, start, muscle)
    residual = _residual_function(model, evaluator, reference, muscle, tendon, where, x0, guards)
    solution = least_squares(
        residual,
        x_first,
        bounds=_bounds(where, x0),
        x_scale=1e-3,
        diff_step=1e-4,
        max_nfev=max_evaluations,
    )
    _write(model, where, solution.x)
    fitted = _path_of(model, start)
    return MuscleFit(
        MusclePath(muscle, fitted.elements),
        before,
        errors(),
        int(solution.nfev),
        float(solution.cost),
    )


def path_errors_of(
    evaluator: GridEvaluator, reference: ReferencePaths, tendon: int, muscle: str
) -> PathErrors:
    """The errors of tendon `tendon` of the evaluator's model against reference `muscle`."""
    return path_errors(reference, evaluator.evaluate(np.array([tendon])), muscle, column=0)


def _poses_for(reference: ReferencePaths, muscle: str) -> np.ndarray:
    """The grid rows that tell about `muscle`: a muscle not crossing the elbow is the same
    at both elbow angles of the grid, so one of them is enough."""
    if "elbow_flexion" in CROSSED[muscle]:
        return np.ones(len(reference.poses_deg), dtype=bool)
    return reference.poses_deg[:, COORDINATES.index("elbow_flexion")] == 0.0


def start_paths(
    reference: ReferencePaths,
    folder: Path,
    muscles: tuple[str, ...],
    current: dict[str, MusclePath] | None = None,
    *,
    turned: bool = False,
) -> dict[str, list[MusclePath]]:
    """Muscle -> its candidate starts: MoBL-ARMS's path in each wrap combination, with
    `turned` the first of them with each wrap's side site turned (`turned_sides`),
    MyoArm's, and the muscle's path in `current` (the table's) if it has one."""
    base = base_model()
    check_poses = coupled_qpos(base, reference.poses_deg)[::CHECK_POSE_STRIDE]
    osim = read_osim_paths(folder, muscles)
    out = {}
    for muscle in muscles:
        variants = wrap_variants(base, check_poses, osim[muscle])[:MAX_STARTS]
        sides = turned_sides(variants[0]) if turned and variants else []
        out[muscle] = [*variants, *sides, path_from_model(base, muscle)]
        if current and muscle in current:
            out[muscle].append(current[muscle])
    return out


def _perturbed(
    where: _Parameters, x: np.ndarray, rng: np.random.Generator, scale_m: float
) -> np.ndarray:
    """`x` with every coordinate shifted by N(0, `scale_m`) and every wrap radius scaled by
    a log-normal factor (`RESTART_RADIUS_SPREAD`), inside `_bounds` about `x`."""
    lo, hi = _bounds(where, x)
    shifted = x + rng.normal(0.0, scale_m, x.size)
    radius = 3 * (len(where.sites) + len(where.bodies)) + 3 + 4 * np.arange(len(where.geoms))
    shifted[radius] = x[radius] * np.exp(rng.normal(0.0, RESTART_RADIUS_SPREAD, radius.size))
    margin = 1e-9
    return np.clip(shifted, lo + margin, hi - margin)


def fit_muscle_path(
    reference: ReferencePaths,
    muscle: str,
    starts: list[MusclePath],
    *,
    restarts: int = 0,
    seed: int = 0,
) -> MuscleFit:
    """Fit `muscle`'s path from each of `starts`, and from `restarts` random restarts
    around two screened fits (seeded by `seed` and the muscle); keep the best continuous
    one (see above)."""
    candidates = [MusclePath(f"{muscle}_start{k}", p.elements) for k, p in enumerate(starts)]
    model = fitting_model(candidates)
    sub = reference.subset(_poses_for(reference, muscle))
    evaluator = GridEvaluator(model, sub.poses_deg, ())

    def tendon(candidate: MusclePath) -> int:
        return model.tendon(f"{candidate.muscle}_tendon").id

    def rank(trial: MuscleFit) -> tuple[bool, float]:
        return (not trial.jumps.continuous, trial.cost)

    guards = [start_guards(model, c, muscle) for c in candidates]
    trials, screened = [], []
    for k, c in enumerate(candidates):
        fit = fit_muscle(
            model, evaluator, sub, c, muscle, max_evaluations=SCREEN_EVALUATIONS, guards=guards[k]
        )
        trials.append(replace(fit, start=k, jumps=path_jumps(model, tendon(c), muscle)))
        screened.append(_vector_of(model, _locate(model, c)))

    def fit_again(k: int, evaluations: int, restart: int | None = None) -> MuscleFit:
        """Candidate `k` fitted on from the geometry the model holds, anchored at its
        screened fit, with its jumps."""
        fit = fit_muscle(
            model,
            evaluator,
            sub,
            candidates[k],
            muscle,
            max_evaluations=evaluations,
            anchor=screened[k],
            guards=guards[k],
        )
        jumps = path_jumps(model, tendon(candidates[k]), muscle)
        return replace(fit, before=trials[k].before, start=k, jumps=jumps, restart=restart)

    # restarted: the best continuous screened fit and the cheapest of all (a jumping fit
    # can have continuous neighbours), else the next best
    by_rank = sorted(range(len(trials)), key=lambda k: rank(trials[k]))
    cheapest = min(range(len(trials)), key=lambda k: trials[k].cost)
    bases = list(dict.fromkeys([by_rank[0], cheapest, *by_rank]))[:RESTART_BASES]
    if restarts:  # each base refined first, so that its restarts shift a finished fit
        for k in bases:
            trials.append(fit_again(k, REFINE_EVALUATIONS))
            screened[k] = _vector_of(model, _locate(model, candidates[k]))
    rng = np.random.default_rng([seed, REFERENCE_MUSCLES.index(muscle)])
    geometry = {}  # restart -> its fitted parameters
    for r in range(restarts):
        k = bases[r % len(bases)]
        where = _locate(model, candidates[k])
        _write(model, where, _perturbed(where, screened[k], rng, RESTART_SCALES_M[r % 3]))
        trials.append(fit_again(k, RESTART_EVALUATIONS, restart=r))
        geometry[r] = _vector_of(model, where)
    for k, c in enumerate(candidates):
        _write(model, _locate(model, c), screened[k])
    # the cheapest continuous trial (the cheapest of all if none is) is refined; if the
    # refinement brings a jump, the screened path stands
    chosen = min(trials, key=rank)
    if chosen.restart is not None:
        _write(model, _locate(model, candidates[chosen.start]), geometry[chosen.restart])
    refined = fit_again(chosen.start, REFINE_EVALUATIONS, restart=chosen.restart)
    if chosen.jumps.continuous and not refined.jumps.continuous:
        return chosen
    return refined


def fit_target(reference: ReferencePaths, extra: ReferencePaths | None = None) -> ReferencePaths:
    """What the fit matches: `reference` less, per muscle, its rows next to MoBL-ARMS's own
    path jumps (`away_from_jumps`), then `extra`'s poses when given."""
    away = away_from_jumps(reference, load_path_jumps())
    return away if extra is None else away.joined(extra)


def fit_paths(
    reference: ReferencePaths,
    folder: Path,
    muscles: tuple[str, ...],
    *,
    extra: ReferencePaths | None = None,
    current: dict[str, MusclePath] | None = None,
    jobs: int = 1,
    turned: bool = False,
    restarts: int = 0,
    seed: int = 0,
    progress: Callable[[str], None] = lambda line: None,
) -> dict[str, MuscleFit]:
    """Fit the paths of `muscles` to `reference` (read from `folder` with its model file),
    less its rows next to MoBL-ARMS's own path jumps.

    Starts come from `reference`'s grid and `current` (the table's paths), with `turned`
    the turned side sites as well (`start_paths`); the fit also
    uses `extra`'s poses (the denser elbow grid) when given, and `restarts` seeded
    restarts per muscle (`fit_muscle_path`). Muscles are fitted independently, `jobs` at
    a time.
    """
    starts = start_paths(reference, folder, muscles, current, turned=turned)
    target = fit_target(reference, extra)
    fits: dict[str, MuscleFit] = {}
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=jobs, mp_context=multiprocessing.get_context("spawn")
    ) as pool:
        futures = {
            pool.submit(fit_muscle_path, target, m, starts[m], restarts=restarts, seed=seed): m
            for m in muscles
        }
        for future in concurrent.futures.as_completed(futures):
            muscle = futures[future]
            fit = fits[muscle] = future.result()
            progress(
                f"{muscle}: start {fit.start} of {len(starts[muscle])}"
                + ("" if fit.restart is None else f" (restart {fit.restart})")
                + ", "
                + ", ".join(f"{c} {v:.1f} mm" for c, v in fit.after.moment_arm_rms_mm.items())
                + f", length {fit.after.length_rms_pct:.1f} %, largest jump "
                f"{fit.jumps.length_m * 1e3:.2f} mm"
            )
    return {m: fits[m] for m in muscles}
