"""Recorder throughput beside a bare Zenoh subscriber, measured in one run on a loopback router.

A bare subscriber on ``swarm/<run>/**`` that only counts and the real recorder process writing
MCAP subscribe to the same run at the same time; ``publishers`` processes then publish as fast
as Zenoh's ``BLOCK`` congestion control lets them for ``seconds``. Each side's rate is its data
messages / (last - first arrival; for the recorder: first to last write), so both are measured
under the same load; ``lost`` is published (the publishers' Stats) minus received (for the
recorder: minus what the finished file holds).

Run standalone: ``python -m beaconswarm.launcher.lab.bench._recorder [--publishers 4] [--seconds 2]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from beaconswarm.bus import keys, session as bus_session
from beaconswarm.recordings import loopback


def bare_subscriber(connect: str, run: str, out: Any) -> None:
    """Process body: count every sample on ``swarm/<run>/**`` until the stop protocol completes."""
    import zenoh

    from beaconswarm.recordings.recorder import Completeness

    session = zenoh.open(bus_session.config(mode="client", connect=connect))
    counts: dict[str, int] = {}
    first: list[int] = []
    last = [0]
    watch = tuple(keys.key(run, kind) + "/" for kind in (keys.HELLO, keys.STATS, keys.CONTROL))
    completeness = Completeness(run)
    changed = threading.Event()

    def on_sample(sample: Any) -> None:
        key = str(sample.key_expr)
        counts[key] = counts.get(key, 0) + 1
        if key.startswith(watch):
            completeness.observe(key, sample.payload.to_bytes())
            changed.set()
        else:
            last[0] = time.perf_counter_ns()
            if not first:
                first.append(last[0])

    try:
        subscriber = session.declare_subscriber(keys.wildcard(run), on_sample)
        token = session.liveliness().declare_token(keys.key(run, keys.ALIVE, "bare"))
        deadline = None
        while True:
            changed.wait(0.1)
            changed.clear()
            if completeness.stop_requested:
                deadline = deadline or time.monotonic() + 10.0
                if completeness.complete(dict(counts)) or time.monotonic() > deadline:
                    break
        subscriber.undeclare()
        token.undeclare()
        out.put({"counts": dict(counts), "seconds": (last[0] - first[0]) / 1e9 if first else 0.0})
    finally:
        session.close()


def _publish(ctx: Any, session: Any, endpoint: str, run: str, publishers: int, seconds: float) -> dict[str, int]:
    """Run the publishers (all start on one signal); returns what their Stats say they published."""
    go = ctx.Event()
    procs = [ctx.Process(target=loopback.publisher, args=(endpoint, run, f"p{i}", 0, seconds, go))
             for i in range(publishers)]
    published: dict[str, int] = {}
    senders: set[str] = set()

    def on_stats(sample: Any) -> None:
        payload = json.loads(sample.payload.to_bytes())
        senders.add(payload["process"])
        published.update(payload["published"])

    listener = session.declare_subscriber(keys.wildcard(run, keys.STATS), on_stats)
    try:
        for p in procs:
            p.start()
        time.sleep(0.5 + 0.1 * publishers)  # connections up before the clock starts
        go.set()
        for p in procs:
            p.join(seconds + 60)
        deadline = time.monotonic() + 10
        while len(senders) < publishers and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        listener.undeclare()
        for p in procs:
            if p.is_alive():
                p.kill()
    return published


def writer_capacity(messages_: int = 50_000) -> float:
    """Messages/s of the recorder's write path alone (sim-time decode + MCAP), no Zenoh, in-process."""
    from beaconswarm.bus import messages
    from beaconswarm.bus.codec import encode
    from beaconswarm.recordings.recorder import Sink
    from beaconswarm.recordings.writer import RecordingWriter

    body = messages.PositionReply(position=(1.25, -1.5), variance=0.01)
    samples = [(keys.key("cap", keys.RADIO, f"p{i % 4}"),
                encode(messages.Radio(sim_ns=i * 1000, src=f"p{i % 4}", seq=i, tick=i, dst="*", body=body)), None)
               for i in range(messages_)]
    with tempfile.TemporaryDirectory() as tmp:
        writer = RecordingWriter(Path(tmp) / "capacity.mcap")
        sink = Sink(writer, "cap")
        start = time.perf_counter()
        for key, data, timestamp in samples:
            sink.write(key, data, timestamp)
        writer.close()
        return messages_ / (time.perf_counter() - start)


def recorder_throughput(publishers: int = 4, seconds: float = 2.0) -> dict:
    """Messages/s of the recorder and of a bare subscriber on the same run, and messages lost.

    Both subscribe at once, so both see the same publishers, router and machine load.
    """
    from beaconswarm.recordings import reader
    from beaconswarm.recordings.recorder import record

    ctx = loopback.context()
    run = "bench"
    result: dict[str, Any] = {"publishers": publishers, "seconds": seconds}
    with bus_session.router() as endpoint, bus_session.client(endpoint) as session, \
            tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        out = ctx.Queue()
        bare = ctx.Process(target=bare_subscriber, args=(endpoint, run, out))
        rec = ctx.Process(target=record, kwargs=dict(connect=endpoint, run=run, path=path,
                                                     metadata={"scenario": "bench"}, attachments={}))
        try:
            for process, name in ((bare, "bare"), (rec, "recorder")):
                process.start()
                loopback.wait_alive(session, keys.key(run, keys.ALIVE, name))
            published = _publish(ctx, session, endpoint, run, publishers, seconds)
            loopback.publish_stop(session, run)
            got = out.get(timeout=60)
            rec.join(60)
        finally:
            for process in (bare, rec):
                process.join(5)
                if process.is_alive():
                    process.kill()
        sent = sum(published.values())
        received = sum(got["counts"].get(k, 0) for k in published)
        result["bare"] = {"published": sent, "received": received, "lost": sent - received,
                          "msgs_per_s": received / got["seconds"] if got["seconds"] else 0.0}
        with reader.open_recording(path) as mcap:
            summary = mcap.get_summary()
            assert summary is not None and summary.statistics is not None
            by_topic = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        meta = reader.metadata(path)
        info = meta["recorder"]
        span = (int(info["last_wall_ns"]) - int(info["first_wall_ns"])) / 1e9
        recorded = sum(by_topic.get(k, 0) for k in published)
        result["recorder"] = {"published": sent, "received": recorded, "lost": sent - recorded,
                              "msgs_per_s": recorded / span if span > 0 else 0.0,
                              "file_bytes": path.stat().st_size, "stopped_by": info["stopped_by"],
                              "missing_stats": info["missing_stats"], "shortfall": meta.get("shortfall", {})}
    bare_rate, rec_rate = result["bare"]["msgs_per_s"], result["recorder"]["msgs_per_s"]
    result.update(bare_msgs_per_s=bare_rate, recorder_msgs_per_s=rec_rate,
                  ratio=rec_rate / bare_rate if bare_rate else 0.0, lost=result["recorder"]["lost"],
                  writer_msgs_per_s=writer_capacity(20_000 if seconds < 1 else 100_000))
    return result


def format_table(result: dict) -> str:
    rows = [f"recorder throughput: {result['publishers']} publishers x {result['seconds']} s, loopback router",
            f"{'':10} {'msgs/s':>10} {'published':>10} {'received':>10} {'lost':>6}"]
    for name in ("bare", "recorder"):
        r = result[name]
        rows.append(f"{name:10} {r['msgs_per_s']:10.0f} {r['published']:10d} "
                    f"{r['received']:10d} {r['lost']:6d}")
    rows.append(f"ratio recorder / bare = {result['ratio']:.2f} (target >= 0.8, lost = 0)")
    rows.append(f"write path alone (no Zenoh): {result['writer_msgs_per_s']:.0f} msgs/s")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--publishers", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    result = recorder_throughput(args.publishers, args.seconds)
    print(json.dumps(result, indent=2) if args.json else format_table(result))


if __name__ == "__main__":
    main()
