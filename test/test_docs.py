"""The README documents the parameters as the code declares them."""

from conftest import ROOT
from ric_bringup.docs import parameter_table


def test_readme_parameter_table_is_current():
    readme = (ROOT / "README.md").read_text()
    assert parameter_table() in readme, "README's parameter table is stale: paste `ric params`"


def test_readme_shows_the_commands_ci_runs():
    readme = (ROOT / "README.md").read_text()
    assert "make test" in readme and "make demo" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci
