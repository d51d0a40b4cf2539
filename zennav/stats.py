"""Figures of a sample, as the benchmarks and the fleet report them."""

from __future__ import annotations

from collections.abc import Sequence


def percentile(sorted_values: Sequence[float], q: float) -> float:
    """The value at fraction ``q`` (0..1) of ``sorted_values`` (ascending, not empty): the
    nearest rank at or below, the top one for q = 1."""
    return sorted_values[min(len(sorted_values) - 1, int(q * len(sorted_values)))]
