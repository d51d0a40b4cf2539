"""The fusion experiment's summary of its runs (zennav.lab.experiments.fusion.summarise) and its
command line's checks."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from zennav.cli import main
from zennav.lab.experiments.fusion import Record, summarise


def run(outcome: str, time_s: float, movers: float, flips: int = 0) -> Record:
    return Record(
        scenario="s",
        map_class="paper",
        seed=0,
        arm="fusion",
        outcome=outcome,
        time_s=time_s,
        path_length=2 * time_s,
        min_clearance=0.2,
        collisions=int(outcome == "collision"),
        hit=None,
        replans=0,
        min_clearance_static=0.2,
        min_clearance_movers=movers,
        route_flips=flips,
        refused=1,
    )


def test_rates_means_and_flips() -> None:
    s = summarise(
        [
            run("reached", 10.0, 1.0),
            run("reached", 20.0, 2.0, flips=1),
            run("timeout", 99.0, 3.0, flips=2),
            run("collision", 5.0, math.inf),  # no movers: not in the approach percentiles
        ]
    )
    assert (s["runs"], s["success_rate"], s["timeout_rate"], s["collision_rate"]) == (
        4,
        0.5,
        0.25,
        0.25,
    )
    assert (s["mean_time_s"], s["mean_path_length"]) == (15.0, 30.0)  # over the arrivals
    assert s["mover_approach_p50"] == 2.0
    assert (s["route_flips"], s["timeouts_with_flips"], s["refused_commands"]) == (3.0, 1.0, 4.0)


def test_no_runs_give_nan_means_and_no_warning() -> None:
    s = summarise([])
    assert (s["runs"], s["success_rate"]) == (0, 0.0)
    for key in ("mean_time_s", "mean_min_clearance", "mover_approach_p50"):
        assert math.isnan(s[key]), key


def test_a_negative_mover_spacing_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["experiment", "fusion", "--scenarios", "1", "--mover-spacing", "-1"]
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "zennav: error: --mover-spacing must be >= 0 m; got -1.0"
    assert not any(tmp_path.iterdir())  # refused before anything ran or was written
