"""Who may say and hear what in a run: per-run credentials and the router's access-control list.

Every process of a run gets its own Zenoh user name and a random password (:class:`Link`, handed
to the child with its other arguments, never through argv, the environment or the recording).
The run's routers require user/password authentication and enforce an ACL built from the key
space (:func:`acl`): an agent may publish only on its own keys (hello, done, state, event,
channel, stats, its outgoing radio) and subscribe only to what the lockstep protocol sends it;
the world, recorder and launcher have their own rules; only the launcher may publish
``control/stop``. Anything else is denied, so a client without credentials can neither connect,
read nor write.

Zenoh fixes the ACL when a router starts (templated rules are zenoh#2659, open), so agents that
join at run time, whose ids nobody knows in advance, draw from a pool of :data:`JOINERS`
identities allowed on any agent key *except* those of the processes known at the start. The world
still checks every message against the protocol (a Done for another agent, for a tick not being
played, ...) whatever the ACL let through.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import msgspec

from beaconswarm.bus import keys

#: Identities for agents that join at run time (the ACL cannot grow after the router starts).
JOINERS = 256
#: The fixed roles of a run besides its agents.
LAUNCHER, WORLD, RECORDER, OBSERVER = "launcher", "world", "recorder", "observer"

_ALL = ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
        "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]
#: Message kinds an agent publishes on ``<kind>/<its id>``.
AGENT_PUBLISHES = (keys.HELLO, keys.DONE, keys.STATE, keys.EVENT, keys.CHANNEL, keys.STATS)


class Link(msgspec.Struct, frozen=True):
    """Where a process connects and as whom: a router endpoint and one user's credentials."""

    endpoint: str
    user: str = ""
    password: str = ""

    def __repr__(self) -> str:  # a Link in a traceback or log must not show its secret
        return f"Link({self.endpoint!r}, user={self.user!r})"

    __str__ = __repr__


def endpoint_of(connect: str | Link) -> str:
    """The endpoint of ``connect`` (a plain endpoint string or a :class:`Link`)."""
    return connect.endpoint if isinstance(connect, Link) else connect


class Access:
    """The identities of one run and the ACL its routers enforce.

    ``agents``: the ids known at the start; ``routers``: names of the extra router processes.
    """

    def __init__(self, run: str, agents: Iterable[str], routers: Iterable[str] = (), joiners: int = JOINERS) -> None:
        self.run = run
        self.agents = list(agents)
        self.routers = list(routers)
        # Roles and agents get user names in two namespaces: an agent called "observer" or
        # "router1" is not the role of that name.
        self._roles = {name: f"sys.{name}" for name in (LAUNCHER, WORLD, RECORDER, OBSERVER, *self.routers)}
        self._passwords = {user: secrets.token_urlsafe(24) for user in (*self._roles.values(), *map(self.agent_user, self.agents))}
        self._joiners = [f"join.{k}" for k in range(joiners)]
        self._passwords.update({u: secrets.token_urlsafe(24) for u in self._joiners})
        self._next_joiner = 0
        #: The main router's Zenoh id: routers linked to it know it by this, not by a user name
        #: (user/password authentication is one-way: the connecting side proves who it is).
        self.router_zid = _zid()
        #: The extra routers' Zenoh ids: a router linked to another one than the main (a line or a
        #: mesh of routers, launcher.runner.TOPOLOGIES) knows that one by its id too.
        self.router_zids = {name: _zid() for name in self.routers}

    @staticmethod
    def agent_user(agent: str) -> str:
        """The user name of agent ``agent``."""
        return f"agent.{agent}"

    def role_user(self, role: str) -> str:
        """The user name of ``role`` (launcher, world, recorder, observer or an extra router)."""
        return self._roles[role]

    def link(self, endpoint: str, role: str) -> Link:
        """The credentials of ``role`` (launcher, world, recorder, observer, an extra router) at ``endpoint``."""
        user = self.role_user(role)
        return Link(endpoint, user, self._passwords[user])

    def agent_link(self, endpoint: str, agent: str) -> Link:
        """The credentials of agent ``agent`` (one known at the start) at ``endpoint``."""
        user = self.agent_user(agent)
        return Link(endpoint, user, self._passwords[user])

    def joiner(self, endpoint: str) -> Link:
        """A fresh identity for an agent that joins at run time (:data:`JOINERS` per run)."""
        if self._next_joiner >= len(self._joiners):
            raise RuntimeError(f"more than {len(self._joiners)} agents joined: no identity left for another")
        user = self._joiners[self._next_joiner]
        self._next_joiner += 1
        return Link(endpoint, user, self._passwords[user])

    @property
    def joiner_users(self) -> list[str]:
        """The user names of the pool of identities for agents that join at run time."""
        return list(self._joiners)

    def dictionary(self) -> str:
        """The routers' ``user:password`` dictionary (one line per identity)."""
        return "".join(f"{u}:{p}\n" for u, p in self._passwords.items())

    def router_settings(self) -> dict[str, Any]:
        """What a router of this run needs: the dictionary, the ACL, the main router's id and the
        extra routers' (``zids``: name -> id)."""
        return {"dictionary": self.dictionary(), "acl": acl(self), "zid": self.router_zid, "zids": dict(self.router_zids)}

    def observer_config(self, endpoint: str) -> dict[str, Any]:
        """A Zenoh client configuration (JSON5-compatible) that attaches as the run's observer:
        it may read every key of the run and publish nothing."""
        link = self.link(endpoint, OBSERVER)
        return {
            "mode": "client",
            "connect": {"endpoints": [endpoint]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"auth": {"usrpwd": {"user": link.user, "password": link.password}},
                          "shared_memory": {"enabled": False}},
        }


def _rule(rule_id: str, messages: list[str], flows: list[str], key_exprs: list[str], permission: str = "allow") -> dict[str, Any]:
    return {"id": rule_id, "permission": permission, "flows": flows, "messages": messages, "key_exprs": key_exprs}


def _named(run: str, kind: str, name: str) -> str:
    """``swarm/<run>/<kind>/<name>``, where ``name`` may be the wildcard ``*`` (any agent)."""
    return keys.key(run, kind, None if name == "*" else name) + ("/*" if name == "*" else "")


def _publishes(run: str, name: str) -> list[str]:
    own = [_named(run, kind, name) for kind in AGENT_PUBLISHES]
    radio = _named(run, keys.RADIO, name)
    return own + [radio, f"{radio}/*", f"{_named(run, keys.VIZ, name)}/**"]


def _private(run: str, name: str) -> list[str]:
    """What only ``name`` may hear: its leave, links row, readings and unicasts."""
    return [_named(run, keys.LEAVE, name), _named(run, keys.LINKS, name), _named(run, keys.SENSE, name),
            f"{keys.key(run, keys.RADIO)}/*/{name}"]


def _hears(run: str, name: str) -> list[str]:
    return [keys.key(run, keys.CONTROL, "end"), keys.wildcard(run, keys.RADIO), *_private(run, name)]


def _reads(rule_id: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Subscribe to ``key_exprs`` and be sent what is published there (and not publish there)."""
    return [_rule(rule_id, ["declare_subscriber"], ["ingress"], key_exprs), _rule(f"{rule_id}.sent", ["put"], ["egress"], key_exprs)]


def _writes(rule_id: str, key_exprs: list[str]) -> dict[str, Any]:
    return _rule(rule_id, ["put"], ["ingress"], key_exprs)


def _watches(rule_id: str, key_exprs: list[str]) -> list[dict[str, Any]]:
    """Follow the liveliness tokens under ``key_exprs`` (and not declare one there)."""
    return [_rule(rule_id, ["declare_liveliness_subscriber", "liveliness_query"], ["ingress"], key_exprs),
            _rule(f"{rule_id}.tokens", ["liveliness_token", "reply"], ["egress"], key_exprs)]


def _alive(rule_id: str, name_key: str) -> dict[str, Any]:
    return _rule(rule_id, ["liveliness_token"], ["ingress"], [name_key])


def _zid() -> str:
    """A random Zenoh id (16 bytes in hex)."""
    return f"{1 + secrets.randbelow(15):x}{secrets.token_hex(15)}"  # Zenoh refuses a leading 0


def acl(access: Access) -> dict[str, Any]:
    """The ``access_control`` section of the run's routers (default deny)."""
    run = access.run
    p = keys.prefix(run)
    ack = keys.key(run, keys.ACK, "recorder")
    alive = keys.wildcard(run, keys.ALIVE)
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []

    def grant(subject: str, users: list[str] | None, granted: list[dict[str, Any]], zids: list[str] | None = None) -> None:
        rules.extend(granted)
        subjects.append({"id": subject, **({"usernames": users} if users else {}), **({"zids": zids} if zids else {})})
        policies.append({"rules": [r["id"] for r in granted], "subjects": [subject]})


    def flush(rule_id: str) -> list[dict[str, Any]]:
        """Bus.flush_to_recorder: query the recorder's queryable, hear of it, get its reply."""
        return [_rule(rule_id, ["query"], ["ingress"], [ack]), _rule(f"{rule_id}.reply", ["reply", "declare_queryable"], ["egress"], [ack])]

    grant("launcher", [access.role_user(LAUNCHER)], [
        _writes("launcher.says", [keys.key(run, keys.HELLO, LAUNCHER), keys.key(run, keys.STATS, LAUNCHER),
                                  *(keys.key(run, keys.CONTROL, verb) for verb in keys.CONTROL_VERBS[LAUNCHER])]),
        *_reads("launcher.hears", [keys.key(run, keys.CLOCK), keys.wildcard(run, keys.JOIN), keys.wildcard(run, keys.CONTROL)]),
        *_watches("launcher.watches", [alive]),
    ])
    grant("world", [access.role_user(WORLD)], [
        _writes("world.says", [keys.key(run, keys.CLOCK), keys.key(run, keys.TRUTHS),
                               *(keys.wildcard(run, kind) for kind in (keys.SENSE, keys.LINKS, keys.LEAVE, keys.JOIN)),
                               keys.key(run, keys.HELLO, WORLD), keys.key(run, keys.STATS, WORLD),
                               *(keys.key(run, keys.CONTROL, verb) for verb in keys.CONTROL_VERBS[WORLD])]),
        *_reads("world.hears", [keys.wildcard(run, keys.DONE), keys.wildcard(run, keys.HELLO)]),
        *_watches("world.watches", [alive]),
        _alive("world.alive", keys.key(run, keys.ALIVE, WORLD)),
        *flush("world.flush"),
    ])
    grant("recorder", [access.role_user(RECORDER)], [
        *_reads("recorder.hears", [f"{p}/**"]),
        _rule("recorder.acks", ["declare_queryable", "query", "reply"], ["ingress", "egress"], [ack]),
        _alive("recorder.alive", keys.key(run, keys.ALIVE, RECORDER)),
    ])
    grant("observer", [access.role_user(OBSERVER)], [*_reads("observer.hears", [f"{p}/**"]), *_watches("observer.watches", [alive])])
    if access.routers:
        grant("routers", [access.role_user(r) for r in access.routers], [_rule("routers.all", _ALL, ["ingress", "egress"], [f"{p}/**"])])
    # A router knows the one it linked to by its Zenoh id (that one did not authenticate to it).
    grant("linked-routers", None, [_rule("linked-routers.all", _ALL, ["ingress", "egress"], [f"{p}/**"])],
          zids=[access.router_zid, *access.router_zids.values()])
    for agent in access.agents:
        grant(f"agent.{agent}", [access.agent_user(agent)], [
            _writes(f"agent.{agent}.says", _publishes(run, agent)),
            *_reads(f"agent.{agent}.hears", _hears(run, agent)),
            _alive(f"agent.{agent}.alive", keys.key(run, keys.ALIVE, agent)),
        ])
    agents = [access.agent_user(a) for a in access.agents] + access.joiner_users
    if agents:
        grant("agents", agents, [
            *_watches("agents.watch-world", [keys.key(run, keys.ALIVE, WORLD)]),
            *flush("agents.flush"),
        ])
    if access.joiner_users:
        known = [LAUNCHER, WORLD, RECORDER, OBSERVER, *access.routers, *access.agents]
        private = [k for name in known for k in _private(run, name)]
        grant("joiners", access.joiner_users, [
            _writes("joiners.says", _publishes(run, "*")),
            *_reads("joiners.hears", _hears(run, "*")),
            _alive("joiners.alive", keys.wildcard(run, keys.ALIVE)),
            # Deny wins over allow: a joiner may not speak, or hear what is private, as anyone
            # known at the start.
            _rule("joiners.not-others", ["put", "liveliness_token"], ["ingress"],
                  [k for name in known for k in (*_publishes(run, name), keys.key(run, keys.ALIVE, name))], permission="deny"),
            # (Not a "put" ingress: a joiner's unicast to ``b1`` travels on ``radio/<joiner>/b1``.)
            _rule("joiners.not-theirs", ["declare_subscriber"], ["ingress"], private, permission="deny"),
            _rule("joiners.not-theirs.sent", ["put"], ["egress"], private, permission="deny"),
        ])
    # A client's publisher drops a put until the router has told it of a matching subscriber
    # (writer-side filtering), and a subscription on ``swarm/<run>/**`` is not *included* in any
    # one key a process may write: everyone may hear of every subscription under the run.
    rules.append(_rule("matching", ["declare_subscriber"], ["egress"], [f"{p}/**"]))
    policies.append({"rules": ["matching"], "subjects": [subject["id"] for subject in subjects]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


@contextlib.contextmanager
def dictionary_file(text: str) -> Iterator[str]:
    """A private file holding ``text`` (the router reads its dictionary when it opens); removed
    as soon as the block ends, so the secrets do not outlive the router's start."""
    fd, path = tempfile.mkstemp(prefix="swarm-users-", suffix=".txt")
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)


def write_private(path: Path, config: dict[str, Any] | bytes) -> Path:
    """Write ``config`` (bytes as they are, else as JSON: valid JSON5) to ``path``, readable and
    writable by the user only, in a directory only the user can enter when it is new."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(config if isinstance(config, bytes) else json.dumps(config, indent=2).encode())
    return path
