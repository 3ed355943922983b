"""Every row of the safety table (docs/safety.md) names tests, and every test it names
exists."""

import re

from conftest import ROOT


def test_each_row_of_the_safety_table_names_tests_that_exist():
    page = (ROOT / "docs" / "safety.md").read_text()
    table = page[page.index("| fault | what happens | tested by |") :]
    table = table[: table.index("\n\n")]
    rows = [r for r in table.splitlines() if r.startswith("| ") and not r.startswith("| fault ")]
    assert len(rows) >= 10
    for row in rows:
        named = re.findall(r"`(test_\w+\.py)::(test_\w+)`", row.rsplit("|", 2)[-2])
        assert named, f"a row names no test: {row[:60]}"
        for path, name in named:
            source = (ROOT / "test" / path).read_text()
            assert re.search(rf"^def {name}\(", source, re.M), f"{path}::{name} does not exist"
