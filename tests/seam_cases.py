"""What the seam property tests (tests/test_seams_*.py) share: hypothesis settings in the style of
tests/test_properties.py, and the count of the cases tried per input, printed at the end of a
module (visible with `pytest -s`, and in the terminal summary)."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, event, settings
from hypothesis.control import currently_in_test_context

#: ARM_ENVS_HYPOTHESIS_EXAMPLES=N: N examples per test, freshly drawn (else derandomized, for CI).
EXAMPLES_OVERRIDE = os.environ.get("ARM_ENVS_HYPOTHESIS_EXAMPLES")


def examples(default: int) -> settings:
    """Hypothesis settings: `default` examples (sized for a few seconds), or the override."""
    count = int(EXAMPLES_OVERRIDE) if EXAMPLES_OVERRIDE else default
    return settings(
        max_examples=count,
        deadline=None,
        derandomize=EXAMPLES_OVERRIDE is None,
        database=None,
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.function_scoped_fixture,
        ],
    )


class CaseCounts(Counter[tuple[str, str]]):
    """(input, outcome) -> cases: what a module's property tests tried and how each ended."""

    def __init__(self, title: str) -> None:
        super().__init__()
        self.title = title

    def record(self, input_name: str, outcome: str) -> None:
        self[(input_name, outcome)] += 1
        if currently_in_test_context():
            event(f"{input_name}: {outcome}")

    def lines(self) -> list[str]:
        lines = [self.title]
        for name in sorted({name for name, _ in self}):
            outcomes = {outcome: n for (key, outcome), n in self.items() if key == name}
            lines.append(f"  {name}: " + ", ".join(f"{o} {n}" for o, n in sorted(outcomes.items())))
        return lines

    def fixture(self) -> Callable[..., Any]:
        """A module-scoped autouse fixture that prints the counts once the module's tests ran."""

        @pytest.fixture(scope="module", autouse=True)
        def _report_counts(request: pytest.FixtureRequest) -> Iterator[None]:
            yield
            capture = request.config.pluginmanager.get_plugin("capturemanager")
            if capture is not None:
                with capture.global_and_fixture_disabled():
                    print("\n" + "\n".join(self.lines()))

        return _report_counts
