"""`zennav topics`: the topic registry as one table (or JSON), keys under the namespace."""

from __future__ import annotations

import json

import pytest

from common.topics import REGISTRY, Topics
from zennav.cli import main


def test_the_table_lists_every_topic_of_the_registry(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["topics", "--robot", "rover7"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].split() == ["KEY", "TYPE", "DELIVERY", "SERVED", "MEANING"]
    body = lines[1:]
    assert len(body) == len(REGISTRY)
    for line, t in zip(body, REGISTRY, strict=True):
        key, type_name, delivery, served = line.split()[:4]
        assert key == f"zennav/rover7/{t.suffix}"
        assert type_name == t.type.__name__
        assert delivery == t.delivery
        assert served == ("yes" if t.served else "no")
        assert line.rstrip().endswith(t.doc)


def test_json_carries_every_field(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["topics", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    topics = Topics("robot0")
    assert [r["name"] for r in doc["topics"]] == [t.name for t in REGISTRY]
    by_name = {r["name"]: r for r in doc["topics"]}
    assert by_name["goal_status"] == {
        "name": "goal_status",
        "key": topics.goal_status,
        "type": "GoalStatus",
        "delivery": "reliable",
        "served": True,
        "doc": REGISTRY[[t.name for t in REGISTRY].index("goal_status")].doc,
    }
    assert by_name["sim_outcome"]["key"] == topics.sim_outcome
    assert by_name["sim_outcome"]["type"] == "SimOutcome"
    assert by_name["map"]["served"] is True
    assert by_name["status"]["key"] == f"{topics.root}/status/*"


def test_a_bad_namespace_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["topics", "--robot", "a/b"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "robot name" in err[0]
