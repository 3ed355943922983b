"""The layout holds: no import circles between the project's modules, no import running
back up the packages' floors (:data:`LAYERS`, the rule docs/architecture.md states and
test/test_architecture.py holds it to), rclpy only in the node modules of ric_controller,
ric_sim and ric_state_publisher (the law, the world and the state publisher's core are
plain Python), and the guide's Python example of the law (docs/guide.md, "From Python")
runs as printed."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from conftest import ROOT

PACKAGES = (
    "ric_controller",
    "ric_sim",
    "ric_msgs_py",
    "ric_bringup",
    "ric_state_publisher",
    "ric_lab",
)
# What each package may import of the others: the floors (ric_msgs_py at the bottom, the
# two nodes' packages and the state publisher on it, ric_bringup on top of them all, and
# the benchmark lab of the source checkout above the product: nothing imports it).
LAYERS = {
    "ric_msgs_py": set(),
    "ric_controller": {"ric_msgs_py"},
    "ric_sim": {"ric_msgs_py"},
    "ric_state_publisher": {"ric_msgs_py"},
    "ric_bringup": {"ric_msgs_py", "ric_controller", "ric_sim", "ric_state_publisher"},
    "ric_lab": {"ric_msgs_py", "ric_controller", "ric_sim", "ric_state_publisher", "ric_bringup"},
}
# ric_bringup's zones, bottom to top (docs/architecture.md): a zone imports only the zones
# below it and the modules at the package's top that they all share; those import no zone.
ZONES = ("record", "running", "analysis", "studies")
SHARED = {"ric_bringup.config", "ric_bringup.errors", "ric_bringup.paths"}
# The only modules outside ric_msgs_py and ric_bringup that may import rclpy.
RCLPY_NODES = {"ric_controller.node", "ric_sim.node", "ric_state_publisher.node"}


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = f
    return out


def import_targets(node: ast.AST, pkg: str) -> list[str] | None:
    """The dotted names an import statement ``node`` of a module of package ``pkg`` names
    (``from a import b``: ``a`` and ``a.b``, relative ones made absolute); None for a node
    that is no import."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            parts = pkg.split(".")
            base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
        return [base] + [f"{base}.{a.name}" for a in node.names]
    return None


def package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rsplit(".", 1)[0]


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Project modules that ``name`` imports anywhere in its file (lazy imports too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets = import_targets(node, package_of(name, path)) or []
        out |= {t for t in targets if t in known and t != name}
    return out


def test_no_import_circles():
    mods = modules()
    graph = {n: imports(n, p, set(mods)) for n, p in mods.items()}
    # a package's __init__ re-exporting its own modules is not a circle of the design
    graph = {
        n: {d for d in deps if not (n.startswith(d + ".") and d in PACKAGES)}
        for n, deps in graph.items()
    }
    state: dict[str, int] = {}
    cycles = []

    def visit(n, path):
        state[n] = 1
        for d in graph[n]:
            if state.get(d) == 1:
                cycles.append(path[path.index(d) :] + [d] if d in path else [n, d])
            elif d not in state:
                visit(d, path + [d])
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n, [n])
    assert cycles == []


def test_no_import_runs_back_up_the_floors():
    mods = modules()
    upward = sorted(
        (name, dep)
        for name, path in mods.items()
        for dep in imports(name, path, set(mods))
        if dep.split(".")[0] != name.split(".")[0]
        and dep.split(".")[0] not in LAYERS[name.split(".")[0]]
    )
    assert upward == []


def zone_of(name: str) -> int | None:
    """The floor of ``name``'s zone in :data:`ZONES` (None: not in a zone of ric_bringup)."""
    parts = name.split(".")
    if parts[0] == "ric_bringup" and len(parts) >= 2 and parts[1] in ZONES:
        return ZONES.index(parts[1])
    return None


def test_no_import_runs_back_up_ric_bringups_zones():
    mods = modules()
    upward = []
    for name, path in mods.items():
        floor = zone_of(name)
        if floor is None and name not in SHARED:
            continue  # the command, the package's API, the docs generator: above the zones
        for dep in imports(name, path, set(mods)):
            if not dep.startswith("ric_bringup") or dep in SHARED:
                continue
            if floor is None or zone_of(dep) is None or zone_of(dep) > floor:
                upward.append((name, dep))
    assert sorted(upward) == []


def test_rclpy_only_in_the_node_modules():
    # the contract, the orchestrator, the lab's ping-pong and two-host probe
    allowed_prefixes = ("ric_msgs_py", "ric_bringup", "ric_lab")
    # not node_params, node_diagnostics: the nodes' tables and reports are plain Python
    offenders = []
    for name, path in modules().items():
        if name.startswith(allowed_prefixes) or name in RCLPY_NODES:
            continue
        text = path.read_text()
        if re.search(r"^\s*(import rclpy|from rclpy)", text, re.M):
            offenders.append(name)
    assert offenders == []


def python_blocks(md: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", md.read_text(), re.S)


# The law example of docs/guide.md ("From Python"). Its presence is a test of its own: with
# the block gone, an empty parametrisation would skip the test below rather than fail it.
GUIDE = ROOT / "docs" / "guide.md"
LAW_BLOCKS = [b for b in python_blocks(GUIDE) if "compute_torque" in b]


def test_the_guide_shows_the_law_example():
    assert len(LAW_BLOCKS) == 1


@pytest.mark.parametrize("block", LAW_BLOCKS)
def test_the_guides_law_example_runs_as_printed(block, monkeypatch):
    monkeypatch.chdir(ROOT)
    scope: dict = {}
    exec(compile(block, "docs/guide.md", "exec"), scope)
    parts = scope["parts"]
    assert parts.tau.shape == (4,) and (abs(parts.tau) < 1e3).all()
