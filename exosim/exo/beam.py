"""Large-deflection planar beam by the co-rotational method.

The beam is split into straight elements. Each element is a small-deflection
Euler–Bernoulli cantilever in its own co-rotated frame, whose x axis is the tangent
of the deformed centreline at the element's first node (the formulation the Skelex
paper takes from its ref. [29]). Initial curvature enters as initial angles between
consecutive elements. Loads are a dead force and a moment applied at a point rigidly
attached to the beam top. Large rotations come from chaining the elements; each
element's own deflection stays small when the element count grows.

Element kinematics, in the element frame (length L, end rotation dθ, transverse end
force P, end moment M, E·I the bending stiffness):

    dθ = (P L² / 2 + M L) / EI              rotation of the end tangent
    v  = L (dθ/2 + p/12)                    transverse end deflection
    s  = ½∫w'² dx = L (dθ²/6 + dθ p/24 + p²/240)   axial shortening (inextensible)

with p = P L² / EI; v and s follow from the element's cubic deflection w(x).

The unknowns are the end rotations dθ of all elements; the residual of each element
is its rotation relation, with P and M taken from the current deformed shape. The
first element may instead be simply supported at both ends (the paper's overhanging
back frame): its end rotation is dθ = M L / (3 EI) and its end node does not move.

Frame: clamped end at the origin, undeformed axis of the first element along +x,
angles counter-clockwise from +x, moments positive counter-clockwise.
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np
import numpy.typing as npt

from exosim.errors import ModelError, SolverError
from exosim.exo.newton import NewtonStatus, solve_by_continuation, solve_newton

__all__ = ["BeamSolution", "CoRotationalBeam", "Support", "element_lengths_m"]


class Support(enum.Enum):
    """How the first element is held."""

    CLAMPED = "clamped"
    """Cantilever: the first element is clamped at its start."""
    OVERHANGING = "overhanging"
    """The first element is simply supported at both ends; the rest overhangs."""


@dataclasses.dataclass(frozen=True)
class BeamSolution:
    """Equilibrium shape of a loaded beam.

    Attributes:
        nodes_m: (n+1, 2) element nodes [m]; node 0 is the start of the flexible
            part (the origin when there is no clamped base length).
        node_angles_rad: (n+1,) centreline tangent at each node [rad]: for nodes
            0..n-1 the tangent of the element that starts there, for node n the end
            tangent of the last element.
        outline_m: (n+3, 2) whole centreline, from the clamped end at the origin
            through the nodes to the beam top [m].
        tip_m: (2,) beam top [m], after the rigid top length.
        tip_angle_rad: tangent at the beam top [rad].
        load_point_m: (2,) where the load acts [m].
        status: Newton status of the solve.
    """

    nodes_m: np.ndarray
    node_angles_rad: np.ndarray
    outline_m: np.ndarray
    tip_m: np.ndarray
    tip_angle_rad: float
    load_point_m: np.ndarray
    status: NewtonStatus


@dataclasses.dataclass(frozen=True)
class DeformedShape:
    """Batched deformed shape, points as complex x + iy; leading axes are the batch."""

    start_angles: np.ndarray  # (..., n) tangent at each element start [rad]
    tangents: np.ndarray  # (..., n) complex unit tangent at each element start
    transverse_force: np.ndarray  # (..., n) force across each element [N]
    nodes: np.ndarray  # (..., n) complex end node of each element [m]
    end_angle: np.ndarray  # (...,) tangent at the end of the last element [rad]
    tip: np.ndarray  # (...,) complex beam top [m]
    load_point: np.ndarray  # (...,) complex load point [m]


def element_lengths_m(
    length_m: float,
    n_elements: int,
    *,
    clamped_base_m: float = 0.0,
    clamped_top_m: float = 0.0,
    last_element_shortening_m: float = 0.0,
) -> np.ndarray:
    """Lengths (n,) of the flexible elements [m]: equal, the last one shortened.

    Raises:
        ModelError: the clamped lengths and shortening leave no flexible length.
    """
    flexible_m = length_m - clamped_base_m - clamped_top_m
    element_m = (flexible_m + last_element_shortening_m) / n_elements
    if min(clamped_base_m, clamped_top_m) < 0.0 or element_m - last_element_shortening_m <= 0:
        raise ModelError(
            f"clamped lengths ({clamped_base_m} m, {clamped_top_m} m) and the last "
            f"element's shortening ({last_element_shortening_m} m) leave no flexible "
            f"length in a {length_m} m beam."
        )
    lengths = np.full(n_elements, element_m)
    lengths[-1] -= last_element_shortening_m
    return lengths


class CoRotationalBeam:
    """A planar beam of n straight co-rotational elements.

    Args:
        length_m: total length, clamped lengths included [m].
        EI_Nm2: bending stiffness E·I [N·m²].
        n_elements: number of flexible elements.
        initial_angles_rad: (n-1,) initial angles between consecutive elements
            [rad], counter-clockwise positive; None for a straight beam.
        support: how the first element is held.
        clamped_base_m: rigid length at the start, held by the clamp [m].
        clamped_top_m: rigid length at the top, beyond the last element [m].
        last_element_shortening_m: the last element is this much shorter than the
            others [m] (the paper's discretisation of the Skelex frame).

    Raises:
        ModelError: a non-positive length or stiffness, or inconsistent options.
    """

    def __init__(
        self,
        length_m: float,
        EI_Nm2: float,
        n_elements: int = 10,
        initial_angles_rad: npt.ArrayLike | None = None,
        *,
        support: Support = Support.CLAMPED,
        clamped_base_m: float = 0.0,
        clamped_top_m: float = 0.0,
        last_element_shortening_m: float = 0.0,
    ) -> None:
        if not np.isfinite(EI_Nm2) or EI_Nm2 <= 0.0:
            raise ModelError(f"bending stiffness EI_Nm2 must be positive, got {EI_Nm2}.")
        if not np.isfinite(length_m) or length_m <= 0.0:
            raise ModelError(f"beam length_m must be positive, got {length_m}.")
        if int(n_elements) != n_elements or n_elements < 1:
            raise ModelError(f"n_elements must be a positive integer, got {n_elements}.")
        if support is Support.OVERHANGING and n_elements < 2:
            raise ModelError("an overhanging beam needs at least 2 elements.")
        n = int(n_elements)
        lengths = element_lengths_m(
            length_m,
            n,
            clamped_base_m=clamped_base_m,
            clamped_top_m=clamped_top_m,
            last_element_shortening_m=last_element_shortening_m,
        )
        if initial_angles_rad is None:
            between = np.zeros(n - 1)
        else:
            between = np.asarray(initial_angles_rad, dtype=float)
            if between.shape != (n - 1,):
                raise ModelError(
                    f"initial_angles_rad needs one angle between each pair of elements, "
                    f"shape ({n - 1},), got shape {between.shape}."
                )
        self.length_m = float(length_m)
        self.EI_Nm2 = float(EI_Nm2)
        self.n_elements = n
        self.support = support
        self.clamped_base_m = float(clamped_base_m)
        self.clamped_top_m = float(clamped_top_m)
        self.element_lengths_m = lengths
        self.initial_angles_rad = between
        self._kink_sum = np.cumsum(np.concatenate([[0.0], between]))  # unloaded tangents
        self._L_over_EI = lengths / self.EI_Nm2
        self._L2_over_EI = lengths**2 / self.EI_Nm2

    # -- kinematics -------------------------------------------------------------
    # Points and forces are complex numbers x + iy inside: a rotation is a product
    # with exp(iφ) and the planar cross product a × b is Im(conj(a)·b).

    def shape(
        self, dtheta: np.ndarray, force: np.ndarray, load_offset_tip: complex
    ) -> DeformedShape:
        """Deformed shape for end rotations dtheta (..., n) under a complex force (...,) [N].

        Batched over the leading axes; the closed-chain solver evaluates many states
        at once through this and residual().
        """
        L = self.element_lengths_m
        start = self._kink_sum + np.cumsum(dtheta, axis=-1) - dtheta
        t = np.exp(1j * start)  # unit tangent of each element
        P = (np.conj(t) * force[..., None]).imag  # transverse force, element frame [N]
        p = P * self._L2_over_EI  # twice the end rotation P alone gives [rad]
        # the element's cubic w(x) in closed form: end deflection v and shortening ½∫w'²
        v = L * (dtheta / 2 + p / 12)
        shortening = L * (dtheta**2 / 6 + dtheta * p / 24 + p**2 / 240)
        local = (L - shortening) + 1j * v
        if self.support is Support.OVERHANGING:  # straight chord, end node held
            local[..., 0] = L[0]
        nodes = np.cumsum(local * t, axis=-1) + self.clamped_base_m
        end_angle = start[..., -1] + dtheta[..., -1]
        t_end = np.exp(1j * end_angle)
        tip = nodes[..., -1] + self.clamped_top_m * t_end
        return DeformedShape(start, t, P, nodes, end_angle, tip, tip + load_offset_tip * t_end)

    def residual(
        self, dtheta: np.ndarray, force: np.ndarray, moment: np.ndarray, load_offset_tip: complex
    ) -> tuple[np.ndarray, DeformedShape]:
        """Rotation residual of every element [rad], (..., n), and the shape.

        Args:
            dtheta: (..., n) element end rotations [rad].
            force: (...,) complex dead force at the load point [N].
            moment: (...,) moment at the load point [N·m].
            load_offset_tip: load point in the beam-top frame, along + i·across [m].
        """
        shape = self.shape(dtheta, force, load_offset_tip)
        arm = shape.load_point[..., None] - shape.nodes
        M_end = moment[..., None] + (np.conj(arm) * force[..., None]).imag
        predicted = shape.transverse_force * self._L2_over_EI / 2 + M_end * self._L_over_EI
        if self.support is Support.OVERHANGING:
            predicted[..., 0] = M_end[..., 0] * self._L_over_EI[0] / 3
        return dtheta - predicted, shape

    # -- solving ------------------------------------------------------------------

    def solve(
        self,
        tip_force_N: npt.ArrayLike = (0.0, 0.0),
        tip_moment_Nm: float = 0.0,
        *,
        load_offset_m: npt.ArrayLike = (0.0, 0.0),
        initial_rotations_rad: npt.ArrayLike | None = None,
    ) -> BeamSolution:
        """Equilibrium under a dead tip force and a tip moment.

        Args:
            tip_force_N: (fx, fy) force at the load point, fixed in direction [N].
            tip_moment_Nm: moment at the load point, counter-clockwise [N·m].
            load_offset_m: load point in the beam-top frame (along, across the top
                tangent) [m]; (0, 0) is the beam top.
            initial_rotations_rad: (n,) starting guess of the element rotations.

        Raises:
            SolverError: no equilibrium found (the message names the load).
        """
        fx, fy = np.asarray(tip_force_N, dtype=float).reshape(2)
        force = np.asarray(complex(fx, fy))
        moment = np.asarray(float(tip_moment_Nm))
        ox, oy = np.asarray(load_offset_m, dtype=float).reshape(2)
        offset = complex(ox, oy)
        x0 = (
            np.zeros(self.n_elements)
            if initial_rotations_rad is None
            else np.asarray(initial_rotations_rad, dtype=float)
        )

        def residual_at(scale: float):
            return lambda x: self.residual(x, scale * force, scale * moment, offset)[0]

        x, status = solve_newton(residual_at(1.0), x0)
        if not status.converged:  # ramp the load up from zero
            x, status = solve_by_continuation(residual_at, np.zeros(self.n_elements))
        if not status.converged:
            raise SolverError(
                f"the beam found no equilibrium under tip force ({fx:g}, {fy:g}) N and "
                f"moment {float(moment)} N·m (residual {status.residual:.2e} rad); the load "
                f"may be beyond a buckling limit."
            )
        return self.solution(x, force, offset, status)

    def solution(
        self, dtheta: np.ndarray, force: complex, load_offset_tip: complex, status: NewtonStatus
    ) -> BeamSolution:
        """Package converged end rotations dtheta (n,) as a BeamSolution."""
        shape = self.shape(dtheta, np.asarray(force), load_offset_tip)
        nodes = np.concatenate([[self.clamped_base_m], shape.nodes])
        outline = np.concatenate([[0.0], nodes, [shape.tip]])
        return BeamSolution(
            nodes_m=_as_xy(nodes),
            node_angles_rad=np.append(shape.start_angles, shape.end_angle),
            outline_m=_as_xy(outline),
            tip_m=_as_xy(shape.tip),
            tip_angle_rad=float(shape.end_angle),
            load_point_m=_as_xy(shape.load_point),
            status=status,
        )


def _as_xy(z: np.ndarray | complex) -> np.ndarray:
    """Complex points (...,) as real (..., 2)."""
    z = np.asarray(z)
    return np.stack([z.real, z.imag], axis=-1)
