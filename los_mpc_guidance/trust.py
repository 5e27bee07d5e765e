"""Who may publish on a node's inputs: the rule, ROS-free (the nodes' wrapper is
:class:`los_mpc_guidance.nodes.common.Trust`).

Every input topic of a node has a *trusted* publisher, a node name (``trusted.planner``,
``trusted.autopilot``, ``trusted.plant``; ``''`` accepts any publisher). The node keeps what the
ROS graph says about the topic's publishers - ``(node name, endpoint GID)`` of each, and how many
writers its subscription has matched - and asks :meth:`TrustedSource.accept` for every message:

- with the publisher's GID (an rclpy whose ``message_info`` carries ``publisher_gid``): a message
  is used iff that GID belongs to the trusted node;
- without it (rclpy of Jazzy: ``message_info`` has timestamps and sequence numbers only, no
  writer identity), a message cannot be attributed to one writer: it is used iff every writer
  matched on the topic belongs to the trusted node. While another node publishes there, *no*
  message on that topic is used - the node falls back as for a silent input (mu = 0 after
  ``mu_timeout``, zero thrust after ``cmd_timeout``), which is safe, instead of taking commands
  that may be the foreign node's.

A writer the subscription has matched but the graph cannot name yet (not in the graph, or named
``_NODE_NAME_UNKNOWN_`` until its node's discovery information arrives) counts as foreign for
the messages - they are not used - but is reported only once it has stayed unnamed for
:data:`UNNAMED_GRACE_S`: a trusted node that has just started is not an error. Node
names are not authenticated: a malicious process can take the trusted name. Only SROS2 (README,
"Security") authenticates publishers.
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
    #: when the message carries no GID)
    dropped_by: Counter[str] = field(default_factory=Counter)
    #: foreign publishers already reported (the node logs each once)
    reported: set[str] = field(default_factory=set)
    #: since when (caller's clock, s) a writer has been unnamed, None while all are named
    unnamed_since: float | None = None

    def update(self, endpoints: Iterable[tuple[str, bytes]], matched: int | None = None,
               now: float = 0.0) -> list[str]:
        """New graph information (at ``now``, a steady clock in s); returns the foreign
        publishers to report that were not reported before."""
        self.publishers = {bytes(gid): (UNNAMED if name == GRAPH_UNKNOWN else name)
                           for name, gid in endpoints}
        if matched is not None:
            self.matched = matched
        if UNNAMED in self.foreign():
            if self.unnamed_since is None:
                self.unnamed_since = now
        else:
            self.unnamed_since = None
            self.reported.discard(UNNAMED)
        new = [n for n in self.reportable(now) if n not in self.reported]
        self.reported.update(new)
        return new

    def reportable(self, now: float) -> list[str]:
        """:meth:`foreign`, without an unnamed writer within its grace period."""
        grace = self.unnamed_since is None or now - self.unnamed_since < UNNAMED_GRACE_S
        return [n for n in self.foreign() if not (n == UNNAMED and grace)]

    def foreign(self) -> list[str]:
        """The publishers that may not command here (sorted; :data:`UNNAMED` for writers matched
        but not in the graph)."""
        if not self.trusted:
            return []
        out = sorted({n for n in self.publishers.values()
                      if n != self.trusted and n != UNNAMED})
        if self.matched > len(self.publishers) or UNNAMED in self.publishers.values():
            out.append(UNNAMED)
        return out

    def knows(self, gid: bytes) -> bool:
        return bytes(gid) in self.publishers

    def accept(self, gid: bytes | None = None) -> bool:
        """Whether a message (from the writer ``gid``, if known) may be used; counts a drop."""
        if not self.trusted:
            return True
        if gid is not None and bytes(gid) in self.publishers:
            name = self.publishers[bytes(gid)]
            if name == self.trusted:
                return True
            self.foreign_dropped += 1
            self.dropped_by[name] += 1
            return False
        foreign = self.foreign()
        if gid is None and not foreign:
            return True
        self.foreign_dropped += 1
        for name in foreign or [UNNAMED]:
            self.dropped_by[name] += 1
        return False
