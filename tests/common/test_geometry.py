"""Point-to-segment and point-to-polyline distances, exact."""

from __future__ import annotations

import numpy as np
import pytest

from common.geometry import polyline_distance, segment_distance


def test_the_distance_to_a_segment_is_to_its_nearest_point() -> None:
    p = np.array([[1.0, 1.0], [-3.0, 0.0], [5.0, 4.0], [2.0, 0.0]])
    assert segment_distance(p, (0.0, 0.0), (2.0, 0.0)).tolist() == [1.0, 3.0, 5.0, 0.0]
    assert segment_distance(p[:1], (1.0, 1.0), (1.0, 1.0)).tolist() == [0.0]  # a point


def test_the_distance_to_a_polyline_is_to_its_nearest_segment() -> None:
    line = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0]])
    p = np.array([[2.0, 1.0], [5.0, 2.0], [6.0, -2.0], [4.0, 4.0]])
    assert polyline_distance(p, line) == pytest.approx([1.0, 1.0, 2.0 * np.sqrt(2.0), 0.0])
    assert polyline_distance(p[:1], line[:1]).tolist() == [np.sqrt(5.0)]
    with pytest.raises(ValueError, match="no point"):
        polyline_distance(p, line[:0])
