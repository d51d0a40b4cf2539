"""The stack as one graph: services are nodes, a topic one publishes and another subscribes
is an edge from producer to consumer. The lockstep runner's tick order is derived from it.

The robot's loop is a cycle (sensing -> map -> plan -> command -> the world -> sensing), so
an order needs some edges read late, each named with its reason (:class:`Late`):

* ``next``: the consumer reads it in the next cycle (the world steps after every other node,
  so its sensing is the next cycle's);
* ``again``: the consumer ticks once more, right after the producer, in the same cycle (a new
  path is adopted before the command that follows it).

What is left must be a DAG with one topological order (a tie would make a run depend on the
order the services happen to be listed in): :func:`tick_order` raises otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol


class GraphError(ValueError):
    """The services do not give one tick order."""


class Wired(Protocol):
    """A node of the graph (a common.node.ServiceSpec is one)."""

    @property
    def name(self) -> str: ...
    @property
    def inputs(self) -> tuple[str, ...]: ...
    @property
    def outputs(self) -> tuple[str, ...]: ...


@dataclass(frozen=True)
class Edge:
    producer: str
    topic: str
    consumer: str


@dataclass(frozen=True)
class Late:
    """The edges from ``producer`` on ``topic`` to ``consumer`` that are read late ("*": any)."""

    producer: str  # [-] a service name
    topic: str  # [-] a topic name, or "*" for every one of the producer's
    consumer: str  # [-] a service name, or "*" for every consumer
    when: Literal["next", "again"]  # [-] next cycle, or the consumer ticks again
    why: str  # [-] the reason, for people

    def covers(self, e: Edge) -> bool:
        return (
            e.producer == self.producer
            and self.topic in ("*", e.topic)
            and self.consumer in ("*", e.consumer)
        )


def edges(nodes: Sequence[Wired]) -> list[Edge]:
    """Every (producer, topic, consumer) of these nodes, in their order."""
    return [
        Edge(p.name, t, c.name)
        for p in nodes
        for t in p.outputs
        for c in nodes
        if c is not p and t in c.inputs
    ]


def unproduced(nodes: Sequence[Wired]) -> dict[str, list[str]]:
    """Topic -> the nodes that consume it and no node produces it."""
    made = {t for n in nodes for t in n.outputs}
    out: dict[str, list[str]] = {}
    for n in nodes:
        for t in n.inputs:
            if t not in made:
                out.setdefault(t, []).append(n.name)
    return out


def tick_order(nodes: Sequence[Wired], late: Sequence[Late]) -> list[str]:
    """The names in the order a lockstep cycle ticks them: the topological order of the
    edges that are not late, then each ``again`` consumer once more right after its producer
    (when that producer comes after it). GraphError on a cycle or a tie."""
    names = [n.name for n in nodes]
    all_edges = edges(nodes)

    def late_as(e: Edge) -> Late | None:
        return next((lt for lt in late if lt.covers(e)), None)

    forward = [e for e in all_edges if late_as(e) is None]
    before = {n: {e.producer for e in forward if e.consumer == n} for n in names}
    order: list[str] = []
    while len(order) < len(names):
        free = [n for n in names if n not in order and before[n] <= set(order)]
        if not free:
            left = sorted(set(names) - set(order))
            raise GraphError(f"a cycle no Late edge breaks, among {', '.join(left)}")
        if len(free) > 1:
            raise GraphError(f"no edge orders {' and '.join(free)}: the order is not derived")
        order.append(free[0])
    for e in all_edges:
        lt = late_as(e)
        if lt is None or lt.when != "again":
            continue
        if order.index(e.consumer) < order.index(e.producer) and (
            order[order.index(e.producer) + 1 :][:1] != [e.consumer]
        ):
            order.insert(order.index(e.producer) + 1, e.consumer)
    return order
