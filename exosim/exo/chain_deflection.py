"""The paper's deflection error (its eq. 12): the hinge chain and the AnyBody model's
single revolute joint against the co-rotational beam, setting by setting and angle by
angle (exosim.exo.chain_fit fits both)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from exosim.exo.chain import HingeChain
from exosim.exo.chain_fit import SINGLE_REVOLUTE_ARC_M, device_loads, fit_hinge_chain, pose_errors
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.profile import DEFAULT_ANGLES_DEG
from exosim.exo.skelex import DeviceSetting

__all__ = ["DeflectionErrorRow", "DeflectionErrorTable", "deflection_error_table"]


@dataclasses.dataclass(frozen=True)
class DeflectionErrorRow:
    """One setting and angle of the deflection comparison, % of beam length.

    The *_error_pct follow the paper's eq. 12: (model deflection − beam deflection)
    / beam length · 100, a deflection being the top's distance from its place at the
    setting's least deformed angle. The *_tip_error_pct are the distance between
    the model's and the beam's top / beam length · 100, which eq. 12 does not see
    (it compares distances, not directions).
    """

    bc_mm: float
    ba_mm: float
    angle_deg: float
    chain_error_pct: float
    single_revolute_error_pct: float
    chain_tip_error_pct: float
    single_revolute_tip_error_pct: float


@dataclasses.dataclass(frozen=True)
class DeflectionErrorTable:
    """The chain and the paper's single revolute joint against the beam.

    Attributes:
        rows: one per setting and angle, settings outer.
        n_links: links of the chain.
        reference_angle_deg: ((bc_mm, ba_mm), angle) the least deformed angle per
            setting, the deflections' reference.
    """

    rows: tuple[DeflectionErrorRow, ...]
    n_links: int
    reference_angle_deg: tuple[tuple[tuple[float, float], float], ...]

    def _max_by_bc(self, field: str) -> dict[float, float]:
        out: dict[float, float] = {}
        for row in self.rows:
            out[row.bc_mm] = max(out.get(row.bc_mm, 0.0), abs(getattr(row, field)))
        return out

    @property
    def chain_error_pct_max(self) -> dict[float, float]:
        """Largest |eq. 12 error| of the chain per B_c [mm], % of beam length."""
        return self._max_by_bc("chain_error_pct")

    @property
    def single_revolute_error_pct_max(self) -> dict[float, float]:
        """Largest |eq. 12 error| of the single revolute per B_c [mm], % of beam length."""
        return self._max_by_bc("single_revolute_error_pct")

    @property
    def chain_tip_error_pct_max(self) -> dict[float, float]:
        """Largest tip position error of the chain per B_c [mm], % of beam length."""
        return self._max_by_bc("chain_tip_error_pct")

    @property
    def single_revolute_tip_error_pct_max(self) -> dict[float, float]:
        """Largest tip position error of the single revolute per B_c [mm], % of beam length."""
        return self._max_by_bc("single_revolute_tip_error_pct")


def deflection_error_table(
    params: SkelexParameters | None = None,
    *,
    chain: HingeChain | None = None,
    single_revolute: HingeChain | None = None,
    settings: Sequence[DeviceSetting] | None = None,
    angles_deg: npt.ArrayLike = DEFAULT_ANGLES_DEG,
) -> DeflectionErrorTable:
    """The paper's eq. 12 deflection error of the chain and of one revolute, side by side.

    Args:
        params: device parameters; the project's calibrated Skelex 360 by default.
        chain: the hinge chain; fit_hinge_chain(params) by default.
        single_revolute: the one-joint frame; fit_hinge_chain(params, n_links=1,
            hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,)) by default.
        settings: settings compared; every B_c level at both B_a ends by default (the
            middle levels are not in the default fit).
        angles_deg: (A,) shoulder angles [deg]; each setting's deflections are measured
            from its least deformed angle among these.
    """
    params = params if params is not None else load_parameters()
    if chain is None:
        chain, _ = fit_hinge_chain(params)
    if single_revolute is None:
        single_revolute, _ = fit_hinge_chain(
            params, n_links=1, hinge_arc_m=(SINGLE_REVOLUTE_ARC_M,)
        )
    if settings is None:
        settings = [DeviceSetting(bc, ba) for bc in params.bc_levels_m for ba in params.ba_range_m]
    loads = device_loads(params, settings=settings, angles_deg=angles_deg)
    length = loads.beam_length_m
    picks = np.arange(len(loads.settings))
    reference = loads.reference_index

    def deflection(tip: np.ndarray) -> np.ndarray:  # (S, A) distance from the reference
        return np.linalg.norm(tip - tip[picks, reference][:, None], axis=-1)

    beam_deflection = deflection(loads.beam_tip_m)
    errors = {}
    for name, model in (("chain", chain), ("single_revolute", single_revolute)):
        position, _, eq = pose_errors(model, loads)
        errors[name] = 100 * (deflection(eq.tip_m) - beam_deflection) / length
        errors[name + "_tip"] = 100 * position / length
    rows = tuple(
        DeflectionErrorRow(
            bc_mm=round(setting.bc_m * 1000, 9),
            ba_mm=round(setting.ba_m * 1000, 9),
            angle_deg=float(angle),
            chain_error_pct=float(errors["chain"][s, a]),
            single_revolute_error_pct=float(errors["single_revolute"][s, a]),
            chain_tip_error_pct=float(errors["chain_tip"][s, a]),
            single_revolute_tip_error_pct=float(errors["single_revolute_tip"][s, a]),
        )
        for s, setting in enumerate(loads.settings)
        for a, angle in enumerate(loads.angles_deg)
    )
    references = tuple(
        (
            (round(setting.bc_m * 1000, 9), round(setting.ba_m * 1000, 9)),
            float(loads.angles_deg[reference[s]]),
        )
        for s, setting in enumerate(loads.settings)
    )
    return DeflectionErrorTable(rows=rows, n_links=chain.n_links, reference_angle_deg=references)
