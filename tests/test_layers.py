"""The layers of ARCHITECTURE.md: each package imports only the layers below it.

Every import in exosim/ counts, also those inside functions (the commands import lazily).
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "exosim"

LAYER = {
    "errors": 0,
    "files": 1,
    "processes": 1,
    "exo": 2,
    "model": 3,
    "mocap": 4,
    "dynamics": 4,
    "comparison": 5,
    "review": 6,
    "app": 7,
}
"""Rank of each top-level part of exosim; a part imports itself and lower ranks only
(mocap and dynamics, both rank 4, do not import each other)."""

NO_MUJOCO = ("exo",)
MUJOCO_PACKAGES = ("mujoco", "dm_control", "myo_sim")


def _part(path: Path) -> str:
    relative = path.relative_to(PACKAGE)
    return relative.parts[0].removesuffix(".py")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in a file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "exosim":  # from exosim import errors
                found += [(node.lineno, f"exosim.{alias.name}") for alias in node.names]
            else:
                found.append((node.lineno, node.module))
    return found


SOURCES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


def test_every_part_has_a_layer():
    parts = {_part(p) for p in SOURCES}
    assert parts <= set(LAYER), sorted(parts - set(LAYER))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path):
    part = _part(path)
    wrong = []
    for line, module in _imports(path):
        top = module.split(".")[0]
        if part in NO_MUJOCO and top in MUJOCO_PACKAGES:
            wrong.append(f"line {line}: {module} (exosim.{part} imports no MuJoCo)")
        if top != "exosim" or module == "exosim":
            continue
        target = module.split(".")[1]
        if target != part and LAYER.get(target, 99) >= LAYER[part]:
            wrong.append(f"line {line}: {module} (exosim.{target} is not below exosim.{part})")
    assert not wrong, "\n".join(wrong)
