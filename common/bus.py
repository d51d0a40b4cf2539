"""The one bus wrapper every service uses: publish/subscribe, serve/get, liveliness.

:class:`Bus` is the interface. :class:`ZenohBus` runs it over Eclipse Zenoh (zenoh-python 1.x);
:class:`MemoryBus` runs it in-process with synchronous delivery for unit tests, still through
the codec so codec problems show up there too.

Both share the receiving rules: a payload that fails to decode is dropped, counted in
``bus.dropped`` (per key it arrived on, once per subscription it reached) and logged at most
once per key per 5 s; the callback never sees it. An exception raised by a callback or a
provider is logged (rate-limited the same way, with its traceback) and the subscription keeps
working.

Threading (ZenohBus): each subscription's callback runs on its own Python thread created by
zenoh-python, so one subscription's callbacks never overlap, but different subscriptions' do.
A callback must not block for long, and must not close the bus it is called from. Those
threads are not daemons, so an open ZenohBus closes itself at interpreter exit (otherwise the
process would hang there); still, close() it.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import logging
import threading
import time
import weakref
from collections.abc import Callable
from typing import Protocol, TypeVar

import zenoh

from common.codec import DecodeError, decode, encode
from common.messages import Message

M = TypeVar("M", bound=Message)
Provider = Callable[[], Message | None]

LOG_PERIOD = 5.0  # [s] at most one log line per key and kind of trouble in this period
ENCODING = "application/msgpack"


class BusError(RuntimeError):
    """The bus cannot do what was asked (it is closed, or the transport failed)."""


class Subscription(Protocol):
    """A declared subscriber or queryable; undeclare() stops it (idempotent)."""

    def undeclare(self) -> None: ...


class Token(Protocol):
    """A liveliness token; undeclare() withdraws it (idempotent)."""

    def undeclare(self) -> None: ...


class Bus(Protocol):
    """What services use to talk to each other. Keys come from :class:`common.topics.Topics`."""

    @property
    def dropped(self) -> dict[str, int]:
        """Bad payloads dropped so far, per key they arrived on (a copy)."""
        ...

    @property
    def dropped_total(self) -> int:
        """All bad payloads dropped so far (ServiceStatus.dropped)."""
        ...

    def publish(self, key: str, msg: Message) -> None:
        """Send ``msg`` to every subscriber of ``key``."""
        ...

    def subscribe(self, key: str, cls: type[M], callback: Callable[[M], None]) -> Subscription:
        """Call ``callback`` with every valid ``cls`` message published on ``key`` (may be a
        key expression with wildcards)."""
        ...

    def serve(self, key: str, provider: Provider) -> Subscription:
        """Answer get(key) with ``provider()`` (no answer while it returns None)."""
        ...

    def get(self, key: str, cls: type[M], timeout: float = 1.0) -> M | None:
        """The first valid ``cls`` answer of a server of ``key``, or None within ``timeout`` [s]."""
        ...

    def announce(self, key: str) -> Token:
        """Declare a liveliness token at ``key``; it vanishes when withdrawn or the bus dies."""
        ...

    def alive(self, prefix: str, timeout: float = 1.0) -> list[str]:
        """The keys of the liveliness tokens at or under ``prefix``, sorted."""
        ...

    def watch_alive(self, prefix: str, callback: Callable[[str, bool], None]) -> Subscription:
        """Call ``callback(key, alive)`` for tokens under ``prefix``: the present ones at once
        (alive=True), then every appearance and disappearance."""
        ...

    def close(self) -> None:
        """Undeclare everything and leave the bus (idempotent)."""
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


class _Receiving:
    """Decoding, drop counting and rate-limited logging shared by both buses."""

    def __init__(self, logger: logging.Logger, clock: Callable[[], float]) -> None:
        self.log = logger
        self._clock = clock
        self._lock = threading.Lock()
        self._dropped: dict[str, int] = {}
        self._last_log: dict[tuple[str, str], float] = {}
        self._suppressed: dict[tuple[str, str], int] = {}

    def dropped(self) -> dict[str, int]:
        with self._lock:
            return dict(self._dropped)

    def dropped_total(self) -> int:
        with self._lock:
            return sum(self._dropped.values())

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

    def drop(self, key: str, reason: str) -> None:
        with self._lock:
            self._dropped[key] = self._dropped.get(key, 0) + 1
        suppressed = self._may_log("drop", key)
        if suppressed is not None:
            self.log.warning(
                "dropped a bad payload on %s: %s%s", key, reason, self._more(suppressed)
            )

    def error(self, kind: str, key: str, what: str) -> None:
        """Log the exception being handled (call from an except block), rate-limited."""
        suppressed = self._may_log(kind, key)
        if suppressed is not None:
            self.log.error("%s on %s raised%s", what, key, self._more(suppressed), exc_info=True)

    def deliver(
        self, key: str, payload: bytes, cls: type[M], callback: Callable[[M], None]
    ) -> None:
        try:
            msg = decode(cls, payload)
        except DecodeError as exc:
            self.drop(key, str(exc))
            return
        try:
            callback(msg)
        except Exception:
            self.error("callback", key, f"subscriber callback {_name(callback)}")

    def decode_reply(self, key: str, payload: bytes, cls: type[M]) -> M | None:
        try:
            return decode(cls, payload)
        except DecodeError as exc:
            self.drop(key, str(exc))
            return None

    def provide(self, key: str, provider: Provider) -> Message | None:
        try:
            return provider()
        except Exception:
            self.error("provider", key, f"provider {_name(provider)}")
            return None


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
    """What several MemoryBus instances share, like one Zenoh network: each bus sees the
    others' publications, servers and tokens; closing one bus withdraws only its own."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.subs: list[_SubEntry] = []
        self.servers: list[_ServeEntry] = []
        self.tokens: list[_Entry] = []
        self.watchers: list[_WatchEntry] = []

    def add(self, entries: list[_E], entry: _E) -> None:
        with self.lock:
            entries.append(entry)

    def remove(self, entries: list[_E], entry: _E) -> bool:
        """Take ``entry`` out; False if it was not there."""
        with self.lock:
            if entry in entries:
                entries.remove(entry)
                return True
            return False

    def token_keys(self, ke: zenoh.KeyExpr) -> list[str]:
        with self.lock:
            return sorted({str(t.key) for t in self.tokens if ke.intersects(t.key)})

    def token_changed(self, key: str, alive: bool) -> None:
        with self.lock:
            watchers = [w for w in self.watchers if w.key.intersects(key)]
        for w in watchers:
            w.on_change(key, alive)


class MemoryBus:
    """An in-process bus: synchronous delivery on the publishing thread, through the codec.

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
    ) -> None:
        self.network = network if network is not None else MemoryNetwork()
        self._rx = _Receiving(logger or logging.getLogger("zennav.bus"), clock)
        self._lock = threading.Lock()
        self._closed = False
        self._handles: set[_Handle] = set()

    def __enter__(self) -> MemoryBus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def dropped(self) -> dict[str, int]:
        return self._rx.dropped()

    @property
    def dropped_total(self) -> int:
        return self._rx.dropped_total()

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("the bus is closed")

    def _declare(
        self, entries: list[_E], entry: _E, on_removed: Callable[[], None] | None = None
    ) -> _Handle:
        """Add ``entry`` to the network; the handle takes it out again."""

        def undeclare() -> None:
            with self._lock:
                self._handles.discard(handle)
            if self.network.remove(entries, entry) and on_removed is not None:
                on_removed()

        handle = _Handle(undeclare)
        with self._lock:
            self._check_open()
            self._handles.add(handle)
        self.network.add(entries, entry)
        return handle

    def publish(self, key: str, msg: Message) -> None:
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Publish bytes as they are (a test hook for bad payloads)."""
        self._check_open()
        ke = _keyexpr(key)
        with self.network.lock:
            subs = [s for s in self.network.subs if s.key.intersects(ke)]
        for s in subs:
            s.on_payload(key, bytes(payload))

    def subscribe(self, key: str, cls: type[M], callback: Callable[[M], None]) -> Subscription:
        def on_payload(sample_key: str, payload: bytes) -> None:
            self._rx.deliver(sample_key, payload, cls, callback)

        return self._declare(self.network.subs, _SubEntry(_keyexpr(key), on_payload))

    def serve(self, key: str, provider: Provider) -> Subscription:
        def answer() -> bytes | None:
            msg = self._rx.provide(key, provider)
            return None if msg is None else encode(msg)

        return self.serve_raw(key, answer)

    def serve_raw(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        """Serve bytes as they are (a test hook for bad replies)."""

        def guarded() -> bytes | None:
            try:
                return answer()
            except Exception:
                self._rx.error("provider", key, f"provider {_name(answer)}")
                return None

        return self._declare(self.network.servers, _ServeEntry(_keyexpr(key), guarded))

    def get(self, key: str, cls: type[M], timeout: float = 1.0) -> M | None:
        self._check_open()
        _check_timeout(timeout)
        ke = _keyexpr(key)
        with self.network.lock:
            servers = [s for s in self.network.servers if s.key.intersects(ke)]
        for s in servers:
            payload = s.answer()
            if payload is not None:
                msg = self._rx.decode_reply(str(s.key), payload, cls)
                if msg is not None:
                    return msg
        return None

    def announce(self, key: str) -> Token:
        entry = _Entry(_keyexpr(key))
        handle = self._declare(
            self.network.tokens, entry, lambda: self.network.token_changed(key, False)
        )
        self.network.token_changed(key, True)
        return handle

    def alive(self, prefix: str, timeout: float = 1.0) -> list[str]:
        self._check_open()
        _check_timeout(timeout)
        return self.network.token_keys(_keyexpr(_under(prefix)))

    def watch_alive(self, prefix: str, callback: Callable[[str, bool], None]) -> Subscription:
        ke = _keyexpr(_under(prefix))

        def on_change(key: str, alive: bool) -> None:
            try:
                callback(key, alive)
            except Exception:
                self._rx.error("callback", key, f"liveliness callback {_name(callback)}")

        with self.network.lock:  # no token may come or go between the history and the watch
            handle = self._declare(self.network.watchers, _WatchEntry(ke, on_change))
            present = self.network.token_keys(ke)
        for key in present:
            on_change(key, True)
        return handle

    def close(self) -> None:
        """Withdraw this bus's subscriptions, servers and tokens (others' stay)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            handles, self._handles = list(self._handles), set()
        for handle in handles:
            handle.undeclare()


# --- zenoh -----------------------------------------------------------------------------------


def zenoh_config(
    endpoints_listen: list[str], endpoints_connect: list[str], mode: str = "peer"
) -> zenoh.Config:
    """A Zenoh config with explicit endpoints only: multicast scouting off, shared memory off.

    Gossip stays on (the default): it travels only over links already made, and lets peers
    that connect to one common peer find each other (peers need a full mesh to exchange data).
    """
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode must be peer, client or router, got {mode!r}")
    for name, endpoints in (("listen", endpoints_listen), ("connect", endpoints_connect)):
        if not isinstance(endpoints, list) or not all(isinstance(e, str) for e in endpoints):
            raise ValueError(f"endpoints_{name} must be a list of strings, got {endpoints!r}")
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(endpoints_listen))
    config.insert_json5("connect/endpoints", json.dumps(endpoints_connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/shared_memory/enabled", "false")
    return config


def _close_before_thread_join(bus: ZenohBus) -> None:
    """Close ``bus`` when the interpreter exits, before it joins non-daemon threads.

    zenoh-python runs each subscriber/queryable callback on a non-daemon Python thread that
    ends only when the declaration (or its session) goes away. An interpreter exiting with a
    bus still open would wait for those threads forever, and plain ``atexit`` hooks run only
    after that wait. ``threading._register_atexit`` (what concurrent.futures uses) runs before
    it. The hook holds the bus weakly.
    """
    ref = weakref.ref(bus)

    def hook() -> None:
        live = ref()
        if live is not None:
            live.close()

    register: Callable[[Callable[[], None]], object] = getattr(
        threading, "_register_atexit", atexit.register
    )
    with contextlib.suppress(RuntimeError):  # "can't register atexit after shutdown"
        register(hook)


class ZenohBus:
    """The bus over a Zenoh session (zenoh-python 1.x). Build it with :meth:`open`."""

    def __init__(
        self,
        session: zenoh.Session,
        *,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._session = session
        self._rx = _Receiving(logger or logging.getLogger("zennav.bus"), clock)
        self._lock = threading.Lock()
        self._closed = False
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._handles: set[_Handle] = set()
        _close_before_thread_join(self)

    @classmethod
    def open(
        cls,
        endpoints_listen: list[str],
        endpoints_connect: list[str],
        mode: str = "peer",
        *,
        logger: logging.Logger | None = None,
    ) -> ZenohBus:
        """Open a session that listens on ``endpoints_listen`` (e.g. ``tcp/127.0.0.1:7447``) and
        connects to ``endpoints_connect`` (retrying in the background while they are down)."""
        config = zenoh_config(endpoints_listen, endpoints_connect, mode)
        try:
            session = zenoh.open(config)
        except zenoh.ZError as exc:
            raise BusError(f"cannot open a zenoh session: {exc}") from None
        return cls(session, logger=logger)

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        """The underlying session, for what the Bus interface does not cover."""
        return self._session

    @property
    def dropped(self) -> dict[str, int]:
        return self._rx.dropped()

    @property
    def dropped_total(self) -> int:
        return self._rx.dropped_total()

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("the bus is closed")

    def _track(self, entity: Subscription | Token) -> Subscription:
        def undeclare() -> None:
            with self._lock:
                self._handles.discard(handle)
            with contextlib.suppress(zenoh.ZError):  # already gone with its session
                entity.undeclare()

        handle = _Handle(undeclare)
        with self._lock:
            self._handles.add(handle)
        return handle

    def _publisher(self, key: str) -> zenoh.Publisher:
        with self._lock:
            self._check_open()
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._session.declare_publisher(_keyexpr(key), encoding=ENCODING)
                self._publishers[key] = pub
            return pub

    def publish(self, key: str, msg: Message) -> None:
        self.publish_raw(key, encode(msg))

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Publish bytes as they are (a test hook for bad payloads)."""
        try:
            self._publisher(key).put(bytes(payload))
        except zenoh.ZError as exc:
            raise BusError(f"publish on {key} failed: {exc}") from None

    def has_subscribers(self, key: str) -> bool:
        """Whether any subscriber (here or remote) matches ``key`` now."""
        return bool(self._publisher(key).matching_status)

    def subscribe(self, key: str, cls: type[M], callback: Callable[[M], None]) -> Subscription:
        self._check_open()

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return  # the bus never deletes; nothing to decode
            self._rx.deliver(str(sample.key_expr), sample.payload.to_bytes(), cls, callback)

        return self._track(self._session.declare_subscriber(_keyexpr(key), on_sample))

    def serve(self, key: str, provider: Provider) -> Subscription:
        def answer() -> bytes | None:
            msg = self._rx.provide(key, provider)
            return None if msg is None else encode(msg)

        return self.serve_raw(key, answer)

    def serve_raw(self, key: str, answer: Callable[[], bytes | None]) -> Subscription:
        """Serve bytes as they are (a test hook for bad replies)."""
        self._check_open()
        ke = _keyexpr(key)

        def on_query(query: zenoh.Query) -> None:
            with query:  # dropping the query tells the querier this queryable is done
                try:
                    payload = answer()
                except Exception:
                    self._rx.error("provider", key, f"provider {_name(answer)}")
                    payload = None
                if payload is not None:
                    query.reply(ke, payload, encoding=ENCODING)

        return self._track(self._session.declare_queryable(ke, on_query))

    def get(self, key: str, cls: type[M], timeout: float = 1.0) -> M | None:
        self._check_open()
        try:
            replies = self._session.get(_keyexpr(key), timeout=_check_timeout(timeout))
            for reply in replies:
                sample = reply.ok
                if sample is None:
                    continue
                msg = self._rx.decode_reply(str(sample.key_expr), sample.payload.to_bytes(), cls)
                if msg is not None:
                    return msg
        except zenoh.ZError as exc:
            raise BusError(f"get on {key} failed: {exc}") from None
        return None

    def announce(self, key: str) -> Token:
        self._check_open()
        return self._track(self._session.liveliness().declare_token(_keyexpr(key)))

    def alive(self, prefix: str, timeout: float = 1.0) -> list[str]:
        self._check_open()
        ke = _keyexpr(_under(prefix))
        keys = set()
        try:
            for reply in self._session.liveliness().get(ke, timeout=_check_timeout(timeout)):
                if reply.ok is not None:
                    keys.add(str(reply.ok.key_expr))
        except zenoh.ZError as exc:
            raise BusError(f"liveliness query on {prefix} failed: {exc}") from None
        return sorted(keys)

    def watch_alive(self, prefix: str, callback: Callable[[str, bool], None]) -> Subscription:
        self._check_open()

        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                callback(key, sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                self._rx.error("callback", key, f"liveliness callback {_name(callback)}")

        sub = self._session.liveliness().declare_subscriber(
            _keyexpr(_under(prefix)), on_sample, history=True
        )
        return self._track(sub)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            handles, self._handles = list(self._handles), set()
            publishers, self._publishers = list(self._publishers.values()), {}
        for handle in handles:
            handle.undeclare()
        for pub in publishers:
            with contextlib.suppress(zenoh.ZError):
                pub.undeclare()  # type: ignore[no-untyped-call]
        self._session.close()  # type: ignore[no-untyped-call]
