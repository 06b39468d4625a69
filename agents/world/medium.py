"""The shared medium, world side: what the senders' radios do with the messages they are given.

Once per tick, for the transmissions of the tick before (what each ``Done`` listed, with the
sizes it gave), in canonical order (sender, seq), :meth:`Medium.transmit` decides three
sender-side facts the receivers cannot know (each needs every message of a sender, or every
position):

- **queueing** (``[radio.capacity]``, and a ``[[radio.links]]`` table's own ``bits_per_tick``
  for the unicasts on that link, after the sender's): each FIFO (:class:`bus.radio.SenderQueue`)
  gives a message its wait in ticks, or :data:`bus.channel.QUEUE_FULL`;
- **energy** (``[radio.energy]``, thesis Appendix A): a message sent costs its sender
  ``gamma b + beta b d^n`` (d: to its addressee, or to the farthest agent in range for a
  broadcast; 0 if none), and each agent it is addressed to (every one in range, for a
  broadcast) ``eta b`` for hearing it, whatever the channel then decides; a sender that has
  spent its ``budget`` sends nothing more (:data:`bus.channel.NO_ENERGY`, recorded once as
  ``control/energy``);
- **contention** (``[radio.collisions]``): how many transmissions each receiver heard in the
  tick (every message that left a radio whose sender is in range, whoever it was for).

The verdicts ride to each receiver in its row's links (:attr:`bus.channel.Link.queue`,
``contenders``); the decision stays the receiver's (:func:`bus.channel.decide`). Energy is
spent in the tick the message is handed to the radio, at the positions of the tick it is
decided at, like the rest of its channel conditions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import msgspec

from beaconswarm.agents import scenario as scn
from beaconswarm.bus import channel, radio


class Medium:
    """The senders' queues and energy ledgers across a run (module docstring)."""

    def __init__(self, radio_section: Any) -> None:
        self.radio = radio_section
        self.capacity = radio_section.capacity
        self.energy = radio_section.energy
        self.collisions = radio_section.collisions
        self.overrides = channel.Overrides(radio_section.links or ())
        self.active = any(m is not None for m in (self.capacity, self.energy, self.collisions)) or any(
            o.bits_per_tick is not None for o in radio_section.links or ())
        #: Whether the agents' Dones carry their messages' sizes (the receivers' model says when).
        self.sizes = channel.ReceiverModel(radio_section).sizes
        self._queues: dict[Any, radio.SenderQueue] = {}
        #: Per agent: joules spent sending and hearing, bits sent and heard.
        self.spent_tx: dict[str, float] = {}
        self.spent_rx: dict[str, float] = {}
        self.bits_tx: dict[str, int] = {}
        self.bits_rx: dict[str, int] = {}
        #: Agent -> the tick it ran out of energy at.
        self.depleted: dict[str, int] = {}

    def _queue(self, key: Any, bits_per_tick: int) -> radio.SenderQueue:
        queue = self._queues.get(key)
        if queue is None:
            queue = self._queues[key] = radio.SenderQueue(bits_per_tick, self.capacity.queue if self.capacity else scn.DEFAULT_QUEUE)
        return queue

    def _wait(self, sent_at: int, src: str, dst: str, bits: int) -> int:
        """The message's wait in its sender's queue, then in its link's own (if it has one).

        The sender's FIFO comes first: the ticks its messages leave it at never decrease, so the
        link's FIFO is offered them in order (a queue takes its ticks in order only)."""
        wait = 0
        if self.capacity is not None:
            wait = self._queue(src, self.capacity.bits_per_tick).offer(sent_at, [bits])[0]
            if wait < 0:
                return channel.QUEUE_FULL
        own = self.overrides.bits_per_tick(src, dst) if dst != "*" else None
        if own is not None:
            more = self._queue((src, dst), own).offer(sent_at + wait, [bits])[0]
            if more < 0:
                return channel.QUEUE_FULL
            wait += more
        return wait

    def transmit(self, tick: int, outbox: Sequence[tuple[str, int, str, int]],
                 receivers: dict[tuple[str, int], list[str]], table: channel.LinkTable,
                 ) -> tuple[dict[tuple[str, int], int], dict[str, int], list[tuple[str, float, float]]]:
        """Verdicts on the messages ``outbox`` (``(src, seq, dst, bits)``, sent at ``tick - 1``)
        decided at ``tick`` over ``table``: ``receivers[(src, seq)]`` is who must decide each.

        Returns ``(verdicts, contenders, depleted)``: (src, seq) -> wait in ticks (>= 0) or
        QUEUE_FULL / NO_ENERGY (only for messages with a verdict to give); receiver -> the
        transmissions it heard; the agents that ran out at this tick, with what they spent.
        """
        verdicts: dict[tuple[str, int], int] = {}
        on_air: list[str] = []
        depleted: list[tuple[str, float, float]] = []
        for src, seq, dst, bits in sorted(outbox):
            if src in self.depleted:
                verdicts[(src, seq)] = channel.NO_ENERGY
                continue
            wait = self._wait(tick - 1, src, dst, bits) if (self.capacity is not None or self.overrides.by_pair) else 0
            if wait < 0:
                verdicts[(src, seq)] = wait
                continue
            if wait:
                verdicts[(src, seq)] = wait
            on_air.append(src)
            if self.energy is not None:
                heard = receivers.get((src, seq), [])
                self._charge(tick, src, dst, bits, heard, table, depleted)
        contenders: dict[str, int] = {}
        if self.collisions is not None:
            for src in on_air:
                for receiver in table.hearers(src):
                    contenders[receiver] = contenders.get(receiver, 0) + 1
        return verdicts, contenders, depleted

    def _charge(self, tick: int, src: str, dst: str, bits: int, heard: Sequence[str], table: channel.LinkTable,
                depleted: list[tuple[str, float, float]]) -> None:
        """Appendix A's costs of one message sent (module docstring)."""
        e = self.energy
        if dst == "*":
            reach = [table.pair(src, r) for r in table.hearers(src)]
            distance = max((float(table.distance[m]) for m in reach if m is not None), default=0.0)
        else:
            m = table.pair(src, dst)
            distance = float(table.distance[m]) if m is not None else 0.0
        self.spent_tx[src] = self.spent_tx.get(src, 0.0) + float(
            radio.tx_energy(bits, distance, gamma=e.gamma, beta=e.beta, exponent=e.exponent))
        self.bits_tx[src] = self.bits_tx.get(src, 0) + bits
        for receiver in heard:
            self.spent_rx[receiver] = self.spent_rx.get(receiver, 0.0) + float(radio.rx_energy(bits, eta=e.eta))
            self.bits_rx[receiver] = self.bits_rx.get(receiver, 0) + bits
        for agent in (src, *heard):
            if agent not in self.depleted and self.spent(agent) >= e.budget:
                self.depleted[agent] = tick
                depleted.append((agent, self.spent_tx.get(agent, 0.0), self.spent_rx.get(agent, 0.0)))

    def spent(self, agent: str) -> float:
        """Joules ``agent`` has spent on its radio so far."""
        return self.spent_tx.get(agent, 0.0) + self.spent_rx.get(agent, 0.0)

    def ledger(self) -> dict[str, dict[str, float | int | None]]:
        """Per agent that used its radio: ``tx`` and ``rx`` (J), ``bits_tx``, ``bits_rx``,
        ``depleted`` (the tick it ran out at, or None)."""
        agents = sorted(set(self.spent_tx) | set(self.spent_rx))
        return {a: {"tx": self.spent_tx.get(a, 0.0), "rx": self.spent_rx.get(a, 0.0), "bits_tx": self.bits_tx.get(a, 0),
                    "bits_rx": self.bits_rx.get(a, 0), "depleted": self.depleted.get(a)} for a in agents}


def rows_with(links: dict[str, channel.Link], messages: Sequence[tuple[str, int]],
              verdicts: dict[tuple[str, int], int], heard: int) -> dict[str, channel.Link]:
    """A receiver's links with the medium's facts: each sender's verdicts on its messages in
    the row (seq order; only if one has a verdict) and the transmissions the receiver heard."""
    out = {}
    for src, link in links.items():
        mine = [verdicts.get((s, q), 0) for s, q in messages if s == src]
        changes: dict[str, Any] = {}
        if any(mine):
            changes["queue"] = tuple(mine)
        if heard:
            changes["contenders"] = heard
        out[src] = msgspec.structs.replace(link, **changes) if changes else link
    return out

