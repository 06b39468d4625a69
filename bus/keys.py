"""The key space: the one place that names every Zenoh key of a run.

Everything a run publishes lives under ``swarm/<run>/``::

    swarm/<run>/clock                tick announcements (world -> all)            control plane
    swarm/<run>/sense/<agent>        sensor readings for one agent (world -> agent) control plane
    swarm/<run>/done/<agent>         agent finished a tick, with its commands and    control plane
                                     its estimate of itself
    swarm/<run>/radio/<agent>        radio broadcasts sent by <agent>              radio plane
    swarm/<run>/radio/<agent>/<dst>  radio transmissions from <agent> to <dst>     radio plane
    swarm/<run>/channel/<agent>      channel decisions taken by receiver <agent>   control plane
    swarm/<run>/hello/<process>      a process announces itself (once, at start)   control plane
    swarm/<run>/state/<agent>        estimated state of an agent (recordings made    control plane
                                     before it rode in its done)
    swarm/<run>/truth/<agent>        ground truth of one agent (world; recordings made  control plane
                                     before truths were batched)
    swarm/<run>/truths               ground truth of the agents at a tick, one message  control plane
                                     per tick (world)
    swarm/<run>/links/<agent>        one agent's row of the link table (world)     control plane
    swarm/<run>/stats/<process>      a process's final publish counters           control plane
    swarm/<run>/control/<verb>       stop (recorder finishes), crashed, stalled  control plane
    swarm/<run>/join/<agent>         an agent joins at run time (world)          control plane
    swarm/<run>/leave/<agent>        an agent leaves (world)                      control plane
    swarm/<run>/event/<agent>        what an agent's behaviour did and why (a design,  control plane
                                     an agreement, a placement): the record to verify
    swarm/<run>/alive/<process>      liveliness tokens                            (not recorded)
    swarm/<run>/ack/recorder         the recorder's queryable: a flush barrier     (not recorded)
    swarm/<run>/viz/...              visualization (Foxglove schemas)              control plane
    swarm/<run>/replay/clock         a replay's simulated time (swarm replay)
    swarm/<run>/replay/control       a replay's queryable: pause, resume, seek, rate, status

Outside every run, on the mesh that joins the hosts of runs across machines (``swarm host``)::

    swarm-hosts/<host>               a worker's liveliness token
    swarm-hosts/<host>/capacity      its queryable: cores, memory, the address it is reached at
    swarm-hosts/<host>/assign        its queryable: start a run's router on this host
    swarm-hosts/<host>/start         its queryable: start a run's agents on this host
    swarm-hosts/<host>/release       its queryable: stop a run's processes on this host
    swarm-runs/<run>                 the liveliness token of a launcher running ``run`` there
"""

from __future__ import annotations

ROOT = "swarm"

CLOCK = "clock"
SENSE = "sense"
DONE = "done"
RADIO = "radio"
CHANNEL = "channel"
HELLO = "hello"
STATE = "state"
TRUTH = "truth"
TRUTHS = "truths"
LINKS = "links"
STATS = "stats"
CONTROL = "control"
ALIVE = "alive"
ACK = "ack"
VIZ = "viz"
JOIN = "join"
LEAVE = "leave"
EVENT = "event"
REPLAY = "replay"

HOSTS_ROOT = "swarm-hosts"
RUNS_ROOT = "swarm-runs"
#: The queryables of a worker (``swarm-hosts/<host>/<verb>``).
HOST_VERBS = ("capacity", "assign", "start", "release")

#: Who publishes which ``control/<verb>``: the ACL lets no one else.
CONTROL_VERBS = {
    "launcher": ("stop", "exited"),
    "world": ("end", "crashed", "stalled", "refused", "quiet", "rejected", "fault", "killed", "energy"),
}

_VALID = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")


def check_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it is a safe single key chunk (no ``/``, ``*``, ``$``, ``?``, ``#``)."""
    if not name or not set(name) <= _VALID:
        raise ValueError(f"{what} {name!r} is not a valid key chunk (use letters, digits, '_', '-', '.')")
    return name


def prefix(run: str) -> str:
    """``swarm/<run>``: the prefix of every key of one run."""
    return f"{ROOT}/{check_name(run, 'run id')}"


def key(run: str, kind: str, name: str | None = None) -> str:
    """The key of one kind, optionally for one agent or process: ``swarm/<run>/<kind>[/<name>]``."""
    base = f"{prefix(run)}/{kind}"
    return base if name is None else f"{base}/{check_name(name)}"


def radio(run: str, src: str, dst: str = "*") -> str:
    """Key of a transmission of ``src``: ``radio/<src>`` for a broadcast (``dst == "*"``), else
    ``radio/<src>/<dst>`` (so that only the addressee, and the recorder, receive it)."""
    base = key(run, RADIO, src)
    return base if dst == "*" else f"{base}/{check_name(dst)}"


def radio_to(run: str, receiver: str) -> list[str]:
    """The key expressions a receiver subscribes: every broadcast and what is addressed to it."""
    return [f"{prefix(run)}/{RADIO}/*", f"{prefix(run)}/{RADIO}/*/{check_name(receiver)}"]


def wildcard(run: str, kind: str | None = None) -> str:
    """``swarm/<run>/**`` or ``swarm/<run>/<kind>/*`` (every agent of one kind)."""
    return f"{prefix(run)}/**" if kind is None else f"{prefix(run)}/{kind}/*"


def split(full_key: str) -> tuple[str, str, str | None]:
    """Split ``swarm/<run>/<kind>[/<name>]`` into ``(run, kind, name)``.

    Raises ``ValueError`` naming the key when it is not in the key space.
    """
    parts = full_key.split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        raise ValueError(f"key {full_key!r} is not under {ROOT}/<run>/")
    run, kind = parts[1], parts[2]
    name = "/".join(parts[3:]) or None
    return run, kind, name


def host(name: str, verb: str | None = None) -> str:
    """``swarm-hosts/<name>`` (a worker's token) or ``swarm-hosts/<name>/<verb>`` (its queryable)."""
    if verb is not None and verb not in HOST_VERBS:
        raise ValueError(f"host verb {verb!r} is not one of {', '.join(HOST_VERBS)}")
    base = f"{HOSTS_ROOT}/{check_name(name, 'host name')}"
    return base if verb is None else f"{base}/{verb}"


def hosts() -> str:
    """Every worker's liveliness token: ``swarm-hosts/*``."""
    return f"{HOSTS_ROOT}/*"


def run_on_mesh(run: str) -> str:
    """``swarm-runs/<run>``: a launcher's token on the mesh while it runs ``run``."""
    return f"{RUNS_ROOT}/{check_name(run, 'run id')}"
