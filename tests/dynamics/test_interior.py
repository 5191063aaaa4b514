"""The interior-point fallback on a frame where the reserves carry part of the load.

`data/reserve_bound_frame.npz` is the left arm's problem at one frame of the bundled
arm-elevation sweep's inverse kinematics (12.55 s, elevation 168°, beyond the
reference's range), with a refitted triceps long head. There the warm-started dual
Newton stalls: the stability cone binds and the reserves take about 1 N·m, so the
equations' multipliers are ~1e3. The interior point needs 98 iterations on it. Its solution is
checked against the dual Newton method's from a cold start, a second solver.
"""

from pathlib import Path

import numpy as np

from exosim.dynamics.interior import solve_interior
from exosim.dynamics.recruitment import FrameProblem, RecruitmentSettings, SolveStatus, solve_frame

FRAME = Path(__file__).parent / "data" / "reserve_bound_frame.npz"


def test_the_interior_point_finishes_a_reserve_bound_frame():
    data = np.load(FRAME)
    settings = RecruitmentSettings()
    curvature = settings.reserve_Nm**2 / (2 * settings.reserve_weight)
    result = solve_interior(
        data["gain"],
        data["target"],
        data["facets"],
        data["limits"],
        power=3.0,
        reserve_curvature=curvature,
        tolerance=settings.tolerance_Nm,
    )
    assert result.converged
    newton = solve_frame(
        FrameProblem(data["gain"], data["target"], (data["facets"], data["limits"])), settings
    )
    assert newton.status is SolveStatus.CONVERGED
    # the same optimum: the shoulder's multipliers (the reserves' torques) agree
    np.testing.assert_allclose(result.dual[:3], newton.dual[:3], rtol=1e-6)
    reserves = settings.reserve_Nm**2 * result.dual / (2 * settings.reserve_weight)
    residual = data["gain"] @ result.activations + reserves - data["target"]
    assert np.abs(residual).max() <= settings.tolerance_Nm * 10
    assert (data["facets"] @ result.activations <= data["limits"] + 1e-6).all()
    cost = lambda a, x: np.sum(a**3) + settings.reserve_weight * np.sum(x**2)  # noqa: E731
    newton_cost = cost(newton.activations, newton.reserves_Nm / settings.reserve_Nm)
    assert cost(result.activations, reserves / settings.reserve_Nm) <= newton_cost * (1 + 1e-6)
