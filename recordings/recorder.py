"""The recorder process: every message of a run, written to MCAP, none lost.

:func:`record` is the body of the recorder process. A Zenoh client session subscribes to
``swarm/<run>/**`` into a FIFO that Zenoh fills without ever waiting (under
``CongestionControl.BLOCK`` a stalled subscriber back-pressures the whole run, and Zenoh closes
a link stalled for seconds). The calling thread drains the FIFO into a
:class:`~recordings.writer.RecordingWriter`: ``log_time`` is the payload's ``sim_ns``,
``publish_time`` the sample's HLC time.

Stopping (runtime contract 4): every process publishes ``stats/<process>`` — how many messages
it published per key — just before it exits, then the launcher publishes ``control/stop``. After
the stop the recorder keeps writing until every process that said ``hello`` has sent its
``Stats`` (or was reported ``control/exited`` / ``control/crashed``) and every key has at least
the published count on file, or nothing arrived for ``stop_timeout`` seconds;
shortfalls are written into the file as ``shortfall`` metadata. SIGTERM finishes the file at
once (with what has arrived); SIGINT counts as a stop request. SIGKILL loses only the open
chunk: it is written when full (~1 MiB) or a second old, whichever comes first.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec

from beaconswarm.bus import codec, keys, messages
from beaconswarm.recordings.writer import RecordingWriter

STOP_TIMEOUT = 10.0
#: Wall seconds a message may wait in the open chunk before the chunk is written anyway.
FLUSH_S = 1.0


class _Stamp(msgspec.Struct):
    """The part of every message the recorder reads: its simulated time (other fields ignored)."""

    sim_ns: int | None = None




class _Process(msgspec.Struct):
    """The part of a ``Control`` message the recorder reads."""

    process: str = ""


#: ``control/<verb>`` saying a process is gone without (necessarily) having sent its Stats
#: (``killed``: by a scripted fault; a restarted agent's fresh process says hello again).
GONE_VERBS = ("exited", "crashed", "killed")

_stamp = msgspec.json.Decoder(_Stamp)
# Stats and hellos are decoded whole: one that is not a whole message is no process's.
_published = codec.decoder(messages.Stats)
_hello = codec.decoder(messages.Hello)
_process = msgspec.json.Decoder(_Process)
_MAX_TIME = (1 << 64) - 1


def sim_ns_of(data: bytes) -> int | None:
    """The simulated time a message carries (its ``sim_ns``), or ``None`` if it has none or is malformed."""
    try:
        sim_ns = _stamp.decode(data).sim_ns
    except msgspec.DecodeError:
        return None
    return sim_ns if sim_ns is not None and 0 <= sim_ns <= _MAX_TIME else None


class Completeness:
    """Bookkeeping of the stop protocol: who said hello, who sent Stats, what is still missing."""

    def __init__(self, run: str) -> None:
        self._hello = keys.key(run, keys.HELLO) + "/"
        self._stats = keys.key(run, keys.STATS) + "/"
        self._stop = keys.key(run, keys.CONTROL, "stop")
        self._gone = tuple(keys.key(run, keys.CONTROL, verb) for verb in GONE_VERBS)
        self.processes: set[str] = set()
        self.gone: set[str] = set()
        self.published: dict[str, dict[str, int]] = {}
        self.expected: dict[str, int] = {}  # key -> messages published on it, summed over processes
        self.stop_requested = False
        self.malformed_stats = 0
        self.rejected = 0  # hellos and Stats not of the process their key names

    def observe(self, key: str, data: bytes) -> None:
        """Note a control message (hello, stats, stop); any other key is ignored."""
        if key.startswith(self._hello):
            # Only a process's own hello makes it one the stop waits for (garbage on hello/<x>
            # must not hold the recording open, or mark it incomplete).
            process = key[len(self._hello):]
            try:
                said = _hello.decode(data).id
            except (msgspec.DecodeError, msgspec.ValidationError):
                said = None
            if said != process:
                self.rejected += 1
                return
            self.processes.add(process)
            self.gone.discard(process)  # a restarted agent's fresh process: its Stats will come
        elif key.startswith(self._stats):
            process = key[len(self._stats):]
            try:
                stats = _published.decode(data)
            except (msgspec.DecodeError, msgspec.ValidationError):
                self.malformed_stats += 1
                return
            if stats.process != process:
                self.rejected += 1
                return
            counts = dict(stats.published)
            # Incremental (a run ends with one Stats per process: summing all of them each time
            # is quadratic in the number of processes).
            for k, n in self.published.get(process, {}).items():
                self.expected[k] -= n
            self.published[process] = counts
            for k, n in counts.items():
                self.expected[k] = self.expected.get(k, 0) + n
        elif key == self._stop:
            self.stop_requested = True
        elif key in self._gone:
            try:
                self.gone.add(_process.decode(data).process)
            except msgspec.DecodeError:
                pass

    def missing_stats(self) -> list[str]:
        """Processes that said hello, are not reported gone and have not sent their Stats yet."""
        return sorted(self.processes - self.gone - self.published.keys())

    def shortfall(self, recorded: dict[str, int]) -> dict[str, tuple[int, int]]:
        """``{key: (recorded, published)}`` for every key with fewer messages on file than published."""
        return {k: (recorded.get(k, 0), n) for k, n in sorted(self.expected.items()) if recorded.get(k, 0) < n}

    def complete(self, recorded: dict[str, int]) -> bool:
        return not self.missing_stats() and not self.shortfall(recorded)


def hlc_ns(timestamp: Any) -> int:
    """Unix ns of a Zenoh HLC timestamp (``None`` — an untimestamped sample — gives the local clock)."""
    if timestamp is None:
        return time.time_ns()
    return timestamp.get_time_as_ntp64().as_nanos()


class Sink:
    """Writes ``(key, payload, timestamp)`` samples into a recording and runs the stop protocol."""

    def __init__(self, writer: RecordingWriter, run: str) -> None:
        self.writer = writer
        self.completeness = Completeness(run)
        self.malformed = 0
        self.sim_ns = 0
        self.first_wall_ns: int | None = None
        self.last_wall_ns: int | None = None
        self._watch = tuple(keys.key(run, kind) + "/" for kind in (keys.HELLO, keys.STATS, keys.CONTROL))

    def write(self, key: str, data: bytes, timestamp: Any) -> None:
        try:
            sim_ns = _stamp.decode(data).sim_ns
        except msgspec.DecodeError:
            sim_ns = None
            self.malformed += 1
        if sim_ns is None or not 0 <= sim_ns <= _MAX_TIME:
            sim_ns = self.sim_ns
        else:
            self.sim_ns = sim_ns
        self.writer.add(key, sim_ns, hlc_ns(timestamp), data)
        if key.startswith(self._watch):
            self.completeness.observe(key, data)
        else:
            # Wall span of the data messages (without the stop protocol's): the benchmark's clock.
            self.last_wall_ns = time.time_ns()
            if self.first_wall_ns is None:
                self.first_wall_ns = self.last_wall_ns

    def summary(self, reason: str) -> dict[str, str]:
        c = self.completeness
        return {
            "messages": str(self.writer.message_count),
            "malformed": str(self.malformed),
            "malformed_stats": str(c.malformed_stats),
            "rejected": str(c.rejected),
            "stopped_by": reason,
            "complete": str(c.complete(self.writer.counts)).lower(),
            "missing_stats": ",".join(c.missing_stats()),
            "first_wall_ns": str(self.first_wall_ns or 0),
            "last_wall_ns": str(self.last_wall_ns or 0),
        }


class Intake:
    """Samples queued by Zenoh itself (a ``FifoChannel``) and pulled by the recording thread.

    Zenoh's receive thread never runs Python, so it never waits for the GIL while the writer
    works (a Python callback + ``SimpleQueue`` measured up to 2x slower under load, and can
    back-pressure the whole run). ``capacity`` is far above any backlog a run makes: a full
    FIFO would block the receive thread, and a link blocked past the lease is closed.
    """

    def __init__(self, session: Any, key_expr: str, capacity: int = 1 << 24) -> None:
        import zenoh

        self._subscriber = session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._try_recv = self._subscriber.try_recv

    def pending(self) -> tuple[str, bytes, Any] | None:
        sample = self._try_recv() if self._try_recv is not None else None
        if sample is None:
            return None
        return str(sample.key_expr), sample.payload.to_bytes(), sample.timestamp

    def receive(self) -> tuple[str, bytes, Any] | None:
        item = self.pending()
        if item is None:
            time.sleep(0.001)
        return item

    def close(self) -> None:
        # What is still queued cannot be read once the subscriber is undeclared: drained before.
        self._try_recv = None
        self._subscriber.undeclare()


def drain(intake: Any, sink: Sink, *, should_finish: Callable[[bool], str | None]) -> str:
    """Write samples from ``intake`` until ``should_finish(idle)`` names a reason; returns it.

    ``should_finish(True)`` is asked when nothing arrived for a moment, ``should_finish(False)``
    after each message once a stop was requested.

    Everything already queued when the reason appears is written too.
    """
    receive = intake.receive
    write = sink.write
    flushed = time.monotonic()
    since = 0
    while True:
        item = receive()
        if item is None or since >= 4096:
            # A slow run must not keep minutes of messages in the open chunk: a killed recorder
            # loses only that chunk, so it is written at least every FLUSH_S.
            since = 0
            if time.monotonic() - flushed > FLUSH_S:
                sink.writer.flush()
                flushed = time.monotonic()
        if item is None:
            reason = should_finish(True)
            if reason is not None:
                break
            continue
        since += 1
        write(*item)
        # After a stop, ask often enough to finish promptly, not per message (it sums every key).
        if sink.completeness.stop_requested and not since & 63:
            reason = should_finish(False)
            if reason is not None:
                break
    while (item := intake.pending()) is not None:
        write(*item)
    return reason


def record(*, connect: str, run: str, path: Path, metadata: dict[str, str], attachments: dict[str, bytes],
           stop_timeout: float = STOP_TIMEOUT) -> None:
    """Record run ``run`` from the Zenoh router at ``connect`` into ``path`` until told to stop.

    ``metadata`` becomes the ``run`` metadata record (scenario name, seed, package versions),
    ``attachments`` are stored by name (the scenario TOML). Returns once the file is finished.
    """
    import zenoh

    from beaconswarm.bus.session import config

    writer = RecordingWriter(Path(path))
    writer.add_metadata("run", {"run": run, **metadata})
    for name, data in attachments.items():
        writer.add_attachment(name, data, media_type="application/toml" if name.endswith(".toml") else "application/octet-stream")
    sink = Sink(writer, run)
    signalled: list[str] = []
    progress: list[float] = []  # when the last message arrived since the stop request

    def should_finish(idle: bool) -> str | None:
        if "SIGTERM" in signalled:
            return "SIGTERM"
        if not (sink.completeness.stop_requested or signalled):
            return None
        now = time.monotonic()
        if not progress or not idle:
            progress[:] = [now]
        if sink.completeness.complete(writer.counts):
            return signalled[0] if signalled else "control/stop"
        # Time out only when nothing arrives any more: a backlog still draining is progress.
        if now - progress[0] > stop_timeout:
            return "timeout"
        return None

    previous = _install_signals(signalled)
    session = zenoh.open(config(mode="client", connect=connect))
    try:
        source = Intake(session, keys.wildcard(run))
        # Flush barrier for exiting processes (bus.session.Bus.flush_to_recorder): a query that
        # reaches us has come behind every sample its sender published before it.
        ack_key = keys.key(run, keys.ACK, "recorder")
        ack = session.declare_queryable(ack_key, lambda query: query.reply(ack_key, b""))
        token = session.liveliness().declare_token(keys.key(run, keys.ALIVE, "recorder"))
        try:
            reason = drain(source, sink, should_finish=should_finish)
        finally:
            source.close()
            ack.undeclare()
        shortfall = sink.completeness.shortfall(writer.counts)
        if shortfall:
            writer.add_metadata("shortfall", {k: f"recorded {r} of {p} published" for k, (r, p) in shortfall.items()})
        writer.add_metadata("recorder", sink.summary(reason))
        writer.close()
        token.undeclare()
    finally:
        writer.close()
        session.close()
        _restore_signals(previous)


def _install_signals(signalled: list[str]) -> dict[int, Any]:
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum: int, _frame: Any) -> None:
        signalled.append("SIGTERM" if signum == signal.SIGTERM else "SIGINT")

    return {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}


def _restore_signals(previous: dict[int, Any]) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
