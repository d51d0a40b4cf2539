from zennav.stats import percentile


def test_percentile_is_the_nearest_rank_at_or_below() -> None:
    values = [float(v) for v in range(1, 101)]  # 1 .. 100
    assert percentile(values, 0.5) == 51.0
    assert percentile(values, 0.99) == 100.0
    assert percentile(values, 0.0) == 1.0
    assert percentile(values, 1.0) == 100.0  # the top one, not past the end
    assert percentile([3.0], 0.99) == 3.0
