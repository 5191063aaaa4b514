"""Closed-chain statics of the Skelex 360: back frame, cable and shoulder element.

One side of the device in its sagittal plane (paper section 2.2, equations 4–11).
The back frame is a co-rotational beam clamped at the hip. The shoulder element,
a V with 140° between its arms, turns about a centre O_r carried by the beam top;
one arm, of length B_a, follows the upper arm and pushes it with the support force
F_a; the other carries the cable at B_c from O_r. The cable, of fixed length L_c,
runs to an anchor at the bottom of the frame, so lowering the arm bends the frame.

For a shoulder flexion angle the unknowns are the beam's element rotations, the
force F_s that the shoulder element puts on the beam top, and the cable tension
F_c. They satisfy together:

- beam equilibrium under F_s applied at O_r (the beam's own residual);
- shoulder element moment balance about O_r, F_a·B_a = moment of F_c (eq. 4);
- shoulder element force balance, F_s = F_c·ĉ − F_a·ŵ (eq. 5, in vector form);
- cable closure, |anchor − cable point| = L_c (eqs. 6–11, in vector form).

Angles: shoulder flexion θ is measured in the trunk frame (x anterior, y superior)
from the arm hanging down, positive forward; the support torque is positive when
it raises the arm. Internally everything is expressed in the frame of the beam base.

The inclined shoulder axis (paper section 4: the device's shoulder "does not rotate
perfectly in the sagittal plane but has an internal-external inclination"). With
z = x × y (lateral for the right side), the shoulder element turns about the unit
axis n = (sin β cos ψ, sin β sin ψ, cos β) through O_r, β the inclination and ψ its
direction (SkelexParameters). The axis keeps its direction in the trunk frame, as θ
does in the planar model, while O_r rides on the frame top. θ is the element's
turn about n from the hanging pose, where the support arm points along the
projection u₀ of the trunk's downward direction on the plane normal to n:
u_arm = cos θ·u₀ + sin θ·(n × u₀), and the cable arm is u_arm turned by the V's
140° about n. The cable is a straight segment from the cable point O_r + B_c·u_cable,
out of the frame's plane, to the anchor on the frame. The element's balance is
taken in space:

- moment about n, F_a·B_a = B_c·F_c·(u_cable × ĉ)·n (eq. 4);
- force, F_s = F_c·ĉ − F_a·ŵ with ŵ = n × u_arm (eq. 5);

and the frame bends in its own plane under the in-plane part of F_s. Its
out-of-plane part, and the moment across n that the element's loads leave about
O_r (zero at β = 0), are reported, not applied: the frame is taken as rigid out of
its plane and the trunk-fixed axis holds the moment, so neither does work on the
in-plane motion and the support torque still obeys virtual work exactly. With
β = 0 the chain is the planar one, computed by the same operations as before.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from exosim.errors import SettingError, SolverError
from exosim.exo.beam import BeamSolution, CoRotationalBeam, Support, element_lengths_m
from exosim.exo.newton import NewtonStatus, solve_by_continuation, solve_newton
from exosim.exo.params import SkelexParameters

__all__ = [
    "ChainState",
    "DeviceSetting",
    "SkelexChain",
    "check_setting_mm",
    "shoulder_axis_basis",
    "shoulder_axis_trunk",
]


@dataclasses.dataclass(frozen=True)
class DeviceSetting:
    """The two adjustments of the device.

    Attributes:
        bc_m: cable arm B_c, shoulder centre to cable attachment [m].
        ba_m: support arm B_a, shoulder centre to arm cuff [m].
    """

    bc_m: float
    ba_m: float

    def __post_init__(self) -> None:
        for name in ("bc_m", "ba_m"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise SettingError(f"{name} must be a positive length in m, got {value}.")

    @classmethod
    def from_mm(cls, bc_mm: float, ba_mm: float) -> DeviceSetting:
        """Setting from B_c and B_a in millimetres."""
        return cls(bc_m=bc_mm / 1000, ba_m=ba_mm / 1000)

    @property
    def label(self) -> str:
        """Human-readable 'B_c 35 mm, B_a 160 mm'."""
        return f"B_c {self.bc_m * 1000:g} mm, B_a {self.ba_m * 1000:g} mm"


def check_setting_mm(
    bc_mm: float,
    ba_mm: float,
    params: SkelexParameters,
    *,
    names: tuple[str, str] = ("B_c", "B_a"),
) -> DeviceSetting:
    """The setting of B_c and B_a [mm], refused unless both are inside the device's range.

    `names` are how the message names the two (e.g. with the options that gave them).

    Raises:
        SettingError: naming the value in mm and the range.
    """
    for name, value_mm, (lo, hi) in (
        (names[0], bc_mm, params.bc_range_m),
        (names[1], ba_mm, params.ba_range_m),
    ):
        if not lo * 1000 - 1e-9 <= value_mm <= hi * 1000 + 1e-9:
            raise SettingError(
                f"{name} = {value_mm:g} mm is outside the device's range "
                f"{lo * 1000:g}–{hi * 1000:g} mm; choose a value inside it."
            )
    return DeviceSetting.from_mm(bc_mm, ba_mm)


@dataclasses.dataclass(frozen=True)
class ChainState:
    """Static equilibrium of one side of the device at one shoulder angle.

    Attributes:
        shoulder_angle_rad: shoulder flexion [rad].
        support_force_N: F_a, on the arm, perpendicular to the arm link [N].
        support_torque_Nm: F_a·B_a about the shoulder centre [N·m].
        cable_force_N: cable tension F_c [N].
        spring_force_N: |F_s|, force between shoulder element and beam top, its
            out-of-plane part included [N].
        cable_slack: the cable is slack (all forces zero, frame unloaded).
        tip_deflection_m: distance of the beam top from its unloaded position [m].
        beam: the frame's shape, in the trunk frame (x anterior, y superior) [m].
        shoulder_centre_m: (2,) O_r in the trunk frame [m].
        cable_point_m: (2,) cable attachment on the shoulder element, trunk frame,
            its in-plane part [m].
        cable_point_lateral_m: the cable attachment's distance out of the frame's
            plane, along z [m]; 0 for the planar device.
        out_of_plane_force_N: z component of F_s, the force the shoulder element
            puts on the frame top across the frame's plane (not applied) [N].
        hinge_moment_Nm: (3,) moment about O_r of the cable and arm forces on the
            shoulder element, trunk frame; across the axis n, held by the hinge
            (not applied to the frame); zero for the planar device [N·m].
        unknowns: (n+3,) solver state (rotations, F_s in the base frame, F_c), the
            warm start for the neighbouring angle.
        status: Newton status (converged, iterations, residual).
    """

    shoulder_angle_rad: float
    support_force_N: float
    support_torque_Nm: float
    cable_force_N: float
    spring_force_N: float
    cable_slack: bool
    tip_deflection_m: float
    beam: BeamSolution
    shoulder_centre_m: np.ndarray
    cable_point_m: np.ndarray
    unknowns: np.ndarray
    status: NewtonStatus
    cable_point_lateral_m: float = 0.0
    out_of_plane_force_N: float = 0.0
    hinge_moment_Nm: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))


def _rotation(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


@dataclasses.dataclass(frozen=True)
class _SpatialArms:
    """Unit directions of the shoulder element at one angle, in the base frame, each
    as (in-plane part x + iy, z part)."""

    cable: tuple[complex, float]  # u_cable
    cable_tangent: tuple[complex, float]  # n × u_cable
    support: tuple[complex, float]  # ŵ = n × u_arm
    arm: tuple[complex, float]  # u_arm


def _stacked(
    shape: tuple[int, ...], r_beam: np.ndarray, r_force: np.ndarray, r_close: np.ndarray
) -> np.ndarray:
    """The chain's residual (..., n+3): beam rotations, force (x, y), closure."""
    n = shape[-1] - 3
    out = np.empty(shape)
    out[..., :n] = r_beam
    out[..., n] = r_force.real
    out[..., n + 1] = r_force.imag
    out[..., n + 2] = r_close
    return out


def shoulder_axis_trunk(inclination_rad: float, direction_rad: float) -> np.ndarray:
    """The shoulder element's unit axis n (3,) in the trunk frame (x anterior,
    y superior, z lateral)."""
    s = math.sin(inclination_rad)
    return np.array(
        [s * math.cos(direction_rad), s * math.sin(direction_rad), math.cos(inclination_rad)]
    )


def shoulder_axis_basis(params: SkelexParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shoulder element's axis n, its hanging direction u₀ (the trunk's downward
    direction projected on the plane normal to n) and n × u₀, unit vectors (3,) in the
    trunk frame; at θ the support arm points along cos θ·u₀ + sin θ·(n × u₀)."""
    n_axis = shoulder_axis_trunk(
        params.shoulder_axis_inclination_rad, params.shoulder_axis_direction_rad
    )
    down = np.array([0.0, -1.0, 0.0])
    u0 = down - (down @ n_axis) * n_axis
    hanging = u0 / np.linalg.norm(u0)
    return n_axis, hanging, _cross(n_axis, hanging)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


class SkelexChain:
    """The closed chain of one device side, solved angle by angle.

    Args:
        params: device parameters.
    """

    def __init__(self, params: SkelexParameters) -> None:
        self.params = params
        n = params.n_elements
        lengths = element_lengths_m(
            params.beam_length_m,
            n,
            clamped_base_m=params.clamped_base_m,
            clamped_top_m=params.clamped_top_m,
            last_element_shortening_m=params.last_element_shortening_m,
        )
        kinks = params.initial_curvature_per_m * (lengths[:-1] + lengths[1:]) / 2
        self.beam = CoRotationalBeam(
            params.beam_length_m,
            params.EI_Nm2,
            n,
            kinks,
            support=Support.OVERHANGING if params.overhanging else Support.CLAMPED,
            clamped_base_m=params.clamped_base_m,
            clamped_top_m=params.clamped_top_m,
            last_element_shortening_m=params.last_element_shortening_m,
        )
        self._base_angle = math.pi / 2 + params.base_tilt_rad
        self._from_trunk = complex(math.cos(-self._base_angle), math.sin(-self._base_angle))
        self._R_trunk_base = _rotation(self._base_angle)
        self._offset = complex(*params.shoulder_centre_in_top_frame_m)
        self._anchor = complex(*params.cable_anchor_in_base_frame_m)
        self._force_scale = params.EI_Nm2 / params.beam_length_m**2
        self._no_moment = np.zeros(())
        self._n = n
        self._unloaded = self.beam.shape(np.zeros(n), np.asarray(0j), self._offset)
        self.inclined = params.shoulder_axis_inclination_rad != 0.0
        """The shoulder axis is inclined (the spatial chain); else the planar one."""
        self._axis_trunk, self._hanging_trunk, self._across_trunk = shoulder_axis_basis(params)
        self._arms_cache: tuple[float, _SpatialArms | None] = (math.nan, None)

    # -- checks ---------------------------------------------------------------------

    def check_setting(self, setting: DeviceSetting) -> None:
        """Raise SettingError unless B_c and B_a are within the device's range."""
        check_setting_mm(setting.bc_m * 1000, setting.ba_m * 1000, self.params)

    def check_angles(self, angles_rad: np.ndarray) -> None:
        """Raise SettingError if a shoulder angle is outside the reachable range."""
        lo, hi = self.params.angle_range_rad
        angles = np.asarray(angles_rad, dtype=float)
        bad = angles[(angles < lo - 1e-9) | (angles > hi + 1e-9) | ~np.isfinite(angles)]
        if bad.size:
            raise SettingError(
                f"shoulder angle {math.degrees(bad[0]):g}° is outside the device's reachable "
                f"range {math.degrees(lo):g}°–{math.degrees(hi):g}°."
            )

    # -- geometry -------------------------------------------------------------------

    def _arm_directions(self, angle_rad: float) -> tuple[complex, complex]:
        """Unit cable-arm and support directions in the base frame (complex)."""
        u_arm = complex(math.sin(angle_rad), -math.cos(angle_rad)) * self._from_trunk
        u_cable = u_arm * complex(
            math.cos(self.params.v_angle_rad), math.sin(self.params.v_angle_rad)
        )
        return u_cable, 1j * u_arm

    def _to_base(self, v_trunk: np.ndarray) -> tuple[complex, float]:
        """A trunk-frame vector (3,) in the base frame, as (x + iy, z)."""
        return complex(v_trunk[0], v_trunk[1]) * self._from_trunk, float(v_trunk[2])

    def _spatial_arms(self, angle_rad: float) -> _SpatialArms:
        """The element's directions at shoulder angle θ: u_arm = R(n, θ)·u₀ and
        u_cable = R(n, θ + V)·u₀, with their tangents n × u."""
        if self._arms_cache[0] == angle_rad:
            return self._arms_cache[1]
        u0, across = self._hanging_trunk, self._across_trunk
        v = self.params.v_angle_rad
        arm = math.cos(angle_rad) * u0 + math.sin(angle_rad) * across
        cable = math.cos(angle_rad + v) * u0 + math.sin(angle_rad + v) * across
        n_axis = self._axis_trunk
        arms = _SpatialArms(
            cable=self._to_base(cable),
            cable_tangent=self._to_base(_cross(n_axis, cable)),
            support=self._to_base(_cross(n_axis, arm)),
            arm=self._to_base(arm),
        )
        self._arms_cache = (angle_rad, arms)
        return arms

    def _residual(
        self, x: np.ndarray, setting: DeviceSetting, angle_rad: float, cable_length_m: float
    ) -> np.ndarray:
        """Residual of the coupled system for states x (..., n+3), dimensionless."""
        if self.inclined:
            return self._residual_spatial(x, setting, angle_rad, cable_length_m)
        n = self._n
        dtheta, force, cable_force = x[..., :n], x[..., n] + 1j * x[..., n + 1], x[..., n + 2]
        r_beam, shape = self.beam.residual(dtheta, force, self._no_moment, self._offset)
        u_cable, u_support = self._arm_directions(angle_rad)
        to_anchor = self._anchor - (shape.load_point + setting.bc_m * u_cable)
        distance = np.abs(to_anchor)
        c_hat = to_anchor / distance
        torque = setting.bc_m * cable_force * (np.conj(u_cable) * c_hat).imag
        r_force = (
            force - cable_force * c_hat + (torque / setting.ba_m) * u_support
        ) / self._force_scale
        r_close = (distance - cable_length_m) / self.params.beam_length_m
        return _stacked(x.shape, r_beam, r_force, r_close)

    def _residual_spatial(
        self, x: np.ndarray, setting: DeviceSetting, angle_rad: float, cable_length_m: float
    ) -> np.ndarray:
        """_residual() with the inclined axis: cable and element balance in space."""
        n = self._n
        dtheta, force, cable_force = x[..., :n], x[..., n] + 1j * x[..., n + 1], x[..., n + 2]
        r_beam, shape = self.beam.residual(dtheta, force, self._no_moment, self._offset)
        arms = self._spatial_arms(angle_rad)
        (uc_xy, uc_z), (tc_xy, tc_z), (w_xy, _) = arms.cable, arms.cable_tangent, arms.support
        to_anchor = self._anchor - (shape.load_point + setting.bc_m * uc_xy)
        to_anchor_z = -setting.bc_m * uc_z
        distance = np.sqrt(to_anchor.real**2 + to_anchor.imag**2 + to_anchor_z**2)
        # (u_cable × ĉ)·n = ĉ·(n × u_cable)
        along = ((np.conj(tc_xy) * to_anchor).real + tc_z * to_anchor_z) / distance
        torque = setting.bc_m * cable_force * along
        r_force = (
            force - cable_force * to_anchor / distance + (torque / setting.ba_m) * w_xy
        ) / self._force_scale
        r_close = (distance - cable_length_m) / self.params.beam_length_m
        return _stacked(x.shape, r_beam, r_force, r_close)

    def _unloaded_distance(self, setting: DeviceSetting, angle_rad: float) -> float:
        """Cable-point-to-anchor distance with the frame unloaded [m]."""
        if self.inclined:
            (uc_xy, uc_z) = self._spatial_arms(angle_rad).cable
            in_plane = self._anchor - (complex(self._unloaded.load_point) + setting.bc_m * uc_xy)
            return math.hypot(in_plane.real, in_plane.imag, setting.bc_m * uc_z)
        u_cable, _ = self._arm_directions(angle_rad)
        return abs(self._anchor - (complex(self._unloaded.load_point) + setting.bc_m * u_cable))

    # -- solving --------------------------------------------------------------------

    def solve(
        self, setting: DeviceSetting, angle_rad: float, *, guess: np.ndarray | None = None
    ) -> ChainState:
        """Static equilibrium at one shoulder angle.

        Args:
            setting: B_c and B_a.
            angle_rad: shoulder flexion [rad].
            guess: (n+3,) warm start, usually the neighbouring angle's unknowns.

        Raises:
            SettingError: the setting or angle is outside the device's range.
            SolverError: the chain does not close, or only by bending the frame beyond
                its range (the message names angle and setting).
        """
        self.check_setting(setting)
        self.check_angles(np.array([angle_rad]))
        return self._solve_checked(setting, angle_rad, guess)

    def _solve_checked(
        self, setting: DeviceSetting, angle_rad: float, guess: np.ndarray | None
    ) -> ChainState:
        """solve() for a setting and angle already checked against the device's range."""
        length = self.params.cable_length_m
        free = self._unloaded_distance(setting, angle_rad)
        zero = np.zeros(self._n + 3)
        if free <= length:  # the cable is slack: nothing loads the frame
            status = NewtonStatus(True, 0, 0.0)
            return self._state(setting, angle_rad, zero, slack=True, status=status)

        def residual(x):
            return self._residual(x, setting, angle_rad, length)

        x, status = (zero, None) if guess is None else solve_newton(residual, guess)
        if status is None or not status.converged or x[-1] < 0.0:
            x, status = self._close_cable_gradually(setting, angle_rad, free)
        where = (
            f"the cable (L_c = {length * 1000:.1f} mm) cannot close at shoulder angle "
            f"{math.degrees(angle_rad):.1f}° with {setting.label}"
        )
        if not status.converged or x[-1] < 0.0:
            raise SolverError(
                f"{where}: no static equilibrium of the back frame (residual "
                f"{status.residual:.1e}); check the cable length and stiffness."
            )
        turn = float(np.max(np.abs(x[: self._n])))
        if turn > self.params.max_element_rotation_rad:
            raise SolverError(
                f"{where}: the back frame would have to bend beyond its range (an element "
                f"turns {math.degrees(turn):.1f}°, limit "
                f"{math.degrees(self.params.max_element_rotation_rad):g}°); check the cable "
                f"length and stiffness."
            )
        return self._state(setting, angle_rad, x, slack=False, status=status)

    def _close_cable_gradually(
        self, setting: DeviceSetting, angle_rad: float, free_length_m: float
    ) -> tuple[np.ndarray, NewtonStatus]:
        """Homotopy: shorten the cable from its unloaded span to L_c in steps."""
        target = self.params.cable_length_m

        def residual_at(fraction: float):
            length = free_length_m + fraction * (target - free_length_m)
            return lambda x: self._residual(x, setting, angle_rad, length)

        return solve_by_continuation(
            residual_at, np.zeros(self._n + 3), accept=lambda x: x[-1] >= 0.0
        )

    def sweep(self, setting: DeviceSetting, angles_rad: np.ndarray) -> list[ChainState]:
        """Equilibria over a sequence of angles, each warm-started from the last.

        Raises:
            SettingError: the setting or an angle is outside the device's range.
            SolverError: the chain does not close at some angle.
        """
        angles = np.asarray(angles_rad, dtype=float)
        self.check_setting(setting)
        self.check_angles(angles)
        states: list[ChainState] = []
        for angle in angles:
            guess = None
            if states and not states[-1].cable_slack:
                guess = states[-1].unknowns
                if len(states) > 1 and not states[-2].cable_slack:  # linear predictor
                    last, before = states[-1], states[-2]
                    step = last.shoulder_angle_rad - before.shoulder_angle_rad
                    ratio = (angle - last.shoulder_angle_rad) / step if step else 0.0
                    guess = last.unknowns + ratio * (last.unknowns - before.unknowns)
            states.append(self._solve_checked(setting, float(angle), guess))
        return states

    def _state(
        self,
        setting: DeviceSetting,
        angle_rad: float,
        x: np.ndarray,
        *,
        slack: bool,
        status: NewtonStatus,
    ) -> ChainState:
        n = self._n
        force, cable_force = complex(x[n], x[n + 1]), float(x[n + 2])
        beam_base = self.beam.solution(x[:n], force, self._offset, status)
        spatial = {}
        if self.inclined:
            cable_point, torque, spatial = self._spatial_loads(
                setting, angle_rad, complex(*beam_base.load_point_m), cable_force
            )
        else:
            u_cable, _ = self._arm_directions(angle_rad)
            cable_point = complex(*beam_base.load_point_m) + setting.bc_m * u_cable
            to_anchor = self._anchor - cable_point
            torque = (
                setting.bc_m * cable_force * (u_cable.conjugate() * to_anchor).imag / abs(to_anchor)
            )
        cable_point_xy = np.array([cable_point.real, cable_point.imag])
        R = self._R_trunk_base
        beam_trunk = dataclasses.replace(
            beam_base,
            nodes_m=beam_base.nodes_m @ R.T,
            node_angles_rad=beam_base.node_angles_rad + self._base_angle,
            outline_m=beam_base.outline_m @ R.T,
            tip_m=R @ beam_base.tip_m,
            tip_angle_rad=beam_base.tip_angle_rad + self._base_angle,
            load_point_m=R @ beam_base.load_point_m,
        )
        return ChainState(
            shoulder_angle_rad=angle_rad,
            support_force_N=torque / setting.ba_m,
            support_torque_Nm=torque,
            cable_force_N=cable_force,
            spring_force_N=math.hypot(abs(force), spatial.get("out_of_plane_force_N", 0.0))
            if spatial
            else abs(force),
            cable_slack=slack,
            tip_deflection_m=abs(complex(*beam_base.tip_m) - complex(self._unloaded.tip)),
            beam=beam_trunk,
            shoulder_centre_m=beam_trunk.load_point_m,
            cable_point_m=R @ cable_point_xy,
            unknowns=x,
            status=status,
            **spatial,
        )

    def _spatial_loads(
        self, setting: DeviceSetting, angle_rad: float, centre: complex, cable_force: float
    ) -> tuple[complex, float, dict]:
        """Cable point (in-plane part, base frame), support torque and the reported
        out-of-plane loads of the inclined chain at a solved state."""
        arms = self._spatial_arms(angle_rad)
        (uc_xy, uc_z), (tc_xy, tc_z) = arms.cable, arms.cable_tangent
        cable_point = centre + setting.bc_m * uc_xy
        to_anchor = self._anchor - cable_point
        to_anchor_z = -setting.bc_m * uc_z
        distance = math.hypot(to_anchor.real, to_anchor.imag, to_anchor_z)
        along = ((tc_xy.conjugate() * to_anchor).real + tc_z * to_anchor_z) / distance
        torque = setting.bc_m * cable_force * along
        support_force = torque / setting.ba_m

        def trunk(v: tuple[complex, float]) -> np.ndarray:
            xy = v[0] / self._from_trunk
            return np.array([xy.real, xy.imag, v[1]])

        c_hat = trunk((to_anchor / distance, to_anchor_z / distance))
        u_cable, u_arm, w_hat = trunk(arms.cable), trunk(arms.arm), trunk(arms.support)
        cable_pull = cable_force * c_hat
        hinge_moment = setting.bc_m * _cross(u_cable, cable_pull) - setting.ba_m * _cross(
            u_arm, support_force * w_hat
        )
        spring = cable_pull - support_force * w_hat
        return (
            cable_point,
            torque,
            {
                "cable_point_lateral_m": setting.bc_m * uc_z,
                "out_of_plane_force_N": float(spring[2]),
                "hinge_moment_Nm": hinge_moment,
            },
        )
