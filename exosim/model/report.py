"""The model checked against the literature: deltoid moment arms, segment masses, ranges.

Segment masses are set beside de Leva's (1996) table, which chose them, and beside
MoBL-ARMS's, whose masses are used to check the gravity torques against OpenSim
(`exosim.model.mobl_inertia`).

`exosim model report` prints it; tests check it.
"""

from dataclasses import dataclass

import mujoco
import numpy as np

from exosim.model.human import HumanModel
from exosim.model.mobl_inertia import HAND_ROOT, load_mobl_segments
from exosim.model.myoarm import load_base_spec, quiet_mujoco
from exosim.model.scaling import applied_segment_factors, segment_masses_kg
from exosim.model.segments import body_segments, load_anthropometry, mass_group

DELTOIDS = ("DELT1", "DELT2", "DELT3")
ELEVATION_ANGLES_DEG = tuple(range(0, 151, 30))
PLANES_DEG = {"abduction": 0.0, "scaption": 30.0, "plane 60": 60.0, "flexion": 90.0}


def set_arm_pose(
    human: HumanModel,
    data: mujoco.MjData,
    side: str,
    *,
    elevation_rad: float,
    plane_rad: float,
    rotation_rad: float = 0.0,
) -> None:
    """Default pose with one arm's shoulder at the given angles [rad].

    Couplings are applied and the position stage (kinematics, tendons) is run.
    """
    model = human.model
    qpos = model.qpos0.copy()
    for joint, value in (
        ("shoulder_elv", elevation_rad),
        ("elv_angle", plane_rad),
        ("shoulder_rot", rotation_rad),
    ):
        qpos[model.jnt_qposadr[model.joint(f"{joint}_{side}").id]] = value
    data.qpos[:] = human.coupling.apply(qpos)
    mujoco.mj_fwdPosition(model, data)


def moment_arms_m(human: HumanModel, data: mujoco.MjData, coordinate: str) -> np.ndarray:
    """(nu,) moment arms −dL/dq about an independent `coordinate` at data's pose [m].

    Dependent (coupled) coordinates follow through the coupling Jacobian.
    """
    model = human.model
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    jac = human.coupling.jacobian(data.qpos)
    dof = model.jnt_dofadr[model.joint(coordinate).id]
    column = int(np.flatnonzero(human.coupling.independent_dofs == dof)[0])
    return -(moment @ jac[:, column])


def deltoid_moment_arms_mm(human: HumanModel, side: str = "r") -> dict[str, dict[str, list[float]]]:
    """Plane name -> muscle -> moment arm about elevation [mm] at ELEVATION_ANGLES_DEG."""
    data = mujoco.MjData(human.model)
    suffix = "" if side == "r" else "_l"
    index = [human.muscles.index(m + suffix) for m in DELTOIDS]
    table: dict[str, dict[str, list[float]]] = {}
    for plane, plane_deg in PLANES_DEG.items():
        rows = []
        for elevation_deg in ELEVATION_ANGLES_DEG:
            set_arm_pose(
                human,
                data,
                side,
                elevation_rad=np.deg2rad(elevation_deg),
                plane_rad=np.deg2rad(plane_deg),
            )
            rows.append(moment_arms_m(human, data, f"shoulder_elv_{side}")[index] * 1000.0)
        table[plane] = {m: [round(float(r[i]), 1) for r in rows] for i, m in enumerate(DELTOIDS)}
    return table


@dataclass(frozen=True)
class MassRow:
    """One de Leva segment: the model's mass, the table's and myo-sim's as shipped [kg]."""

    segment: str
    model_kg: float
    de_leva_kg: float
    myo_sim_kg: float


def segment_mass_rows(human: HumanModel) -> list[MassRow]:
    model = human.model
    expected = segment_masses_kg(model, human.options.subject)
    with quiet_mujoco():
        shipped = load_base_spec().compile()
    totals: dict[str, list[float]] = {}
    for body, segment in body_segments(model).items():
        row = totals.setdefault(mass_group(body, segment), [0.0, 0.0, 0.0])
        row[0] += float(model.body(body).mass[0])
        row[1] += expected[body]
        if mujoco.mj_name2id(shipped, mujoco.mjtObj.mjOBJ_BODY, body) >= 0:  # not a path's
            row[2] += float(shipped.body(body).mass[0])
    return [
        MassRow(group, round(m, 3), round(e, 3), round(s, 3)) for group, (m, e, s) in totals.items()
    ]


@dataclass(frozen=True)
class MoblMassRow:
    """One MoBL-ARMS body of the right arm: the model's mass and MoBL-ARMS's [kg].

    The hand is every body from the wrist down (MoBL-ARMS's proximal row and hand).
    """

    segment: str
    model_kg: float
    mobl_arms_kg: float


MOBL_HAND_PARTS = ("proximal_row", "hand")


def mobl_mass_rows(human: HumanModel) -> list[MoblMassRow]:
    """The right arm's and girdle's masses beside MoBL-ARMS's, proximal to distal."""
    model = human.model
    segments = body_segments(model)
    rows, hand_kg = [], 0.0
    for segment in load_mobl_segments():
        if segment.name in MOBL_HAND_PARTS:
            hand_kg += segment.mass_kg
        elif segment.mass_kg >= 0.01:  # phantom bodies of 0.1 g are left out
            model_kg = float(model.body(segment.body).mass[0])
            rows.append(MoblMassRow(segment.name, round(model_kg, 3), round(segment.mass_kg, 3)))
    model_hand_kg = sum(float(model.body(b).mass[0]) for b, s in segments.items() if s == "hand_r")
    rows.append(MoblMassRow("hand", round(model_hand_kg, 3), round(hand_kg, 3)))
    return rows


def hand_com_from_wrist_mm(human: HumanModel) -> dict[str, float]:
    """Distance of the right hand's centre of mass from the wrist centre [mm], model and
    MoBL-ARMS (at its own size); the wrist centre is the lunate's origin."""
    model = human.model
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    wrist = model.body(HAND_ROOT).id
    hand = [model.body(b).id for b, s in body_segments(model).items() if s == "hand_r"]
    com = (data.xipos[hand] * model.body_mass[hand, None]).sum(0) / model.body_mass[hand].sum()
    mobl = {s.name: s for s in load_mobl_segments()}["hand"]
    hand_frame_m = model.body(mobl.body).pos / applied_segment_factors(model)["hand_r"]
    return {
        "model": round(float(np.linalg.norm(com - data.xpos[wrist])) * 1e3, 1),
        "mobl_arms": round(float(np.linalg.norm(hand_frame_m + mobl.com_m)) * 1e3, 1),
    }


def centre_of_mass_fractions(human: HumanModel, side: str = "r") -> dict[str, dict[str, float]]:
    """Upper arm and forearm centre of mass along the segment, model and de Leva [fraction]."""
    model = human.model
    suffix = "_r" if side == "r" else "_l"
    table = load_anthropometry(human.options.subject.sex).com_fraction
    data = mujoco.MjData(model)
    data.qpos[:] = human.default_qpos()
    mujoco.mj_kinematics(model, data)
    segments = body_segments(model)
    out = {}
    for segment, body, distal in (("upper_arm", "humerus", "ulna"), ("forearm", "ulna", "lunate")):
        ids = [model.body(b).id for b, s in segments.items() if s == f"{segment}{suffix}"]
        com = (data.xipos[ids] * model.body_mass[ids, None]).sum(0) / model.body_mass[ids].sum()
        start = data.xpos[model.body(f"{body}{suffix}").id]
        end = data.xpos[model.body(f"{distal}{suffix}").id]
        axis = end - start
        out[segment] = {
            "model": round(float((com - start) @ axis / (axis @ axis)), 4),
            "de_leva": table[segment],
        }
    return out


def joint_ranges_deg(human: HumanModel) -> dict[str, list[float]]:
    """Independent hinge joint -> [lower, upper] limit [deg]."""
    model = human.model
    out = {}
    for dof in human.coupling.independent_dofs:
        joint = model.dof_jntid[dof]
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE:
            out[model.joint(joint).name] = [
                round(float(x), 1) for x in np.rad2deg(model.jnt_range[joint])
            ]
    return out


def model_report(human: HumanModel) -> dict:
    """The whole report as plain data (moment arms in mm, masses in kg, ranges in deg)."""
    model = human.model
    subject = human.options.subject
    return {
        "subject": {"height_m": subject.height_m, "mass_kg": subject.mass_kg, "sex": subject.sex},
        "sizes": {
            "nq": model.nq,
            "nv": model.nv,
            "muscles": model.nu,
            "independent_dofs": int(human.coupling.independent_dofs.size),
        },
        "deltoid_moment_arms_mm": {
            "elevation_deg": list(ELEVATION_ANGLES_DEG),
            **deltoid_moment_arms_mm(human),
        },
        "segment_masses_kg": {
            r.segment: {"model": r.model_kg, "de_leva": r.de_leva_kg, "myo_sim": r.myo_sim_kg}
            for r in segment_mass_rows(human)
        },
        "total_mass_kg": round(float(model.body_subtreemass[0]), 3),
        "mobl_arms_masses_kg": {
            r.segment: {"model": r.model_kg, "mobl_arms": r.mobl_arms_kg}
            for r in mobl_mass_rows(human)
        },
        "hand_com_from_wrist_mm": hand_com_from_wrist_mm(human),
        "centre_of_mass_fraction": centre_of_mass_fractions(human),
        "joint_ranges_deg": joint_ranges_deg(human),
    }


def report_lines(report: dict) -> list[str]:
    """The report as text lines for the terminal."""
    s = report["subject"]
    sizes = report["sizes"]
    lines = [
        f"exosim human model: {s['sex']}, {s['height_m']} m, {s['mass_kg']} kg; "
        f"{sizes['muscles']} muscles, {sizes['independent_dofs']} independent dofs"
    ]
    arms = report["deltoid_moment_arms_mm"]
    lines.append("")
    lines.append(
        "Deltoid moment arms about shoulder elevation [mm], right arm, elevation "
        + " ".join(f"{a:>5}" for a in arms["elevation_deg"])
    )
    for plane in PLANES_DEG:
        for muscle in DELTOIDS:
            lines.append(
                f"  {plane:<10} {muscle:<6} " + " ".join(f"{v:5.1f}" for v in arms[plane][muscle])
            )
    lines.append("")
    lines.append(f"Segment masses [kg] (de Leva 1996): total {report['total_mass_kg']}")
    for segment, row in report["segment_masses_kg"].items():
        lines.append(
            f"  {segment:<12} model {row['model']:7.3f}   de Leva {row['de_leva']:7.3f}   "
            f"myo-sim as shipped {row['myo_sim']:7.3f}"
        )
    for segment, row in report["centre_of_mass_fraction"].items():
        lines.append(
            f"  {segment} centre of mass at {row['model']:.3f} of its length (de Leva "
            f"{row['de_leva']:.3f})"
        )
    lines.append("")
    lines.append(
        "Right arm beside MoBL-ARMS [kg] (its masses serve the gravity-torque check against "
        "OpenSim)"
    )
    for segment, row in report["mobl_arms_masses_kg"].items():
        lines.append(
            f"  {segment:<12} model {row['model']:7.3f}   MoBL-ARMS {row['mobl_arms']:7.3f}"
        )
    com = report["hand_com_from_wrist_mm"]
    lines.append(
        f"  hand centre of mass {com['model']:.1f} mm from the wrist centre (MoBL-ARMS "
        f"{com['mobl_arms']:.1f})"
    )
    lines.append("")
    lines.append("Joint ranges [deg]")
    for joint, (lo, hi) in report["joint_ranges_deg"].items():
        lines.append(f"  {joint:<18} {lo:7.1f} {hi:7.1f}")
    return lines
