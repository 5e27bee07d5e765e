"""Who may publish on a node's inputs: the rule, ROS-free (the nodes' wrapper is
:class:`los_mpc_guidance.nodes.common.Trust`; the whole rule: docs/security.md).

Every input topic of a node has a *trusted* publisher, a node's fully qualified name
(``trusted.planner``, ``trusted.autopilot``, ``trusted.plant``, ... resolved in the node's
namespace; ``''`` accepts any publisher). The node keeps what the ROS graph says about the
topic's publishers - ``(fully qualified node name, endpoint GID)`` of each, and how many writers
its subscription has matched - and asks :meth:`TrustedSource.accept` for every message:

- with the writer's GID (the node takes its messages through ``nodes/gid_take.py``): the source
  *pins* the GID of the trusted node's writer as soon as the graph shows exactly one writer of
  the trusted name on the topic (in lockstep a node announces ``ready`` only once every input is
  pinned, so the pins are fixed at the start barrier). From then on a message is used iff it
  comes from the pinned writer; any other writer's message is dropped and counted (per foreign
  node) without touching the pinned stream. The pin moves to another writer only when the
  pinned writer has left the graph (its node was restarted) and exactly one writer of the
  trusted name is in the graph then (:meth:`TrustedSource.repin`); while two writers of the
  trusted name are on the topic (:meth:`TrustedSource.duplicates`: an impostor with the trusted
  node's fully qualified name) nothing is re-pinned.
- without it (rclpy's own take: Jazzy's ``message_info`` has no writer identity), a message
  cannot be attributed to one writer: it is used iff every writer matched on the topic belongs
  to the trusted node. While another node publishes there, *no* message on that topic is used
  - the node falls back as for a silent input (mu = 0 after ``mu_timeout``, zero thrust after
  ``cmd_timeout``), which is safe, instead of taking commands that may be the foreign node's.

A writer the subscription has matched but the graph cannot name yet (not in the graph, or named
``_NODE_NAME_UNKNOWN_`` until its node's discovery information arrives) counts as foreign for
the messages - they are not used - but is reported only once it has stayed unnamed for
:data:`UNNAMED_GRACE_S`: a trusted node that has just started is not an error. Node
names are not authenticated: a malicious process can take the trusted name, which is why a
second node of a stack node's fully qualified name is refused (:func:`duplicate_nodes`). Only
SROS2 authenticates publishers.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable

#: the name of a writer matched by the subscription but not (yet) named in the graph
UNNAMED = '<unnamed publisher>'
#: the node name the ROS graph gives an endpoint before its node's discovery info arrived
GRAPH_UNKNOWN = '_NODE_NAME_UNKNOWN_'
#: s an unnamed writer may stay unnamed before it is reported
UNNAMED_GRACE_S = 3.0


def fully_qualified(name: str, namespace: str) -> str:
    """``name`` as a fully qualified node name: as given when it starts with ``/``, else in
    ``namespace`` (``'autopilot'`` in ``/ship`` is ``/ship/autopilot``; ``''`` stays ``''``)."""
    if not name or name.startswith('/'):
        return name
    return namespace.rstrip('/') + '/' + name


def duplicate_nodes(graph: Iterable[tuple[str, str]], names: Iterable[str]) -> list[str]:
    """The fully qualified ``names`` that more than one node of the graph
    (``(name, namespace)`` pairs, as ``Node.get_node_names_and_namespaces`` lists them) has."""
    count = Counter(fully_qualified(n, ns) for n, ns in graph)
    return sorted({n for n in names if n and count[n] > 1})


def short_gid(gid: bytes) -> str:
    """A writer GID as hex, for messages (the bytes the graph lists as ``endpoint_gid``)."""
    return bytes(gid).hex()


@dataclass
class TrustedSource:
    """The trusted publisher of one topic and what is known of its publishers."""

    topic: str
    trusted: str
    #: endpoint GID -> node name, of every publisher on the topic but the node itself
    publishers: dict[bytes, str] = field(default_factory=dict)
    #: writers matched by the subscription (``Subscription.get_publisher_count``)
    matched: int = 0
    foreign_dropped: int = 0
    #: foreign node -> messages dropped while it published (attributed to all foreign ones
    #: when the message carries no GID); see :attr:`dropped_by`
    _dropped_named: Counter[str] = field(default_factory=Counter)
    #: drops of writers (GID) the graph did not name yet: named by :attr:`dropped_by` once it
    #: does (a writer's data can arrive before its node's graph entry)
    _dropped_unnamed: Counter[bytes] = field(default_factory=Counter)
    #: foreign publishers already reported (the node logs each once)
    reported: set[str] = field(default_factory=set)
    #: since when (caller's clock, s) a writer has been unnamed, None while all are named
    unnamed_since: float | None = None
    #: the GID of the trusted node's writer whose messages are used (None: not pinned yet)
    pinned: bytes | None = None
    #: how often the pin moved to a new writer of the trusted node (a restarted node)
    repinned: int = 0
    #: whether messages come with their writer's GID (set by the node once it knows)
    with_gid: bool = False

    def update(self, endpoints: Iterable[tuple[str, bytes]], matched: int | None = None,
               now: float = 0.0) -> list[str]:
        """New graph information (at ``now``, a steady clock in s); returns the foreign
        publishers to report that were not reported before. Pins the trusted writer when it can
        (:meth:`repin`)."""
        self.publishers = {bytes(gid): (UNNAMED if name == GRAPH_UNKNOWN else name)
                           for name, gid in endpoints}
        if matched is not None:
            self.matched = matched
        self.repin()
        if UNNAMED in self.foreign():
            if self.unnamed_since is None:
                self.unnamed_since = now
        else:
            self.unnamed_since = None
            self.reported.discard(UNNAMED)
        new = [n for n in self.reportable(now) if n not in self.reported]
        self.reported.update(new)
        return new

    @property
    def dropped_by(self) -> Counter[str]:
        """Foreign node -> messages dropped from it, with the graph's names as they are now: a
        writer dropped before the graph named it counts as :data:`UNNAMED` only while it still
        has no name."""
        out = Counter(self._dropped_named)
        for gid, k in self._dropped_unnamed.items():
            name = self.publishers.get(gid, UNNAMED)
            out[f'{name} (not the pinned writer)' if name == self.trusted else name] += k
        return out

    def trusted_writers(self) -> list[bytes]:
        """The GIDs of the writers on the topic whose node has the trusted name (sorted)."""
        return sorted(g for g, n in self.publishers.items() if n == self.trusted)

    def duplicates(self) -> list[bytes]:
        """More than one writer of the trusted name on the topic (an impostor that took the
        trusted node's fully qualified name): their GIDs; [] otherwise."""
        w = self.trusted_writers()
        return w if len(w) > 1 else []

    def repin(self) -> bool:
        """Pin the trusted node's writer: when nothing is pinned, or the pinned writer has left
        the graph, and exactly one writer of the trusted name is on the topic. True if the pin
        changed (``repinned`` counts the moves after the first pin)."""
        if not self.trusted or (self.pinned is not None and self.pinned in self.publishers):
            return False
        w = self.trusted_writers()
        if len(w) != 1:
            return False
        if self.pinned is not None:
            self.repinned += 1
        self.pinned = w[0]
        return True

    def reportable(self, now: float) -> list[str]:
        """:meth:`foreign`, without an unnamed writer within its grace period."""
        grace = self.unnamed_since is None or now - self.unnamed_since < UNNAMED_GRACE_S
        return [n for n in self.foreign() if not (n == UNNAMED and grace)]

    def foreign(self) -> list[str]:
        """The publishers that may not command here (sorted; :data:`UNNAMED` for writers matched
        but not in the graph). With GIDs, a second writer of the trusted name is foreign too
        (listed as ``<name> (not the pinned writer)``)."""
        if not self.trusted:
            return []
        out = sorted({n for n in self.publishers.values()
                      if n != self.trusted and n != UNNAMED})
        if self.with_gid and self.pinned is not None and self.duplicates():
            out.append(f'{self.trusted} (not the pinned writer)')
        if self.matched > len(self.publishers) or UNNAMED in self.publishers.values():
            out.append(UNNAMED)
        return out

    def knows(self, gid: bytes) -> bool:
        return bytes(gid) in self.publishers

    def accept(self, gid: bytes | None = None) -> bool:
        """Whether a message (from the writer ``gid``, if known) may be used; counts a drop."""
        if not self.trusted:
            return True
        if gid is not None:
            gid = bytes(gid)
            if gid == self.pinned:
                return True
            if self.pinned is None or self.pinned not in self.publishers:
                if self.repin() and gid == self.pinned:
                    return True
            self.foreign_dropped += 1
            if gid in self.publishers:
                name = self.publishers[gid]
                self._dropped_named[f'{name} (not the pinned writer)' if name == self.trusted
                                    else name] += 1
            else:
                self._dropped_unnamed[gid] += 1
            return False
        foreign = self.foreign()
        if not foreign:
            return True
        self._drop(foreign)
        return False

    def _drop(self, names: list[str]) -> None:
        self.foreign_dropped += 1
        for name in names:
            self._dropped_named[name] += 1


def ready_writer_ok(announced: str, writer: str | None, namespace: str) -> bool:
    """``stack/ready``: whether an announcement for the node ``announced`` (a bare name, as the
    nodes announce themselves) may be believed from a writer of the node ``writer`` (its fully
    qualified name from the graph, None if the graph does not know the writer): only the node
    itself, in the reader's ``namespace``, announces its own readiness."""
    return writer is not None and writer == fully_qualified(announced, namespace)
