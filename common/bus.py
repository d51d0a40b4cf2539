"""The one bus every service uses: publish/subscribe, serve/get, liveliness.

:class:`Bus` does all of it over a :class:`Transport`, which only moves bytes:
:class:`ZenohTransport` over an Eclipse Zenoh session (zenoh-python 1.x), and
:class:`MemoryTransport` in-process with synchronous delivery, for unit tests (still through the
codec, so codec problems show up there too). :class:`ZenohBus` and :class:`MemoryBus` are the
Bus over each, built the way the services and the tests build them.

Receiving rules: a payload that fails to decode is dropped, counted in ``bus.dropped`` (per key
it arrived on, once per subscription it reached) and logged at most once per key per 5 s; the
callback never sees it. A payload of the right type from another release of zennav (another
codec wire version) is dropped too, but counted apart in ``bus.other_release`` and logged once
per key for the bus's lifetime: it is a deployment mistake, not noise. An exception raised by a
callback or a provider is logged (rate-limited the same way, with its traceback) and the
subscription keeps working.

QoS: the Bus asks its ``qos`` function once per key, when that key's publisher or first
subscription is declared (:data:`RELIABLE` for every key by default); ZenohTransport declares the
publisher with it. A subscription to a droppable key (``block=False``) is fed through a bounded
ring that drops its oldest sample when the callback falls behind: a slow consumer of high-rate
state then loses stale samples instead of holding back the session's receiving side, which would
stall every reliable key behind it (a blocked reliable publisher closes its link after zenoh's
``wait_before_close``, 5 s, and a large map in flight is lost with it).

Link faults (ZenohTransport): the bus follows its session's transports (``health``), and
repairs what zenoh leaves broken (see :class:`ZenohTransport`): a transport replaced at once
(a process stopped beyond its lease and resumed) re-opens the session; a lost session's link
coming back re-declares the liveliness tokens; the liveliness watches are checked against a
liveliness query after every link event and every ``LIVELINESS_RESYNC`` s.

Threading (ZenohTransport): each subscription's callback runs on its own Python thread created
by zenoh-python, so one subscription's callbacks never overlap, but different subscriptions' do.
A callback must not block for long, and must not close the bus it is called from. Those
threads are not daemons, so an open ZenohTransport closes itself at interpreter exit (otherwise
the process would hang there); still, close() the bus.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import enum
import json
import logging
import math
import os
import re
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol, Self, TypeVar

import zenoh

from common.codec import WIRE_VERSION, DecodeError, ReleaseMismatch, decode, encode
from common.messages import Message
from common.topics import Key

M = TypeVar("M", bound=Message)
R = TypeVar("R")

LOG_PERIOD = 5.0  # [s] at most one log line per key and kind of trouble in this period
TX_QUEUE_DATA = 16  # [batches] a link's transmit queue at priority DATA
ZENOH_TX_QUEUE_DATA = 2  # [batches] zenoh's own default for it
TX_QUEUE_KEY = "transport/link/tx/queue/size/data"
DROPPABLE_RING = 64  # [samples] a droppable subscription's backlog before its oldest is dropped
LINK_SETTLE = 1.0  # [s] wall, quiet time after a link event before the liveliness repair
LIVELINESS_RESYNC = 5.0  # [s] wall, between checks of the liveliness watches without an event
RESYNC_TIMEOUT = 1.0  # [s] a resync's liveliness query
REPLACED_WINDOW = 0.25  # [s] a transport to a session opened this soon after the last closed
# (or the other way round) replaced it at once: the case zenoh can leave half made
REOPEN_TIMEOUT = 5.0  # [s] wall, for a re-opened session's listening port to be free again
ENCODING = "application/msgpack"  # what ZenohTransport labels every payload (the codec's)


class BusError(RuntimeError):
    """The bus cannot do what was asked (it is closed, or the transport failed)."""


class Subscription(Protocol):
    """A declared subscriber or queryable; undeclare() stops it (idempotent)."""

    def undeclare(self) -> None: ...


class Token(Protocol):
    """A liveliness token; undeclare() withdraws it (idempotent)."""

    def undeclare(self) -> None: ...


class Priority(enum.IntEnum):
    """Zenoh's priorities, most urgent first; under load a higher one goes out first."""

    REAL_TIME = 1
    INTERACTIVE_HIGH = 2
    INTERACTIVE_LOW = 3
    DATA_HIGH = 4
    DATA = 5  # zenoh's default
    DATA_LOW = 6
    BACKGROUND = 7


@dataclass(frozen=True)
class QoS:
    """How a key's publications travel (ZenohTransport; MemoryTransport has no network)."""

    reliable: bool = True  # zenoh Reliability RELIABLE, else BEST_EFFORT (may use a lossy link)
    block: bool = True  # CongestionControl BLOCK: wait for a full queue; else DROP the sample
    express: bool = False  # send at once instead of batching with other samples
    priority: Priority = Priority.DATA


# What must arrive whole (map, goal, path) blocks under congestion: a large sample sent with
# DROP can lose one fragment and with it the whole sample, every time the queue is full
# (eclipse-zenoh/zenoh#1835, #1494).
RELIABLE = QoS()
# High-rate state that the next sample supersedes (pose, cmd_vel): under congestion drop it
# (zenoh's own default for publications, and what rmw_zenoh does for best-effort topics) rather
# than stall the control loop for a sample that will be stale anyway; express, so it is never
# held back to fill a batch; best effort, which zenoh uses to pick a lossy link where one exists.
DROPPABLE = QoS(reliable=False, block=False, express=True)


@dataclass(frozen=True)
class LinkHealth:
    """What a bus has noticed of its links and queries since it opened (a snapshot).

    MemoryTransport has no links: only ``timed_out`` counts there.
    """

    links: int = 0  # [-] transports open now, to peers and routers
    lost: int = 0  # [-] transports closed: a session left or died, a lease ran out, a router went
    reconnected: int = 0  # [-] transports opened again to a session (or a router's endpoint) lost
    isolated: bool = False  # [-] links were up and none is now: everything else is unreachable
    reannounced: int = 0  # [-] times this bus re-declared its liveliness tokens after a link event
    repaired: int = 0  # [-] liveliness appearances a watch had missed and a resync supplied
    reopened: int = 0  # [-] sessions replaced by a new one after a half-made link replacement
    timed_out: int = 0  # [-] gets that waited their whole timeout without a valid answer
    last: str = ""  # [-] the newest link event, e.g. "link to router 1f2e3d4c lost"

    def trouble(self) -> str:
        """What is wrong now, for a service's status ("" while nothing is): cut off, or a
        session that had to be re-opened. The counts of links lost are history (a restarted
        peer is a new session; a full mesh forming closes a duplicate link), so not here."""
        parts = []
        if self.isolated:
            parts.append("no link: every peer and router unreachable")
        if self.reopened:
            parts.append(f"session re-opened {self.reopened} time(s)")
        return "; ".join(parts)

    def summary(self) -> str:
        """One line for a status: "" while nothing has gone wrong."""
        parts = []
        if self.isolated:
            parts.append("no link: every peer and router unreachable")
        if self.lost:
            parts.append(f"{self.lost} link(s) lost, {self.reconnected} back, {self.links} up")
        if self.repaired:
            parts.append(f"{self.repaired} missed liveliness token(s) recovered")
        if self.reopened:
            parts.append(f"session re-opened {self.reopened} time(s)")
        if self.timed_out:
            parts.append(f"{self.timed_out} query reply(ies) lost to the timeout")
        return "; ".join(parts)


class Transport(Protocol):
    """Moves bytes between buses: no codec, no message types. Key checks raise ValueError;
    transport failures and use after close() raise BusError."""

    def put(self, key: str, payload: bytes, qos: QoS) -> None:
        """Send ``payload`` to every subscriber of ``key``. ``qos`` counts when the key's
        publisher is declared (its first put); later puts on the key reuse that publisher."""
        ...

    def declare_subscriber(
        self, key: str, on_payload: Callable[[str, bytes], None], qos: QoS = RELIABLE
    ) -> Subscription:
        """Call ``on_payload(key it was published on, payload)`` for every put matching
        ``key`` (a key expression). With ``qos.block`` False (droppable state) a callback that
        falls behind may miss the oldest samples; otherwise none is missed."""
        ...

    def declare_queryable(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        """Answer queries on ``key`` with ``answer()``, or not at all when it returns None."""
        ...

    def get(self, key: str, timeout: float) -> Iterator[tuple[str, bytes]]:
        """The answers ``(key of the queryable, payload)`` to a query on ``key``, as they come
        within ``timeout`` [s]."""
        ...

    def declare_token(self, key: str) -> Token:
        """A liveliness token at ``key``; it vanishes when undeclared or the transport dies."""
        ...

    def liveliness_get(self, key_expr: str, timeout: float) -> list[str]:
        """The keys of the live tokens matching ``key_expr``, waiting up to ``timeout`` [s]."""
        ...

    def watch_liveliness(
        self, key_expr: str, on_change: Callable[[str, bool], None]
    ) -> Subscription:
        """Call ``on_change(key, alive)`` for tokens matching ``key_expr``: the present ones
        (alive=True), then every appearance and disappearance."""
        ...

    def health(self) -> LinkHealth:
        """What this transport has noticed of its links (``timed_out`` is the Bus's)."""
        ...

    def close(self) -> None:
        """Undeclare everything this transport declared and leave (idempotent)."""
        ...


class _Handle:
    """An idempotent undeclare()."""

    def __init__(self, undeclare: Callable[[], None]) -> None:
        self._undeclare: Callable[[], None] | None = undeclare
        self._lock = threading.Lock()

    def undeclare(self) -> None:
        with self._lock:
            fn, self._undeclare = self._undeclare, None
        if fn is not None:
            fn()


class _Declarations:
    """What one transport declared: close() undeclares all of it, and nothing comes after."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._live: set[_Handle] = set()
        self.closed = False

    def check_open(self) -> None:
        if self.closed:
            raise BusError("the bus is closed")

    def track(self, undeclare: Callable[[], None]) -> _Handle:
        """The handle of a declaration just made; BusError (the declaration undone) if the
        transport closed meanwhile."""

        def forget_and_undeclare() -> None:
            with self._lock:
                self._live.discard(handle)
            undeclare()

        handle = _Handle(forget_and_undeclare)
        with self._lock:
            if not self.closed:
                self._live.add(handle)
                return handle
        handle.undeclare()  # close() has passed: nothing may outlive it
        raise BusError("the bus is closed")

    def close(self) -> bool:
        """Undeclare everything; False if already closed."""
        with self._lock:
            if self.closed:
                return False
            self.closed = True
            handles, self._live = list(self._live), set()
        for handle in handles:
            handle.undeclare()
        return True


# --- the bus ---------------------------------------------------------------------------------


class Bus:
    """What services use to talk to each other. Keys come from :class:`common.topics.Topics`.

    ``qos(key)`` gives the QoS of the key's publications; it is asked once per key, at the
    first publication there (None: :data:`RELIABLE` everywhere).
    """

    def __init__(
        self,
        transport: Transport,
        *,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
        qos: Callable[[str], QoS] | None = None,
    ) -> None:
        self._transport = transport
        self._log = logger or logging.getLogger("zennav.bus")
        self._clock = clock
        self._qos_of = qos
        self._qos: dict[str, QoS] = {}
        self._lock = threading.Lock()
        self._closed = False
        self._dropped: dict[str, int] = {}
        self._other_release: dict[str, int] = {}
        self._timed_out = 0
        self._last_log: dict[tuple[str, str], float] = {}
        self._suppressed: dict[tuple[str, str], int] = {}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def transport(self) -> Transport:
        """What this bus runs on."""
        return self._transport

    @property
    def dropped(self) -> dict[str, int]:
        """Bad payloads dropped so far, per key they arrived on (a copy)."""
        with self._lock:
            return dict(self._dropped)

    @property
    def dropped_total(self) -> int:
        """All bad payloads dropped so far (ServiceStatus.dropped)."""
        return sum(self.dropped.values())

    @property
    def other_release(self) -> dict[str, int]:
        """Payloads dropped for coming from another release of zennav, per key (a copy); not
        in :attr:`dropped`."""
        with self._lock:
            return dict(self._other_release)

    @property
    def other_release_total(self) -> int:
        """All payloads dropped for coming from another release so far."""
        return sum(self.other_release.values())

    @property
    def health(self) -> LinkHealth:
        """What the bus has noticed of its links and queries (see :class:`LinkHealth`)."""
        with self._lock:
            timed_out = self._timed_out
        return dataclasses.replace(self._transport.health(), timed_out=timed_out)

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("the bus is closed")

    def _qos_for(self, key: str) -> QoS:
        qos = self._qos.get(key)
        if qos is None:
            qos = QoS() if self._qos_of is None else self._qos_of(key)
            if not isinstance(qos, QoS):
                raise TypeError(f"qos({key!r}) must return a QoS, got {type(qos).__name__}")
            with self._lock:
                qos = self._qos.setdefault(key, qos)
        return qos

    def publish(self, key: Key[M], msg: M) -> None:
        """Send ``msg`` to every subscriber of ``key`` (TopicTypeError for a message that is
        not the type ``key`` carries)."""
        _typed(key, type(msg))
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Publish bytes as they are (a test hook for bad payloads)."""
        self._check_open()
        self._transport.put(key, bytes(payload), self._qos_for(key))

    def subscribe(self, key: Key[M], cls: type[M], callback: Callable[[M], None]) -> Subscription:
        """Call ``callback`` with every valid ``cls`` message published on ``key`` (may be a
        key expression with wildcards); TopicTypeError, at once, when ``cls`` is not the type
        ``key`` carries."""
        _typed(key, cls)
        self._check_open()

        def on_payload(sample_key: str, payload: bytes) -> None:
            msg = self._decode(sample_key, payload, cls)
            if msg is None:
                return
            try:
                callback(msg)
            except Exception:
                self._error("callback", sample_key, f"subscriber callback {_name(callback)}")

        return self._transport.declare_subscriber(key, on_payload, self._qos_for(key))

    def serve(self, key: Key[M], provider: Callable[[], M | None]) -> Subscription:
        """Answer get(key) with ``provider()`` (no answer while it returns None; an answer not
        of the type ``key`` carries is a TopicTypeError, logged as the provider's error)."""

        def answer() -> bytes | None:
            msg = provider()
            if msg is not None:
                _typed(key, type(msg))
            return None if msg is None else encode(msg)

        return self._serve(key, answer, provider)

    def serve_raw(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        """Serve bytes as they are (a test hook for bad replies)."""
        return self._serve(key, answer, answer)

    def _serve(self, key: str, answer: Callable[[], bytes | None], named: object) -> Subscription:
        """Serve ``answer()``; its exceptions are logged as ``named``'s."""
        self._check_open()

        def guarded() -> bytes | None:
            try:
                return answer()
            except Exception:
                self._error("provider", key, f"provider {_name(named)}")
                return None

        return self._transport.declare_queryable(key, guarded)

    def get(self, key: Key[M], cls: type[M], timeout: float = 1.0) -> M | None:
        """The first valid ``cls`` answer of a server of ``key``, or None within ``timeout`` [s].

        None after the whole timeout (a reply too slow or lost: ``health.timed_out`` counts
        it) is not "no server": a caller that must have the value asks again or waits for the
        key's next publication (every served key of the stack is also republished)."""
        _typed(key, cls)
        self._check_open()
        start = time.monotonic()
        for reply_key, payload in self._transport.get(key, _check_timeout(timeout)):
            msg = self._decode(reply_key, payload, cls)
            if msg is not None:
                return msg
        if time.monotonic() - start >= timeout:
            with self._lock:
                self._timed_out += 1
            suppressed = self._may_log("timeout", key)
            if suppressed is not None:
                self._log.warning(
                    "no answer on %s within %.3g s%s", key, timeout, self._more(suppressed)
                )
        return None

    def announce(self, key: str) -> Token:
        """Declare a liveliness token at ``key``; it vanishes when withdrawn or the bus dies."""
        self._check_open()
        return self._transport.declare_token(key)

    def alive(self, prefix: str, timeout: float = 1.0) -> list[str]:
        """The keys of the liveliness tokens at or under ``prefix``, sorted."""
        self._check_open()
        keys = self._transport.liveliness_get(_under(prefix), _check_timeout(timeout))
        return sorted(set(keys))

    def watch_alive(self, prefix: str, callback: Callable[[str, bool], None]) -> Subscription:
        """Call ``callback(key, alive)`` for tokens under ``prefix``: the present ones at once
        (alive=True), then every appearance and disappearance."""
        self._check_open()

        def on_change(key: str, alive: bool) -> None:
            try:
                callback(key, alive)
            except Exception:
                self._error("callback", key, f"liveliness callback {_name(callback)}")

        return self._transport.watch_liveliness(_under(prefix), on_change)

    def close(self) -> None:
        """Undeclare everything and leave the bus (idempotent); other buses' declarations
        stay."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._transport.close()

    # --- receiving -----------------------------------------------------------------------

    def decode(self, key: str, payload: bytes, cls: type[M]) -> M | None:
        """``payload`` (received raw on ``key``, e.g. through ``transport``) as a ``cls``
        message, or None: dropped and counted as a subscription's bad payload is."""
        return self._decode(key, payload, cls)

    def _decode(self, key: str, payload: bytes, cls: type[M]) -> M | None:
        memo = payload.memo if isinstance(payload, SharedPayload) else None
        if memo is not None and cls in memo:
            cached: M = memo[cls]  # type: ignore[assignment]  # memo holds cls instances
            return cached
        try:
            msg = decode(cls, payload)
            if memo is not None:
                memo[cls] = msg
            return msg
        except ReleaseMismatch as exc:
            self._from_other_release(key, exc)
        except DecodeError as exc:
            self._drop(key, str(exc))
        return None

    def _may_log(self, kind: str, key: str) -> int | None:
        """None if this (kind, key) logged less than LOG_PERIOD ago, else the number of events
        not logged since the last line."""
        now = self._clock()
        with self._lock:
            last = self._last_log.get((kind, key))
            if last is not None and now - last < LOG_PERIOD:
                self._suppressed[(kind, key)] = self._suppressed.get((kind, key), 0) + 1
                return None
            self._last_log[(kind, key)] = now
            return self._suppressed.pop((kind, key), 0)

    @staticmethod
    def _more(suppressed: int) -> str:
        return f" (+{suppressed} more since the last report)" if suppressed else ""

    def _drop(self, key: str, reason: str) -> None:
        with self._lock:
            self._dropped[key] = self._dropped.get(key, 0) + 1
        suppressed = self._may_log("drop", key)
        if suppressed is not None:
            self._log.warning(
                "dropped a bad payload on %s: %s%s", key, reason, self._more(suppressed)
            )

    def _from_other_release(self, key: str, exc: ReleaseMismatch) -> None:
        with self._lock:
            count = self._other_release.get(key, 0) + 1
            self._other_release[key] = count
        if count == 1:  # once per key: it will not fix itself while both releases run
            self._log.warning(
                "messages on %s come from another release of zennav (wire version %d, ours %d);"
                " dropping them",
                key,
                exc.version,
                WIRE_VERSION,
            )

    def _error(self, kind: str, key: str, what: str) -> None:
        """Log the exception being handled (call from an except block), rate-limited."""
        suppressed = self._may_log(kind, key)
        if suppressed is not None:
            self._log.error("%s on %s raised%s", what, key, self._more(suppressed), exc_info=True)


def _typed(key: str, cls: type[Message]) -> None:
    """A typed key (common.topics.Key) takes only its type; a plain key any (tests, tools)."""
    if isinstance(key, Key):
        key.check(cls)


def _name(fn: object) -> str:
    return str(getattr(fn, "__qualname__", None) or type(fn).__name__)


def _keyexpr(key: str) -> zenoh.KeyExpr:
    if not isinstance(key, str):
        raise ValueError(f"a key expression must be a string, got {type(key).__name__}")
    try:
        return zenoh.KeyExpr(key)
    except zenoh.ZError as exc:
        raise ValueError(f"invalid key expression {key!r}: {exc}") from None


def _check_timeout(timeout: float) -> float:
    if not timeout > 0:
        raise ValueError(f"timeout must be > 0 s, got {timeout!r}")
    return float(timeout)


def _under(prefix: str) -> str:
    """The key expression of everything at or under ``prefix``."""
    prefix = prefix.rstrip("/")
    return prefix if prefix.endswith("**") else f"{prefix}/**"


# --- in memory -------------------------------------------------------------------------------


class _Entry:
    """One declaration on a MemoryNetwork (a token is just this)."""

    def __init__(self, key: zenoh.KeyExpr) -> None:
        self.key = key


class _SubEntry(_Entry):
    def __init__(self, key: zenoh.KeyExpr, on_payload: Callable[[str, bytes], None]) -> None:
        super().__init__(key)
        self.on_payload = on_payload


class _ServeEntry(_Entry):
    def __init__(self, key: zenoh.KeyExpr, answer: Callable[[], bytes | None]) -> None:
        super().__init__(key)
        self.answer = answer


class _WatchEntry(_Entry):
    def __init__(self, key: zenoh.KeyExpr, on_change: Callable[[str, bool], None]) -> None:
        super().__init__(key)
        self.on_change = on_change


_E = TypeVar("_E", bound=_Entry)


class MemoryNetwork:
    """What several MemoryTransports share, like one Zenoh network: each sees the others'
    publications, servers and tokens; closing one withdraws only its own."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.subs: list[_SubEntry] = []
        self.servers: list[_ServeEntry] = []
        self.tokens: list[_Entry] = []
        self.watchers: list[_WatchEntry] = []
        self._matching: dict[str, list[_SubEntry]] = {}  # key -> its subscribers, until a change

    def add(self, entries: list[_E], entry: _E) -> None:
        with self.lock:
            entries.append(entry)
            self._matching.clear()

    def remove(self, entries: list[_E], entry: _E) -> bool:
        """Take ``entry`` out; False if it was not there."""
        with self.lock:
            if entry in entries:
                entries.remove(entry)
                self._matching.clear()
                return True
            return False

    def subscribers(self, key: str) -> list[_SubEntry]:
        """The subscriptions whose key expression intersects ``key`` (cached per key)."""
        with self.lock:
            subs = self._matching.get(key)
            if subs is None:
                ke = _keyexpr(key)
                subs = [s for s in self.subs if s.key.intersects(ke)]
                self._matching[key] = subs
            return subs

    def token_keys(self, ke: zenoh.KeyExpr) -> list[str]:
        with self.lock:
            return sorted({str(t.key) for t in self.tokens if ke.intersects(t.key)})

    def token_changed(self, key: str, alive: bool) -> None:
        with self.lock:
            watchers = [w for w in self.watchers if w.key.intersects(key)]
        for w in watchers:
            w.on_change(key, alive)


class SharedPayload(bytes):
    """One in-process put's payload, handed to every subscriber on the network: the first
    subscriber that decodes it as a type keeps the (immutable) message for the others, so a
    payload decodes once per type, not once per subscriber. A failed decode is not kept: each
    bus still counts its own drops."""

    memo: dict[type[Message], Message]


class MemoryTransport:
    """In-process bytes: synchronous delivery on the putting thread.

    Transports on the same :class:`MemoryNetwork` talk to each other; without one, a transport
    gets a private network (it still hears its own puts, as a Zenoh session does). ``get`` and
    ``liveliness_get`` answer at once; QoS and timeouts do not apply.
    """

    def __init__(self, network: MemoryNetwork | None = None) -> None:
        self.network = network if network is not None else MemoryNetwork()
        self._decl = _Declarations()

    def _declare(
        self, entries: list[_E], entry: _E, on_removed: Callable[[], None] | None = None
    ) -> _Handle:
        """Add ``entry`` to the network; the handle takes it out again."""

        def undeclare() -> None:
            if self.network.remove(entries, entry) and on_removed is not None:
                on_removed()

        self._decl.check_open()
        self.network.add(entries, entry)
        return self._decl.track(undeclare)

    def put(self, key: str, payload: bytes, qos: QoS) -> None:
        self._decl.check_open()
        subs = self.network.subscribers(key)
        shared = SharedPayload(payload)
        shared.memo = {}
        for s in subs:
            s.on_payload(key, shared)

    def declare_subscriber(
        self, key: str, on_payload: Callable[[str, bytes], None], qos: QoS = RELIABLE
    ) -> Subscription:
        return self._declare(self.network.subs, _SubEntry(_keyexpr(key), on_payload))

    def declare_queryable(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        return self._declare(self.network.servers, _ServeEntry(_keyexpr(key), answer))

    def get(self, key: str, timeout: float) -> Iterator[tuple[str, bytes]]:
        self._decl.check_open()
        ke = _keyexpr(key)
        with self.network.lock:
            servers = [s for s in self.network.servers if s.key.intersects(ke)]

        def answers() -> Iterator[tuple[str, bytes]]:
            for s in servers:  # one at a time: the caller may stop at the first good one
                payload = s.answer()
                if payload is not None:
                    yield str(s.key), payload

        return answers()

    def declare_token(self, key: str) -> Token:
        handle = self._declare(
            self.network.tokens,
            _Entry(_keyexpr(key)),
            lambda: self.network.token_changed(key, False),
        )
        self.network.token_changed(key, True)
        return handle

    def liveliness_get(self, key_expr: str, timeout: float) -> list[str]:
        self._decl.check_open()
        return self.network.token_keys(_keyexpr(key_expr))

    def watch_liveliness(
        self, key_expr: str, on_change: Callable[[str, bool], None]
    ) -> Subscription:
        ke = _keyexpr(key_expr)
        with self.network.lock:  # no token may come or go between the history and the watch
            handle = self._declare(self.network.watchers, _WatchEntry(ke, on_change))
            present = self.network.token_keys(ke)
        for key in present:
            on_change(key, True)
        return handle

    def health(self) -> LinkHealth:
        return LinkHealth()

    def close(self) -> None:
        """Withdraw this transport's subscriptions, servers and tokens (others' stay)."""
        self._decl.close()


class MemoryBus(Bus):
    """The Bus over a :class:`MemoryTransport`, for unit tests: synchronous delivery on the
    publishing thread, through the codec.

    Buses built on the same :class:`MemoryNetwork` talk to each other; without one, a bus gets
    a private network (it still hears its own publications, as a Zenoh session does).
    ``get`` and ``alive`` answer at once; their timeout is only checked.
    """

    def __init__(
        self,
        network: MemoryNetwork | None = None,
        *,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
        qos: Callable[[str], QoS] | None = None,
    ) -> None:
        self._memory = MemoryTransport(network)
        super().__init__(self._memory, logger=logger, clock=clock, qos=qos)

    @property
    def network(self) -> MemoryNetwork:
        return self._memory.network


# --- zenoh -----------------------------------------------------------------------------------

_RS_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?$")  # where in zenoh's Rust source it failed


def _one_line(exc: BaseException) -> str:
    """A zenoh error as one line, without the Rust source location."""
    return _RS_LOCATION.sub("", " ".join(str(exc).split()))


def zenoh_config(
    endpoints_listen: list[str],
    endpoints_connect: list[str],
    mode: str = "peer",
    *,
    config_file: str | os.PathLike[str] | None = None,
) -> zenoh.Config:
    """A Zenoh config with explicit endpoints only: multicast scouting off, shared memory off.

    ``config_file`` (JSON5, zenoh's own format) is the base when given: it carries what the
    deployment decides (TLS, authentication, access control, timeouts). The stack's settings go
    on top of it whatever it says: ``mode``, the endpoints (they come from the stack config),
    multicast scouting off and shared memory off. A file that cannot be read or parsed is a
    one-line :class:`BusError` naming it.

    Gossip stays on (unless the file turns it off): it travels only over links already made,
    and lets peers that connect to one common peer find each other (peers need a full mesh to
    exchange data).
    """
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode must be peer, client or router, got {mode!r}")
    for name, endpoints in (("listen", endpoints_listen), ("connect", endpoints_connect)):
        if not isinstance(endpoints, list) or not all(isinstance(e, str) for e in endpoints):
            raise ValueError(f"endpoints_{name} must be a list of strings, got {endpoints!r}")
    if config_file is None:
        config = zenoh.Config()
    else:
        try:
            config = zenoh.Config.from_file(os.fspath(config_file))
        except (zenoh.ZError, OSError) as exc:
            raise BusError(f"zenoh config file {config_file}: {_one_line(exc)}") from None
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(endpoints_listen))
    config.insert_json5("connect/endpoints", json.dumps(endpoints_connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/shared_memory/enabled", "false")
    if mode == "client":  # wait for the router, however late it comes (zenoh's default: fail)
        config.insert_json5("connect/timeout_ms", "-1")
        config.insert_json5("connect/exit_on_failure", "false")
        # and once it is back, find it within a second (zenoh's retries grow to 4 s apart): a
        # router restarted under a fleet leaves every client silent for as long as it retries
        retry = {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
        config.insert_json5("connect/retry", json.dumps(retry))
    # Room for a burst: a node publishes several express samples at once (world_sim's clock,
    # pose, odom, scan, obstacles each step), each its own batch; with zenoh's 2 batches a
    # link, a subscriber of them all (local_planner, the recorder) lost some (DROP after 1 ms)
    # whenever the TX task was not scheduled at once, as on a loaded machine. Real congestion
    # still drops. A file that sets its own size keeps it.
    if json.loads(config.get_json(TX_QUEUE_KEY)) == ZENOH_TX_QUEUE_DATA:
        config.insert_json5(TX_QUEUE_KEY, str(TX_QUEUE_DATA))
    return config


def _close_before_thread_join(transport: ZenohTransport) -> None:
    """Close ``transport`` when the interpreter exits, before it joins non-daemon threads.

    zenoh-python runs each subscriber/queryable callback on a non-daemon Python thread that
    ends only when the declaration (or its session) goes away. An interpreter exiting with a
    session still open would wait for those threads forever, and plain ``atexit`` hooks run
    only after that wait. ``threading._register_atexit`` (what concurrent.futures uses) runs
    before it. The hook holds the transport weakly.
    """
    ref = weakref.ref(transport)

    def hook() -> None:
        live = ref()
        if live is not None:
            live.close()

    register: Callable[[Callable[[], None]], object] = getattr(
        threading, "_register_atexit", atexit.register
    )
    with contextlib.suppress(RuntimeError):  # "can't register atexit after shutdown"
        register(hook)


_PRIORITY = {p: getattr(zenoh.Priority, p.name) for p in Priority}


def _quietly(entity: Subscription) -> Callable[[], None]:
    def undeclare() -> None:
        with contextlib.suppress(zenoh.ZError):  # already gone with its session
            entity.undeclare()

    return undeclare


class _Binding:
    """One declaration that outlives its session: ``make(session)`` declares it and returns
    how to withdraw it; a re-opened session gets it made again."""

    def __init__(self, make: Callable[[zenoh.Session], Callable[[], None]]) -> None:
        self._make = make
        self._lock = threading.Lock()
        self._undo: Callable[[], None] | None = None
        self._gone = False

    def bind(self, session: zenoh.Session) -> None:
        """Declare it on ``session`` (a new one: the old declaration went with its session)."""
        with self._lock:
            if not self._gone:
                self._undo = self._make(session)

    def unbind(self) -> None:
        """Withdraw it from its session, to be bound again on the next one."""
        with self._lock:
            undo, self._undo = self._undo, None
        if undo is not None:
            undo()

    def redeclare(self, session: zenoh.Session) -> bool:
        """Withdraw it and declare it anew on ``session``; False once undeclared. In that
        order: a second token on the same key first would not go out again over a link that
        carried the first (a key's tokens count as one there, eclipse-zenoh/zenoh#1617), so
        only a fresh declaration reaches a session that lost it; the watches that had it see
        it go and come back at once."""
        with self._lock:
            if self._gone:
                return False
            if self._undo is not None:
                self._undo()
            self._undo = self._make(session)
            return True

    def undeclare(self) -> None:
        with self._lock:
            self._gone = True
            undo, self._undo = self._undo, None
        if undo is not None:
            undo()


class _Watch:
    """One liveliness watch: what it has reported alive, so that a resync adds only what it
    missed, and zenoh's repeated events reach the callback once."""

    def __init__(self, key_expr: zenoh.KeyExpr, on_change: Callable[[str, bool], None]) -> None:
        self.key_expr = key_expr
        self._on_change = on_change
        self._lock = threading.Lock()
        self._alive: set[str] = set()
        self.events = 0  # zenoh events so far: a resync whose query overlapped one is stale

    def on_sample(self, sample: zenoh.Sample) -> None:
        key, alive = str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT
        with self._lock:  # the callback under the lock: a resync cannot interleave with it
            self.events += 1
            if alive == (key in self._alive):
                return
            (self._alive.add if alive else self._alive.discard)(key)
            self._on_change(key, alive)

    def add_missing(self, present: list[str], events_before: int) -> int:
        """Report the tokens of a liveliness query (asked after ``events_before`` events)
        that the watch missed; how many. Only additions: a token absent from one query may
        just have answered late, and departures come from zenoh itself (undeclaration,
        lease expiry)."""
        with self._lock:
            if self.events != events_before:
                return 0  # an event came meanwhile: the next resync asks again
            missing = sorted(set(present) - self._alive)
            for key in missing:
                self._alive.add(key)
                self._on_change(key, True)
            return len(missing)


class _Links:
    """The session's transports as the transport-events listener reports them."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        # zid -> transports open to it: a new transport to a session can open before the
        # old one is seen closing (a resumed process), so presence alone would lose count
        self.open: dict[str, int] = {}
        self.seen: set[str] = set()  # every zid a transport was ever open to
        self.closed_at: dict[str, float] = {}  # zid -> [s] monotonic, its last close
        self.lost_kinds: dict[str, int] = {}  # whatami -> transports lost and not yet back
        self.lost = 0
        self.reconnected = 0
        self.reannounced = 0
        self.repaired = 0
        self.reopened = 0
        self.last = ""

    def on_event(self, zid: str, whatami: str, opened: bool) -> tuple[bool, bool]:
        """Count a transport event. (returned, replaced): returned when a transport to a
        session known before opened again (the same zid: that session lived on, and either
        side may have lost the other's declarations meanwhile); replaced when it opened while
        the one before to that session was open still, or within ``REPLACED_WINDOW`` of its
        close."""
        with self.lock:
            name = f"{whatami} {zid[:8]}"
            count = self.open.get(zid, 0)
            now = time.monotonic()
            if opened:
                recent = now - self.closed_at.get(zid, -math.inf) < REPLACED_WINDOW
                replaced = zid in self.seen and (count > 0 or recent)
                returned = zid in self.seen
                # A router restarted on the same endpoint comes back under a new zid: a
                # transport to a kind of session lost earlier is a reconnection too.
                lost_kind = self.lost_kinds.get(whatami, 0)
                back = returned or lost_kind > 0
                if back:
                    self.reconnected += 1
                    if lost_kind > 0:
                        self.lost_kinds[whatami] = lost_kind - 1
                self.open[zid] = count + 1
                self.seen.add(zid)
                self.last = f"link to {name} {'back' if back else 'up'}"
                return returned, replaced
            if count > 0:
                if count == 1:
                    del self.open[zid]
                else:
                    self.open[zid] = count - 1
                self.closed_at[zid] = now
                self.lost += 1
                self.lost_kinds[whatami] = self.lost_kinds.get(whatami, 0) + 1
                self.last = f"link to {name} lost"
            return False, False

    def health(self) -> LinkHealth:
        with self.lock:
            return LinkHealth(
                links=len(self.open),
                lost=self.lost,
                reconnected=self.reconnected,
                isolated=bool(self.seen) and not self.open,
                reannounced=self.reannounced,
                repaired=self.repaired,
                reopened=self.reopened,
                last=self.last,
            )


class ZenohTransport:
    """Bytes over a Zenoh session (zenoh-python 1.x), which it owns: close() closes it.

    A daemon thread follows the session's transports and, after a link event settles
    (``LINK_SETTLE``):

    - when a transport to a session replaced another to it at once (within
      ``REPLACED_WINDOW``: this process was stopped beyond its lease and resumed, or zenoh
      closed a congested link and made it again), re-opens the session (``reopen``: the same
      config, a new zid) and declares everything again on it. Zenoh 1.10.2 can leave such a
      replacement half made: both sides hold the transport, but this side's routing has lost
      the other session, so no declaration (token, subscriber) crosses it again, and
      re-declaring does not help; only a new session does;
    - else when a link to a session lost earlier came back, re-declares this session's
      liveliness tokens (not for a new session, such as a restarted service);
    - and resyncs the liveliness watches; it resyncs them every ``LIVELINESS_RESYNC`` s
      anyway.

    Without ``reopen`` (a session made elsewhere) a replacement only re-declares the tokens.
    """

    def __init__(
        self,
        session: zenoh.Session,
        logger: logging.Logger | None = None,
        reopen: Callable[[], zenoh.Session] | None = None,
    ) -> None:
        self._session = session
        self._log = logger or logging.getLogger("zennav.bus")
        self._reopen = reopen
        self._lock = threading.Lock()
        self._swap = threading.RLock()  # held while the session is replaced
        self._ready = threading.Event()  # clear while the session is replaced
        self._ready.set()
        self._generation = 0  # sessions replaced so far
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._closing = False
        self._decl = _Declarations()
        self._bindings: set[_Binding] = set()
        self._tokens: set[_Binding] = set()
        self._watches: set[_Watch] = set()
        self._links = _Links()
        self._stop = threading.Event()
        self._nudge = threading.Event()  # a link event: repair once the links settle
        self._returned = False  # a lost session's link came back: re-declare the tokens
        self._replaced = False  # a transport replaced another at once: re-open the session
        _close_before_thread_join(self)
        self._bind(
            lambda s: _quietly(
                s.info.declare_transport_events_listener(self._on_transport_event, history=True)
            )
        )
        # Our threads call into zenoh; close() joins them, since a daemon thread still inside
        # a zenoh call when the interpreter exits aborts the process.
        self._threads: list[threading.Thread] = []
        self._start(_repair_loop, weakref.ref(self), self._stop)

    @classmethod
    def open(
        cls,
        endpoints_listen: list[str],
        endpoints_connect: list[str],
        mode: str = "peer",
        *,
        config_file: str | os.PathLike[str] | None = None,
        logger: logging.Logger | None = None,
    ) -> ZenohTransport:
        """A new session; the arguments are :func:`zenoh_config`'s."""

        def new_session() -> zenoh.Session:
            config = zenoh_config(
                endpoints_listen, endpoints_connect, mode, config_file=config_file
            )
            return _open_session(config)

        return cls(new_session(), logger, new_session)

    @property
    def session(self) -> zenoh.Session:
        """The current session (a re-open replaces it)."""
        return self._session

    def health(self) -> LinkHealth:
        return self._links.health()

    def _start(self, target: Callable[..., None], *args: object) -> None:
        thread = threading.Thread(target=target, args=args, daemon=True)
        with self._lock:
            self._threads = [t for t in self._threads if t.is_alive()]
            self._threads.append(thread)
        thread.start()

    def _bind(self, make: Callable[[zenoh.Session], Callable[[], None]]) -> _Handle:
        """Declare ``make`` on the session now and on every re-opened one; the handle
        withdraws it."""
        binding = _Binding(make)
        with self._swap:
            self._decl.check_open()
            binding.bind(self._session)
            with self._lock:
                self._bindings.add(binding)

        def undeclare() -> None:
            with self._lock:
                self._bindings.discard(binding)
            binding.undeclare()

        return self._decl.track(undeclare)

    def _on_transport_event(self, event: zenoh.TransportEvent) -> None:
        opened = event.kind == zenoh.SampleKind.PUT
        transport = event.transport
        zid, whatami = str(transport.zid), str(transport.whatami).lower()
        returned, replaced = self._links.on_event(zid, whatami, opened)
        self._returned |= returned
        self._replaced |= replaced
        self._log.log(logging.INFO if opened else logging.WARNING, "%s", self._links.last)
        self._nudge.set()

    def repair(self, redeclare: bool, reopen: bool = False) -> None:
        """Re-open the session (``reopen``, when it can), or re-declare the tokens
        (``redeclare``); then add to each liveliness watch what a liveliness query finds and
        the watch missed. The repair thread calls it."""
        if reopen and self._reopen is not None:
            self.reopen()
        elif redeclare or reopen:
            with self._swap:
                with self._lock:
                    tokens = list(self._tokens)
                redeclared = [t.redeclare(self._session) for t in tokens]  # all, not the first
            if any(redeclared):
                with self._links.lock:
                    self._links.reannounced += 1
                self._log.info("a lost session's link came back: liveliness re-declared")
        with self._lock:
            watches = list(self._watches)
        for watch in watches:
            before = watch.events
            try:
                present = self.liveliness_get(str(watch.key_expr), RESYNC_TIMEOUT)
            except BusError:
                return  # closing, or the session failed: the next round tries again
            added = watch.add_missing(present, before)
            if added:
                with self._links.lock:
                    self._links.repaired += added
                self._log.warning(
                    "liveliness on %s: %d missed token(s) found", watch.key_expr, added
                )

    def reopen(self) -> None:
        """Close the session and open a new one (the same config, a new zid) with every
        declaration made again on it. Publications wait for it; a new session that cannot
        open leaves the bus failing with BusError."""
        if self._reopen is None:
            raise BusError("this bus cannot re-open its session (it was given one)")
        with self._swap:
            if self._closing:
                return
            self._ready.clear()
            try:
                with self._lock:
                    publishers, self._publishers = list(self._publishers.values()), {}
                    bindings = list(self._bindings)
                old, self._generation = self._session, self._generation + 1
                # Everything is withdrawn before the session closes, as close() does: a
                # session closed under live callbacks can hang in zenoh-python.
                for binding in bindings:
                    binding.unbind()
                for pub in publishers:
                    _quietly(pub)()
                with contextlib.suppress(zenoh.ZError):
                    old.close()  # type: ignore[no-untyped-call]
                self._session = self._open_again()
                with self._links.lock:
                    self._links.open.clear()  # the old session's transports went with it
                    self._links.closed_at.clear()  # the new ones replace nothing
                    self._links.reopened += 1
                    self._links.last = "session re-opened"
                for binding in bindings:
                    binding.bind(self._session)
            finally:
                self._ready.set()
        self._log.warning(
            "a link was replaced at once (a stop or a congested link): re-opened the session"
        )

    def _open_again(self) -> zenoh.Session:
        """A new session; its listening port may take a moment to be free again."""
        assert self._reopen is not None
        deadline = time.monotonic() + REOPEN_TIMEOUT
        while True:
            try:
                return self._reopen()
            except BusError:
                if time.monotonic() >= deadline:
                    raise
                time.sleep(0.1)

    def _publisher(self, key: str, qos: QoS) -> zenoh.Publisher:
        pub = self._publishers.get(key)  # no lock on the hot path: a dict read is atomic
        if pub is not None:
            return pub
        with self._swap, self._lock:
            if self._closing:
                raise BusError("the bus is closed")
            pub = self._publishers.get(key)
            if pub is None:
                congestion, reliability = zenoh.CongestionControl, zenoh.Reliability
                pub = self._session.declare_publisher(
                    _keyexpr(key),
                    encoding=ENCODING,
                    congestion_control=congestion.BLOCK if qos.block else congestion.DROP,
                    reliability=reliability.RELIABLE if qos.reliable else reliability.BEST_EFFORT,
                    express=qos.express,
                    priority=_PRIORITY[qos.priority],
                )
                self._decl.track(_quietly(pub))
                self._publishers[key] = pub
            return pub

    def _call(self, what: str, fn: Callable[[zenoh.Session], R]) -> R:
        """``fn(session)``; once more on the new session if a re-open closed the one it had;
        BusError naming ``what`` for any other zenoh failure."""
        generation = self._generation
        try:
            return fn(self._session)
        except zenoh.ZError as exc:
            if self._ready.is_set() and generation == self._generation:
                raise BusError(f"{what} failed: {_one_line(exc)}") from None
        self._ready.wait(REOPEN_TIMEOUT)
        try:
            return fn(self._session)
        except zenoh.ZError as exc:
            raise BusError(f"{what} failed: {_one_line(exc)}") from None

    def put(self, key: str, payload: bytes, qos: QoS) -> None:
        self._call(f"publish on {key}", lambda _s: self._publisher(key, qos).put(payload))

    def has_subscribers(self, key: str, qos: QoS) -> bool:
        """Whether any subscriber (here or remote) matches ``key`` now."""
        status: object = self._publisher(key, qos).matching_status
        # zenoh-python 1.x returns a MatchingStatus (always truthy), though its stub says bool
        return bool(getattr(status, "matching", status))

    def declare_subscriber(
        self, key: str, on_payload: Callable[[str, bytes], None], qos: QoS = RELIABLE
    ) -> Subscription:
        self._decl.check_open()
        ke = _keyexpr(key)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return  # the bus never deletes; nothing to pass on
            on_payload(str(sample.key_expr), sample.payload.to_bytes())

        def make(session: zenoh.Session) -> Callable[[], None]:
            if qos.block:
                return _quietly(session.declare_subscriber(ke, on_sample))
            # zenoh-python hands a callback's samples to its thread through a bounded queue,
            # and a full one holds the session's receiving side: a ring drops the oldest.
            ring = session.declare_subscriber(ke, zenoh.handlers.RingChannel(DROPPABLE_RING))
            self._start(_drain, ring.handler, on_sample)
            return _quietly(ring)

        return self._bind(make)

    def declare_queryable(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        self._decl.check_open()
        ke = _keyexpr(key)

        def on_query(query: zenoh.Query) -> None:
            with query:  # dropping the query tells the querier this queryable is done
                payload = answer()
                if payload is not None:
                    query.reply(ke, payload, encoding=ENCODING)

        return self._bind(lambda s: _quietly(s.declare_queryable(ke, on_query)))

    def get(self, key: str, timeout: float) -> Iterator[tuple[str, bytes]]:
        self._decl.check_open()
        ke = _keyexpr(key)
        replies = self._call(f"get on {key}", lambda s: s.get(ke, timeout=timeout))

        def answers() -> Iterator[tuple[str, bytes]]:
            try:
                for reply in replies:
                    sample = reply.ok
                    if sample is not None:
                        yield str(sample.key_expr), sample.payload.to_bytes()
            except zenoh.ZError as exc:
                raise BusError(f"get on {key} failed: {_one_line(exc)}") from None

        return answers()

    def declare_token(self, key: str) -> Token:
        self._decl.check_open()
        ke = _keyexpr(key)
        binding = _Binding(lambda s: _quietly(s.liveliness().declare_token(ke)))
        with self._swap:
            self._decl.check_open()
            binding.bind(self._session)
            with self._lock:
                self._bindings.add(binding)
                self._tokens.add(binding)

        def undeclare() -> None:
            with self._lock:
                self._bindings.discard(binding)
                self._tokens.discard(binding)
            binding.undeclare()

        return self._decl.track(undeclare)

    def liveliness_get(self, key_expr: str, timeout: float) -> list[str]:
        self._decl.check_open()
        ke = _keyexpr(key_expr)

        def query(session: zenoh.Session) -> list[str]:
            replies = session.liveliness().get(ke, timeout=timeout)
            return [str(r.ok.key_expr) for r in replies if r.ok is not None]

        return self._call(f"liveliness query on {key_expr}", query)

    def watch_liveliness(
        self, key_expr: str, on_change: Callable[[str, bool], None]
    ) -> Subscription:
        self._decl.check_open()
        ke = _keyexpr(key_expr)
        watch = _Watch(ke, on_change)
        handle = self._bind(
            lambda s: _quietly(s.liveliness().declare_subscriber(ke, watch.on_sample, history=True))
        )
        with self._lock:
            self._watches.add(watch)

        def undeclare() -> None:
            with self._lock:
                self._watches.discard(watch)
            handle.undeclare()

        return _Handle(undeclare)

    def close(self) -> None:
        with self._swap, self._lock:  # no re-open, and no publisher declared, after this
            if self._closing:
                return
            self._closing = True
            self._publishers = {}
        self._stop.set()
        self._nudge.set()
        self._decl.close()  # outside the lock: a callback may be publishing
        self._session.close()  # type: ignore[no-untyped-call]
        with self._lock:
            threads = list(self._threads)
        for thread in threads:
            if thread is not threading.current_thread():
                thread.join(timeout=RESYNC_TIMEOUT + 1.0)


def _drain(handler: zenoh.Handler[zenoh.Sample], on_sample: Callable[[zenoh.Sample], None]) -> None:
    """Feed a ring's samples to ``on_sample`` until the subscriber is undeclared."""
    while True:
        try:
            sample = handler.recv()
        except zenoh.ZError:
            return  # the ring went with its subscriber (or its session)
        on_sample(sample)


def _repair_loop(ref: weakref.ref[ZenohTransport], stop: threading.Event) -> None:
    """The repair thread of a ZenohTransport (held weakly, so the thread never keeps it)."""
    while not stop.is_set():
        live = ref()
        if live is None:
            return
        nudge = live._nudge
        del live
        nudged = nudge.wait(LIVELINESS_RESYNC)
        while nudged and not stop.is_set():  # wait for the links to settle
            nudge.clear()
            nudged = nudge.wait(LINK_SETTLE)
        live = ref()
        if live is None or stop.is_set():
            return
        redeclare, live._returned = live._returned, False
        reopen, live._replaced = live._replaced, False
        try:
            live.repair(redeclare, reopen)
        except BusError as exc:  # the new session did not open: the bus fails from now on
            live._log.error("%s", exc)
        del live


def open_router(
    endpoints_listen: list[str], *, config_file: str | os.PathLike[str] | None = None
) -> zenoh.Session:
    """A Zenoh router (a router-mode session, what zenohd runs) listening on these endpoints:
    it routes between the clients and peers that connect to it; BusError if it cannot open."""
    if not endpoints_listen:
        raise ValueError("a router needs at least one endpoint to listen on")
    return _open_session(zenoh_config(endpoints_listen, [], "router", config_file=config_file))


def _open_session(config: zenoh.Config) -> zenoh.Session:
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BusError(f"cannot open a zenoh session: {_one_line(exc)}") from None


class ZenohBus(Bus):
    """The Bus over a :class:`ZenohTransport`. Build it with :meth:`open`."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
        qos: Callable[[str], QoS] | None = None,
        reopen: Callable[[], zenoh.Session] | None = None,
    ) -> None:
        """``reopen``: a new session like ``session``, for a re-open (see ZenohTransport)."""
        self._zenoh = ZenohTransport(session, logger, reopen)
        super().__init__(self._zenoh, logger=logger, clock=clock, qos=qos)

    @classmethod
    def open(
        cls,
        endpoints_listen: list[str],
        endpoints_connect: list[str],
        mode: str = "peer",
        *,
        logger: logging.Logger | None = None,
        config_file: str | os.PathLike[str] | None = None,
        qos: Callable[[str], QoS] | None = None,
    ) -> ZenohBus:
        """Open a session that listens on ``endpoints_listen`` (e.g. ``tcp/127.0.0.1:7447``) and
        connects to ``endpoints_connect`` (retrying in the background while they are down).

        ``config_file`` is a Zenoh JSON5 config for what the deployment decides (TLS,
        authentication, access control); the endpoints, ``mode``, multicast scouting off and
        shared memory off are the stack's and go on top of it (see :func:`zenoh_config`).
        """

        def new_session() -> zenoh.Session:
            config = zenoh_config(
                endpoints_listen, endpoints_connect, mode, config_file=config_file
            )
            return _open_session(config)

        return cls(new_session(), logger=logger, qos=qos, reopen=new_session)

    @property
    def session(self) -> zenoh.Session:
        """The underlying session, for what the Bus interface does not cover."""
        return self._zenoh.session

    def has_subscribers(self, key: str) -> bool:
        """Whether any subscriber (here or remote) matches ``key`` now."""
        self._check_open()
        return self._zenoh.has_subscribers(key, self._qos_for(key))
