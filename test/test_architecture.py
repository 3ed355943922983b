"""docs/architecture.md against the tree: every product module named in its package's row,
each package's imports the rule test/test_layout.py holds the code to, the table of the
modules that import ROS equal to what the files import, the modules said to load no ROS on
import loading none (and those said to load it through ric_msgs_py loading it), every file
or folder of the project the page names existing, and "where a change goes" answering for
a robot, an environment, a task and a parameter."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

from conftest import ROOT
from test_layout import LAYERS, PACKAGES, import_targets, package_of

PAGE = ROOT / "docs" / "architecture.md"
TEXT = PAGE.read_text()
ROS_TOP = re.compile(r"rclpy|.*_(msgs|srvs|interfaces)")


@functools.cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text())


@functools.cache
def product_modules() -> dict[str, Path]:
    """{dotted name: file} of every module of the product's packages."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            out[".".join(f.relative_to(ROOT).with_suffix("").parts)] = f
    return out


def section(title: str) -> str:
    """The text of the page's ``## title`` section."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", TEXT, re.S | re.M)
    assert m, f"docs/architecture.md has no section '## {title}'"
    return m.group(1)


def table_rows(text: str) -> list[list[str]]:
    """The cells of every row of the Markdown tables in ``text`` (header and rule left out)."""
    rows = []
    for line in text.splitlines():
        if line.startswith("|") and not re.match(r"\|\s*-", line):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows[1:] if rows else rows


def ticked(cell: str) -> set[str]:
    return set(re.findall(r"`([^`]+)`", cell))


def folder_rows() -> dict[str, list[str]]:
    """{package folder (``ric_sim/``, ``ric_lab/bench/``): its row's cells}."""
    rows = table_rows(section("Folders, and who imports whom"))
    return {r[0].strip("`"): r for r in rows if r[0].startswith("`ric_")}


def test_every_product_module_is_named_in_its_packages_row():
    rows = folder_rows()
    missing = []
    for name, path in product_modules().items():
        if path.name == "__init__.py":
            continue  # the package itself: its row
        folder = str(path.parent.relative_to(ROOT)) + "/"
        assert folder in rows, f"no row for {folder} in docs/architecture.md"
        if path.stem not in ticked(rows[folder][1]):
            missing.append(name)
    assert missing == [], f"modules docs/architecture.md does not name: {missing}"


def test_each_packages_imports_are_the_layout_rule():
    rows = folder_rows()
    for pkg, allowed in LAYERS.items():
        stated = ticked(rows[pkg + "/"][2]) if rows[pkg + "/"][2] != "—" else set()
        assert stated == allowed, (pkg, stated, allowed)


def ros_imports(path: Path) -> set[str]:
    """The ROS packages a file imports, anywhere in it (lazy imports too)."""
    out = set()
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names = [node.module]
        else:
            continue
        out |= {n.split(".")[0] for n in names if ROS_TOP.fullmatch(n.split(".")[0])}
    return out


def test_the_table_of_ros_imports_is_what_the_files_import():
    stated = {
        r[0].strip("`"): ticked(r[1]) for r in table_rows(section("Which modules import ROS"))
    }
    actual = {}
    for path in product_modules().values():
        found = ros_imports(path)
        if found:
            actual[str(path.relative_to(ROOT))] = found
    assert stated == actual


def _module_level_imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The project modules importing ``name`` loads: its module-level imports (not those
    inside functions), each with the packages above it (their __init__ runs first)."""
    pkg = package_of(name, path)
    out: set[str] = set()

    def visit(body):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            targets = import_targets(node, pkg)
            if targets is None:  # a block run at import (if, try, a class body): its imports
                for field in ("body", "orelse", "handlers", "finalbody"):
                    visit(getattr(node, field, []) or [])
                continue
            for t in targets:
                parts = t.split(".")
                out.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))

    visit(_tree(path).body)
    parents = name.split(".")
    out.update(".".join(parents[:i]) for i in range(1, len(parents)))
    return {m for m in out if m in known and m != name}


def _loads_ros(name: str) -> bool:
    """Whether importing ``name`` loads a ROS package (through any project module)."""
    mods = {n.removesuffix(".__init__"): p for n, p in product_modules().items()}
    seen, todo = set(), [name]
    while todo:
        n = todo.pop()
        if n in seen:
            continue
        seen.add(n)
        tree = _tree(mods[n])
        for node in tree.body:  # module-level ROS imports only
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module]
                if isinstance(node, ast.ImportFrom) and not node.level and node.module
                else []
            )
            if any(ROS_TOP.fullmatch(x.split(".")[0]) for x in names):
                return True
        todo += _module_level_imports(n, mods[n], set(mods))
    return False


def _listed(lead: str) -> list[str]:
    m = re.search(rf"^\*\*{re.escape(lead)}\*\*(.*?)(?:\n\n|\Z)", TEXT, re.S | re.M)
    assert m, f"docs/architecture.md has no paragraph starting **{lead}**"
    return [
        t.removesuffix(".py").replace("/", ".") for t in re.findall(r"`([\w/]+\.py)`", m.group(1))
    ]


def test_the_modules_said_to_load_no_ros_load_none():
    listed = _listed("ROS-free on import:")
    assert len(listed) >= 10
    assert [m for m in listed if _loads_ros(m)] == []


def test_the_modules_said_to_load_ros_through_ric_msgs_py_do():
    listed = _listed("ROS loaded on import, through ric_msgs_py:")
    assert listed
    assert [m for m in listed if not _loads_ros(m)] == []
    # and none of them imports a ROS package itself: it comes through ric_msgs_py
    files = {n: p for n, p in product_modules().items()}
    assert [m for m in listed if ros_imports(files[m])] == []


def test_every_project_path_the_page_names_exists():
    roots = ("ric_", "config/", "docs/", "test/", "interfaces/")
    prose = re.sub(r"```.*?```", "", TEXT, flags=re.S)  # the drawing's fence is no tick
    named = {
        t
        for t in ticked(prose)
        if t.startswith(roots) and "/" in t and "<" not in t and " " not in t
    }
    assert len(named) > 20
    assert sorted(t for t in named if not (ROOT / t.split("::")[0]).exists()) == []


def test_where_a_change_goes_answers_for_a_robot_an_environment_a_task_a_parameter():
    rows = table_rows(section("Where a change goes"))
    firsts = " | ".join(r[0] for r in rows)
    for what in ("a robot", "an environment", "a task", "a parameter"):
        assert what in firsts, what
    for r in rows:  # each row says what to edit and what checks it
        assert len(r) == 3 and ticked(r[1]) and ticked(r[2]), r
