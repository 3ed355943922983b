"""The benchmark lab (ric_lab/) stays out of the installed package: pyproject's packages list
every package folder of the product and none of the lab's; ``ric bench`` runs it from a
source checkout even when nothing on the path names the lab, and where the product stands
alone (as a wheel installs it) says the lab is missing and exits 2."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib

from conftest import ROOT
from test_layout import PACKAGES

PRODUCT = [p for p in PACKAGES if p != "ric_lab"]


def _ric(argv: list[str], path_dir, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """``python -m ric_bringup.cli ARGV`` in ``path_dir`` with only that folder on the
    path (the test's own PYTHONPATH, which may name the checkout, left out)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(path_dir)
    return subprocess.run(
        [sys.executable, "-m", "ric_bringup.cli", *argv],
        cwd=path_dir,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_the_installed_packages_are_the_products_folders_and_not_the_lab():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(project["tool"]["setuptools"]["packages"])
    on_disk = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for pkg in PRODUCT
        for init in (ROOT / pkg).rglob("__init__.py")
    }
    assert listed == on_disk
    assert not [p for p in listed if p.split(".")[0] == "ric_lab"]
    assert (ROOT / "ric_lab" / "cli.py").is_file()


def test_ric_bench_finds_the_lab_of_the_checkout_its_package_comes_from(tmp_path):
    # the product's packages linked from the checkout, the lab not: only the package's
    # own place (the checkout, through the links) leads to it
    for pkg in PRODUCT:
        (tmp_path / pkg).symlink_to(ROOT / pkg)
    done = _ric(["bench", "--help"], tmp_path)
    assert done.returncode == 0, done.stderr
    for bench in ("figures", "law", "loop", "realtime", "recording", "study-driver", "world"):
        assert bench in done.stdout


def test_ric_bench_without_the_lab_says_so_and_exits_2(tmp_path):
    # the product's packages as a wheel installs them: copies, no checkout around them
    for pkg in PRODUCT:
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    done = _ric(["bench", "law"], tmp_path)
    assert done.returncode == 2
    assert "ric_lab" in done.stderr and "source checkout" in done.stderr
    assert "Traceback" not in done.stderr
    # the rest of the command is there
    listed = _ric(["--help"], tmp_path)
    assert listed.returncode == 0 and "bench" in listed.stdout
