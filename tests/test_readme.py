"""The README's examples run: its fault-injection test passes as a user's test file would
(in an inline pytest run, the package's plugin active through its entry point)."""

from __future__ import annotations

import re
from pathlib import Path

pytest_plugins = ["pytester"]

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_example(marker: str) -> str:
    """The fenced Python block right after ``<!-- marker -->`` in the README."""
    found = re.search(rf"<!-- {re.escape(marker)} -->\s*```python\n(.*?)```", README.read_text(), re.S)
    assert found is not None, f"README.md has no python block after <!-- {marker} -->"
    return found[1]


def test_the_readme_fault_injection_example_passes(pytester):
    pytester.makepyfile(test_users_faults=readme_example("fault-injection-example"))
    result = pytester.runpytest("-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)
