"""Writing the scaled human model as a self-contained MJCF file with its assets.

MuJoCo's XML writer prints numbers with six significant digits. That is enough for
positions (a micrometre) but not for inertias: a body whose principal moments lie on
the triangle bound (A + B = C, a flat mass distribution such as myo-sim's lumbar5)
can round to A + B < C, which the compiler rejects. The inertial elements are
therefore rewritten from the compiled model at full precision, so the exported model
has exactly the masses and inertias exosim computes with.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
from myo_sim.build.compose import sanitize_spec_xml

from exosim.errors import ModelError
from exosim.model.human import HumanOptions, build_human_spec
from exosim.model.muscle_paths import PATH_ELEMENT_MARK
from exosim.model.myoarm import quiet_mujoco

__all__ = [
    "assets_dir_for",
    "check_xml_path",
    "copy_assets",
    "export_human",
    "write_full_precision_inertials",
    "write_spec_xml",
]


def assets_dir_for(out_xml: Path) -> Path:
    """The folder the meshes and textures of `out_xml` are written to (``NAME_assets``)."""
    return out_xml.with_name(out_xml.stem + "_assets")


def export_human(out_xml: Path, options: HumanOptions | None = None) -> mujoco.MjModel:
    """Write the scaled human model to `out_xml` and its assets beside it.

    Returns the model compiled from the written file. Nothing is left half-written:
    the assets and the XML are written to temporary names and renamed at the end.

    Raises:
        ModelError: if the output folder does not exist or the file does not reload.
    """
    out_xml = check_xml_path(out_xml)
    spec, _ = build_human_spec(options or HumanOptions())
    with quiet_mujoco():
        compiled = spec.compile()
    return write_spec_xml(out_xml, spec, compiled)


def check_xml_path(out_xml: Path | str) -> Path:
    """`out_xml` as a Path, refused unless it ends in .xml in a folder that exists.

    Raises:
        ModelError: naming what is wrong.
    """
    out_xml = Path(out_xml)
    if out_xml.suffix.lower() != ".xml":
        raise ModelError(
            f"{out_xml} does not end in .xml; give an MJCF file name such as human.xml"
        )
    if out_xml.is_dir():
        raise ModelError(f"{out_xml} is a folder; give an MJCF file name such as human.xml")
    ancestor = next((p for p in out_xml.absolute().parents if p.exists()), None)
    if ancestor is not None and not ancestor.is_dir():
        raise ModelError(
            f"cannot write {out_xml}: {ancestor} is a file, not a folder; choose a path in a folder"
        )
    if not out_xml.parent.is_dir():
        raise ModelError(f"the folder {out_xml.parent} does not exist; create it first")
    return out_xml


def write_spec_xml(out_xml: Path, spec: mujoco.MjSpec, compiled: mujoco.MjModel) -> mujoco.MjModel:
    """Write `spec` (compiled as `compiled`) to `out_xml` with its assets; reload it.

    Raises:
        ModelError: the written file does not compile.
    """
    with quiet_mujoco():
        xml = spec.to_xml()
    assets = assets_dir_for(out_xml)
    root = ET.fromstring(sanitize_spec_xml(xml, asset_dir=assets.name))
    write_full_precision_inertials(root, compiled)
    write_full_precision_paths(root, compiled)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=out_xml.parent))
    try:
        copy_assets(root, Path(spec.meshdir), staging / assets.name)
        staged_xml = staging / out_xml.name
        staged_xml.write_text(ET.tostring(root, encoding="unicode") + "\n")
        try:
            with quiet_mujoco():
                reloaded = mujoco.MjModel.from_xml_path(str(staged_xml))
        except ValueError as exc:
            raise ModelError(f"the exported model does not compile: {exc}") from None
        if assets.exists():
            shutil.rmtree(assets)
        os.replace(staging / assets.name, assets)
        os.replace(staged_xml, out_xml)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return reloaded


def write_full_precision_inertials(root: ET.Element, model: mujoco.MjModel) -> None:
    """Replace every named body's <inertial> by the compiled model's, at 17 digits."""
    for element in root.iter("body"):
        name = element.get("name")
        if name is None:
            continue
        body = model.body(name).id
        inertial = element.find("inertial")
        if inertial is None:
            inertial = ET.Element("inertial")
            element.insert(0, inertial)
        inertial.attrib.clear()
        inertial.set("pos", _numbers(model.body_ipos[body]))
        inertial.set("quat", _numbers(model.body_iquat[body]))
        inertial.set("mass", _numbers([model.body_mass[body]]))
        inertial.set("diaginertia", _numbers(model.body_inertia[body]))


def write_full_precision_paths(root: ET.Element, model: mujoco.MjModel) -> None:
    """Write the fitted muscle paths' sites, wrap geoms and moving sites (their bodies,
    slide axes and couplings) at 17 digits.

    A wrap can sit so near a tangency that MuJoCo's six-digit output moves a moment arm
    by centimetres at a pose; at full precision the file is the model.
    """
    for element in root.iter("body"):
        name = element.get("name") or ""
        if PATH_ELEMENT_MARK in name:
            element.set("pos", _numbers(model.body_pos[model.body(name).id]))
    for element in root.iter("joint"):  # a body's joints, and the equalities' couplings
        name = element.get("name") or ""
        if PATH_ELEMENT_MARK not in name:
            continue
        if element.get("joint1") is None:
            element.set("axis", _numbers(model.jnt_axis[model.joint(name).id]))
        else:
            element.set("polycoef", _numbers(model.eq_data[model.equality(name).id][:5]))
    for element in root.iter("site"):
        name = element.get("name") or ""
        if PATH_ELEMENT_MARK in name:
            element.set("pos", _numbers(model.site_pos[model.site(name).id]))
    for element in root.iter("geom"):
        name = element.get("name") or ""
        if PATH_ELEMENT_MARK in name:
            geom = model.geom(name).id
            size = model.geom_size[geom][: 1 if element.get("type") == "sphere" else 2]
            element.set("pos", _numbers(model.geom_pos[geom]))
            element.set("quat", _numbers(model.geom_quat[geom]))
            element.set("size", _numbers(size))


def _numbers(values: np.ndarray | list[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def copy_assets(root: ET.Element, source_dir: Path, target_dir: Path) -> None:
    """Copy every file a mesh or texture refers to, keeping its relative path."""
    for element in [*root.iter("mesh"), *root.iter("texture")]:
        relative = element.get("file")
        if relative is None:
            continue
        target = target_dir / relative
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source_dir / relative, target)
