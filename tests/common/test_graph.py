"""common.graph: the stack's producer -> consumer edges and the tick order derived from them."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from common.graph import Edge, GraphError, Late, edges, tick_order, unproduced


@dataclass(frozen=True)
class N:
    name: str
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()


WORLD = N("world", ("cmd",), ("pose",))
MAPPER = N("mapper", ("pose",), ("map",))
PLANNER = N("planner", ("map", "ask"), ("path",))
FOLLOWER = N("follower", ("map", "path", "pose"), ("ask", "target"))
DRIVER = N("driver", ("target", "map", "path"), ("cmd",))
STEPS_LAST = Late("world", "*", "*", "next", "the world steps last")
ADOPT = Late("planner", "path", "follower", "again", "adopt the path in the same cycle")


def test_edges_are_every_topic_from_its_producer_to_each_consumer() -> None:
    assert edges([WORLD, MAPPER, DRIVER]) == [
        Edge("world", "pose", "mapper"),
        Edge("mapper", "map", "driver"),
        Edge("driver", "cmd", "world"),
    ]


def test_the_order_is_topological_whatever_the_listing_order() -> None:
    nodes = [WORLD, MAPPER, DRIVER]
    assert tick_order(nodes, [STEPS_LAST]) == ["mapper", "driver", "world"]
    assert tick_order(nodes[::-1], [STEPS_LAST]) == ["mapper", "driver", "world"]


def test_a_cycle_no_late_edge_breaks_is_an_error() -> None:
    with pytest.raises(GraphError, match="cycle"):
        tick_order([WORLD, MAPPER, DRIVER], [])


def test_two_nodes_no_edge_orders_are_an_error_not_a_guess() -> None:
    lone = N("lone", ("pose",), ("other",))
    with pytest.raises(GraphError, match="not derived"):
        tick_order([WORLD, MAPPER, DRIVER, lone], [STEPS_LAST])


def test_an_again_edge_ticks_its_consumer_once_more_after_the_producer() -> None:
    nodes = [WORLD, MAPPER, PLANNER, FOLLOWER, DRIVER]
    order = tick_order(nodes, [STEPS_LAST, ADOPT])
    assert order == ["mapper", "follower", "planner", "follower", "driver", "world"]
    without_planner = [WORLD, MAPPER, FOLLOWER, DRIVER]
    assert tick_order(without_planner, [STEPS_LAST, ADOPT]) == [
        "mapper",
        "follower",
        "driver",
        "world",
    ]


def test_a_late_edge_covers_only_its_consumer() -> None:
    # the planner's path to the driver is not late: the driver still ticks after the planner
    order = tick_order([WORLD, MAPPER, PLANNER, FOLLOWER, DRIVER], [STEPS_LAST, ADOPT])
    assert order.index("driver") > order.index("planner")
    with pytest.raises(GraphError, match="cycle"):  # without ADOPT: follower <-> planner
        tick_order([WORLD, MAPPER, PLANNER, FOLLOWER, DRIVER], [STEPS_LAST])


def test_unproduced_names_each_topic_nobody_publishes_and_who_wants_it() -> None:
    want = {"pose": ["mapper"], "target": ["driver"], "path": ["driver"]}
    assert unproduced([MAPPER, DRIVER]) == want
    assert unproduced([WORLD, MAPPER, PLANNER, FOLLOWER, DRIVER]) == {}
