"""The documentation shows the parameters as the code declares them, and the README the
commands CI runs."""

from conftest import ROOT

from ric_bringup.docs import parameter_table


def test_the_parameter_table_is_current():
    page = (ROOT / "docs" / "ros2.md").read_text()
    assert parameter_table() in page, (
        "docs/ros2.md's parameter table is stale: ric params --update docs/ros2.md"
    )


def test_readme_shows_the_commands_ci_runs():
    readme = (ROOT / "README.md").read_text()
    assert "make test" in readme and "make demo" in readme
    ci = (ROOT / ".ci" / "run").read_text()
    assert "make test" in ci
