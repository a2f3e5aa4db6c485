"""Settings shared by the fuzz suites: derandomized, so the suite is deterministic."""

from __future__ import annotations

from hypothesis import HealthCheck, settings

#: Hypothesis settings of every fuzz test (``settings(FUZZ, max_examples=N)`` to change the count).
FUZZ = settings(
    max_examples=120,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
