"""Messages between supervisors: every one counted and logged, and some lost or late.

A supervisor talks to another by a request and its reply (:meth:`Postbox.call`); each
is one :class:`Message`, logged with its sender, receiver, kind and content. Requests
carry an id and every handler is idempotent on it, so a request sent again after a
lost reply does nothing twice: that is what keeps a lost or late message from giving a
goal twice or losing one (:mod:`sdql.multiagent.layers.layered`).

Faults are drawn from a seeded generator in the order the messages are sent, so the same
seed and message order give the same losses:

``loss``
    the probability that a request or a reply is lost;
``late``
    the probability that a reply arrives after its sender stopped waiting: the request
    was carried out, the reply is dropped as stale.

A receiver that is gone (a killed Ray actor, or a local supervisor marked dead) raises
:class:`SupervisorLost` on delivery.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sdql import _validate

#: How many times a request is sent before its sender gives up on it.
ATTEMPTS = 8


class SupervisorLost(RuntimeError):
    """The receiver of a message is gone (its process or actor died)."""


@dataclass(frozen=True)
class Message:
    """One message: who sent it to whom, what kind, what it says, and what became of it
    (``"delivered"``, ``"lost"``, ``"late"`` or ``"unanswered"`` for a dead receiver)."""

    number: int
    sender: str
    receiver: str
    kind: str
    content: dict[str, Any]
    fate: str = "delivered"

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "sender": self.sender,
            "receiver": self.receiver,
            "kind": self.kind,
            "content": self.content,
            "fate": self.fate,
        }


#: ``deliver(receiver, kind, content) -> reply content``; raises SupervisorLost.
Deliver = Callable[[str, str, dict[str, Any]], dict[str, Any]]
#: ``deliver_many([(receiver, kind, content), ...]) -> [reply or SupervisorLost]``: one
#: round of requests that the receivers may serve at the same time (Ray actors do).
DeliverMany = Callable[[Sequence[tuple[str, str, dict[str, Any]]]], list[Any]]


class Postbox:
    """Carries requests and replies between supervisors, logs and counts them.

    ``keep_log`` keeps every message (the benchmark's 10^4 missions keep counts only).
    """

    def __init__(
        self,
        deliver_many: DeliverMany,
        loss: float = 0.0,
        late: float = 0.0,
        seed: int = 0,
        keep_log: bool = True,
    ) -> None:
        self.loss = _validate.in_range("loss", loss, 0.0, 0.9)
        self.late = _validate.in_range("late", late, 0.0, 0.9)
        self._deliver_many = deliver_many
        self._rng = np.random.default_rng(seed)
        self._number = 0
        self._ids = 0
        self.keep_log = keep_log
        self.log: list[Message] = []
        self.counts: Counter[str] = Counter()
        self.fates: Counter[str] = Counter()

    def new_id(self) -> int:
        """A request id, unique in this postbox (handlers remember the ids they served)."""
        self._ids += 1
        return self._ids

    def _record(
        self, sender: str, receiver: str, kind: str, content: dict[str, Any], fate: str
    ) -> None:
        self._number += 1
        self.counts[kind] += 1
        self.fates[fate] += 1
        if self.keep_log:
            self.log.append(Message(self._number, sender, receiver, kind, _plain(content), fate))

    def _lost(self, p: float) -> bool:
        return p > 0.0 and bool(self._rng.random() < p)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def call(
        self, sender: str, receiver: str, kind: str, content: dict[str, Any]
    ) -> dict[str, Any] | None:
        """One request and its reply (None if every attempt was lost or late)."""
        return self.call_many(sender, [(receiver, kind, content)])[0]

    def call_many(
        self, sender: str, requests: Sequence[tuple[str, str, dict[str, Any]]]
    ) -> list[dict[str, Any] | None]:
        """Requests the receivers may serve at once; each is sent again, up to
        :data:`ATTEMPTS` times, until its reply arrives. A reply is None when every
        attempt failed; a dead receiver raises :class:`SupervisorLost` for its request
        only through the returned list (as the exception object)."""
        replies: list[Any] = [None] * len(requests)
        waiting = list(range(len(requests)))
        for _ in range(ATTEMPTS):
            if not waiting:
                break
            sent, through = [], []
            for i in waiting:
                receiver, kind, content = requests[i]
                if self._lost(self.loss):
                    self._record(sender, receiver, kind, content, "lost")
                    continue
                self._record(sender, receiver, kind, content, "delivered")
                sent.append(i)
                through.append(requests[i])
            answers = self._deliver_many(through) if through else []
            still = [i for i in waiting if i not in sent]
            for i, answer in zip(sent, answers, strict=True):
                receiver, kind, _ = requests[i]
                if isinstance(answer, SupervisorLost):
                    self._record(receiver, sender, f"{kind}-reply", {}, "unanswered")
                    replies[i] = answer
                    continue
                fate = (
                    "lost"
                    if self._lost(self.loss)
                    else "late"
                    if self._lost(self.late)
                    else "delivered"
                )
                self._record(receiver, sender, f"{kind}-reply", answer, fate)
                if fate == "delivered":
                    replies[i] = answer
                else:
                    still.append(i)
            waiting = sorted(still)
        return replies

    def summary(self) -> dict[str, Any]:
        return {
            "messages": self.total,
            "by_kind": dict(sorted(self.counts.items())),
            "fates": dict(self.fates),
        }


def _plain(content: dict[str, Any]) -> dict[str, Any]:
    """Content as JSON values (numpy numbers and tuples become numbers and lists)."""

    def plain(v: Any) -> Any:
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x) for x in v]
        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, float) and not np.isfinite(v):
            return None
        return v

    return {k: plain(v) for k, v in content.items()}
