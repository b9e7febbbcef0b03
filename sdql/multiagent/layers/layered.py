"""Layers of supervisors: each region's supervisor trades goals among its children.

The flat supervisor of Chapter 5 simulates every agent to every goal. Here the arena is
split into regions (:mod:`sdql.multiagent.layers.regions`); a leaf region's supervisor
simulates only its own agents, to the goals it holds or is shown
(:mod:`sdql.multiagent.layers.region`); a region with children (a :class:`Layer`) holds
no agent itself, only the ledger of which child holds each of its goals. Given goals, a
layer:

1. gives each goal to the child whose region holds it;
2. **balances the counts**: while a child holds more goals than it has agents, the goal
   of such a child nearest to a child with agents to spare (by distance to its region)
   moves there. Positions only, no simulation;
3. asks every child to assign its goals, and hears back each child's score (goals left
   unreached, then its makespan);
4. **pools across borders**: the worst child (the largest score) and a child whose
   region touches it each send the times of their own agents to both children's goals
   (``times``); the layer assigns the pool's goals to the pool's agents exactly, and
   each goal goes to the child whose agent got it: goals and, through them, agents
   change hands across the border, in any number at once. Pairs are tried first, then
   triples of children touching each other, then the worst child with every child
   touching it, then with the children within two borders of it, three, and so on,
   up to :data:`MAX_POOL_CHILDREN` children (ties of makespans quantised by T, and
   regions whose goals equal their agents in number, stall the smaller pools; a larger
   ring is tried only when every smaller pool has failed, and prunes the same way,
   below); the best
   pool is carried out if it lowers the worst child's score, and the layer pools again,
   until no pool does. Children tied at the worst score each get their pools in turn:
   the makespan falls only once each of them has improved. (Accepting instead any pool
   that lowers the children's scores sorted worst first, ties included, was tried: on
   1,000-agent missions of the benchmark it ended worse: 1.5 s where this ends at 1.4 s
   and 1.47 s.) A pool simulates only the pairs that could arrive before the
   worst child's makespan (the straight line to the goal box at the agent's top speed
   is a lower bound on its time): the others cannot be in a better assignment.

Why pools and not one goal at a time: a region short of a fast agent needs its
neighbour's, and that neighbour then needs one of its own goals served by someone else;
an auction of single goals prices each move alone and stalls where only a swap or a
chain of moves helps, while an exact assignment over the pool finds every exchange
between its members at once. Only the worst child's pools can lower the layer's
makespan, and each carried out lowers the worse side of the pool (no other child
changes), so the exchange ends. The pool's simulations are the price: its members'
agents to each other's goals, once each (a child keeps every time it simulated).

A layer answers its own parent the messages a leaf does (``plan``, ``assign``,
``times``), so layers nest to any depth: its times are its children's stacked.

The ledger makes faults safe. A goal is held by exactly one child in the ledger at every
moment; a child's assignment counts only for the goals the ledger gives it, and every
``assign`` carries the whole goal set, so a request lost or late, sent again, cannot
give a goal twice, and one never answered changes nothing. A child that is gone (a
killed actor) is found by the next message to it: its agents and goals go to the
touching live children (each to the nearest), and the layer balances and pools again.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdql.multiagent.assign import assign
from sdql.multiagent.assign.matching import matching_size
from sdql.multiagent.layers.messages import Postbox, SupervisorLost
from sdql.multiagent.layers.region import Score, score_of
from sdql.multiagent.layers.regions import Region, distances

#: Two makespans closer than this (s) are equal: an exchange must gain more.
TOLERANCE = 1e-9
#: The most children a pool may hold: two rings around a child inside a grid. A pool of
#: more would be the flat problem of a large layer again (its matrix, its assignment);
#: a layer of many more children is better split into layers of its own.
MAX_POOL_CHILDREN = 25
#: How many times an ``assign`` is sent again before a layer gives up on a child.
RESENDS = 6


class MessagesLost(RuntimeError):
    """A child answered none of the times a request was sent."""


@dataclass
class Places:
    """Where the mission's agents start and its goals lie (m; ψ in deg)."""

    starts: np.ndarray  # (n_agents, 3)
    goals: np.ndarray  # (n_goals, 2)


@dataclass
class _Child:
    region: Region
    agents: dict[int, list[float]] = field(default_factory=dict)  # id -> x, y, ψ, departure
    score: Score = (0, 0.0)
    assignment: dict[int, int] = field(default_factory=dict)
    times: dict[int, float] = field(default_factory=dict)
    simulations: int = 0
    dead: bool = False
    sent: tuple[int, ...] | None = None  # the goal set its last assign carried


def _better(a: Score, b: Score) -> bool:
    """Whether score ``a`` is better than ``b`` by more than :data:`TOLERANCE`."""
    if a[0] != b[0]:
        return a[0] < b[0]
    return a[1] < b[1] - TOLERANCE


class Layer:
    """The supervisor of a region with children (see the module docstring)."""

    def __init__(self, region: Region, places: Places, postbox: Postbox) -> None:
        self.region = region
        self.name = region.name
        self.places = places
        self.postbox = postbox
        self.children = {c.name: _Child(c) for c in region.children}
        self.ledger: dict[int, str] = {}
        self.exchanges: list[dict[str, Any]] = []
        self.takeovers: list[dict[str, Any]] = []
        self._reply: dict[str, Any] | None = None

    # ------------------------------------------------------------------ messages
    def handle(self, kind: str, content: dict[str, Any]) -> dict[str, Any]:
        if kind == "plan":
            return self._plan({int(a): list(s) for a, s in content["agents"].items()})
        if kind == "assign":
            goals = [int(g) for g in content["goals"]]
            if self._reply is None or sorted(goals) != sorted(self.ledger):
                self._reply = self._assign(goals)
            return self._reply
        if kind == "times":
            return self._times([int(g) for g in content["goals"]], content.get("below"))
        if kind == "status":
            return self._status()
        raise ValueError(f"layer {self.name}: unknown message kind {kind!r}")

    def _call(self, requests: Sequence[tuple[str, str, dict[str, Any]]]) -> list[Any]:
        """A round of requests to children; a child found gone is taken over (its reply
        is then None)."""
        replies = self.postbox.call_many(self.name, requests)
        lost = [
            r
            for (r, _, _), a in zip(requests, replies, strict=True)
            if isinstance(a, SupervisorLost)
        ]
        for name in dict.fromkeys(lost):
            if not self.children[name].dead:
                self._take_over(name)
        return [None if isinstance(a, SupervisorLost) else a for a in replies]

    def _alive(self) -> list[str]:
        return [n for n, c in self.children.items() if not c.dead]

    def _nearest(self, x: float, y: float, among: Sequence[str]) -> str:
        """The child among ``among`` holding the point (the first), else the nearest."""
        for name in among:
            if self.children[name].region.holds(x, y):
                return name
        return min(among, key=lambda n: (self.children[n].region.distance(x, y), among.index(n)))

    # ------------------------------------------------------------------ plan
    def _plan(self, agents: dict[int, list[float]]) -> dict[str, Any]:
        alive = self._alive()
        for child in self.children.values():
            child.agents = {}
        for a, state in sorted(agents.items()):
            self.children[self._nearest(state[0], state[1], alive)].agents[a] = state
        self._send_plans(alive)
        self.ledger = {}
        self._reply = None
        for child in self.children.values():
            child.sent = None
        return {"agents": len(agents)}

    def _send_plans(self, names: Sequence[str]) -> None:
        requests = [
            (n, "plan", {"agents": {a: s for a, s in self.children[n].agents.items()}})
            for n in names
        ]
        for _ in range(RESENDS):
            replies = self._call(requests)
            requests = [
                q for q, a in zip(requests, replies, strict=True)
                if a is None and not self.children[q[0]].dead
            ]  # fmt: skip
            if not requests:
                return
        raise MessagesLost(f"layer {self.name}: no answer to plan from {requests[0][0]}")

    # ------------------------------------------------------------------ assign
    def _assign(self, goals: list[int]) -> dict[str, Any]:
        alive = self._alive()
        self.ledger = {
            g: self.ledger[g] if g in self.ledger and self.ledger[g] in alive
            else self._nearest(float(self.places.goals[g][0]), float(self.places.goals[g][1]), alive)
            for g in sorted(goals)
        }  # fmt: skip
        self._balance()
        self._settle()
        self._auction()
        return self._summary()

    def _goals_of(self, name: str) -> list[int]:
        return sorted(g for g, c in self.ledger.items() if c == name)

    def _count(self, name: str) -> int:
        return sum(1 for c in self.ledger.values() if c == name)

    def _balance(self) -> None:
        """Goals of children short of agents to the nearest child with agents to spare."""
        names = self._alive()
        count = {n: 0 for n in names}
        for c in self.ledger.values():
            count[c] += 1
        room = {n: len(self.children[n].agents) - count[n] for n in names}
        while True:
            spare = [n for n in names if room[n] > 0]
            short = [n for n in names if room[n] < 0]
            if not spare or not short:
                return
            goals = [g for g, c in sorted(self.ledger.items()) if c in set(short)]
            distance = distances(self.places.goals[goals], [self.children[n].region for n in spare])
            i, j = np.unravel_index(int(np.argmin(distance)), distance.shape)
            room[self.ledger[goals[i]]] += 1
            room[spare[j]] -= 1
            self.ledger[goals[i]] = spare[j]

    def _settle(self) -> None:
        """Send each child whose goals changed its goal set, until every one answers."""
        for _ in range(RESENDS):
            alive = self._alive()
            due = [n for n in alive if self.children[n].sent != tuple(self._goals_of(n))]
            if not due:
                return
            requests = [(n, "assign", {"goals": self._goals_of(n)}) for n in due]
            for (name, _, content), reply in zip(requests, self._call(requests), strict=True):
                child = self.children[name]
                if reply is None or child.dead:
                    continue
                child.sent = tuple(content["goals"])
                child.score = (int(reply["score"][0]), float(reply["score"][1]))
                child.assignment = {int(g): int(a) for g, a in reply["assignment"].items()}
                child.times = {int(g): float(t) for g, t in reply["times"].items()}
                child.simulations = int(reply["simulations"])
        raise MessagesLost(f"layer {self.name}: children did not answer assign")

    def score(self) -> Score:
        alive = self._alive()
        return max((self.children[n].score for n in alive), default=(0, 0.0))

    def _auction(self) -> None:
        """Pool a worst child with touching children until no pool lowers its score."""
        for _ in range(4 * max(len(self.ledger), 1)):
            now = self.score()
            if now == (0, 0.0):
                return
            # Children tied at the worst score (times are quantised by T) each get their
            # pools: the makespan falls only once every one of them has improved.
            best = None
            for worst in [n for n in self._alive() if self.children[n].score == now]:
                best = self._best_pool(worst)
                if best is not None and _better(best[0], now):
                    break
            if best is None or not _better(best[0], now):
                return
            value, pool, ledger = best
            moves = [
                {"goal": g, "from": self.ledger[g], "to": c}
                for g, c in sorted(ledger.items()) if self.ledger[g] != c
            ]  # fmt: skip
            self.exchanges.append(
                {"layer": self.name, "pool": pool, "moves": moves,
                 "score_before": list(now), "score_after": list(value)}
            )  # fmt: skip
            self.ledger.update(ledger)
            self._settle()

    def _best_pool(self, worst: str) -> tuple[Score, list[str], dict[int, str]] | None:
        """The best exchange of the worst child with one touching child (then, if none
        helps, with two that touch each other too, then with rings of children ever
        farther out): the pool's agents and goals assigned exactly, each goal then held
        by the child of the agent it got."""
        region = self.children[worst].region
        touching = [
            n for n in self._alive() if n != worst and self.children[n].region.touches(region)
        ]
        best = None
        # Pairs, then triples of children touching each other too, then the worst child
        # with every child touching it: the larger pools cost more simulations.
        groups: list[list[tuple[str, ...]]] = [[(n,) for n in touching]]
        groups.append([
            (a, b) for a, b in itertools.combinations(touching, 2)
            if self.children[a].region.touches(self.children[b].region)
        ])  # fmt: skip
        if len(touching) > 2:
            groups.append([tuple(touching)])
        # Then rings: a region short of a fast agent may need one two or more borders
        # away. Ring k is every child within k borders of the worst, while it holds at
        # most MAX_POOL_CHILDREN children.
        ring = {worst, *touching}
        while True:
            outer = [
                n for n in self._alive()
                if n not in ring and any(self.children[n].region.touches(self.children[m].region) for m in ring)
            ]  # fmt: skip
            if not outer or len(ring) + len(outer) > MAX_POOL_CHILDREN:
                break
            ring |= set(outer)
            groups.append([tuple(n for n in self._alive() if n in ring and n != worst)])
        for group in groups:
            for others in group:
                tried = self._pool(
                    [worst, *others], best[0] if best else self.children[worst].score
                )
                if tried is not None and (best is None or _better(tried[0], best[0])):
                    best = tried
            if best is not None and _better(best[0], self.children[worst].score):
                return best
        return best

    def _pool(
        self, names: list[str], beat: Score
    ) -> tuple[Score, list[str], dict[int, str]] | None:
        """The pool of ``names``: its best score and the ledger of its goals, or None if
        it cannot beat ``beat`` (or a member was not heard)."""
        goals = sorted(g for g, c in self.ledger.items() if c in names)
        # Only pairs that could beat it are simulated: the rest cannot change the answer.
        shown: dict[str, Any] = {"goals": goals}
        if beat[0] == 0:
            shown["below"] = beat[1]
        requests = [(n, "times", shown) for n in names]
        replies = self._call(requests)
        if any(r is None for r in replies):
            return None  # a member not heard: no exchange with it
        owners: list[str] = []
        rows: list[np.ndarray] = []
        for n, reply in zip(names, replies, strict=True):
            block = np.asarray(reply["times"], dtype=float).reshape(
                len(reply["agents"]), len(goals)
            )
            rows.append(block)
            owners += [n] * len(reply["agents"])
        matrix = np.vstack(rows)
        if len(goals) > matrix.shape[0]:
            return None
        if beat[0] == 0:
            # One matching says whether any assignment of the pool beats ``beat``: most
            # pools cannot, and they cost no more than that.
            cost = matrix.T
            if matching_size(*np.nonzero(cost < beat[1] - TOLERANCE), shape=cost.shape) < len(
                goals
            ):
                return None
        decision = assign(matrix, "makespan")
        value = score_of(matrix, decision.goal_to_agent, len(goals))
        return (
            value,
            names,
            {g: owners[a] for g, a in zip(goals, decision.goal_to_agent, strict=True)},
        )

    def _times(self, goals: list[int], below: float | None = None) -> dict[str, Any]:
        """Every agent below this layer to ``goals``: its children's answers stacked."""
        shown: dict[str, Any] = {"goals": goals}
        if below is not None:
            shown["below"] = below
        requests = [(n, "times", shown) for n in self._alive()]
        agents: list[int] = []
        rows: list[Any] = []
        for reply in self._call(requests):
            if reply is None:
                raise MessagesLost(f"layer {self.name}: a child did not answer times")
            agents += reply["agents"]
            rows += reply["times"]
        return {"agents": agents, "times": rows}

    # ------------------------------------------------------------------ faults
    def _take_over(self, name: str) -> None:
        """A child is gone: its agents and goals to the touching live children."""
        dead = self.children[name]
        dead.dead = True
        alive = self._alive()
        if not alive:
            raise SupervisorLost(f"layer {self.name}: every child region is gone")
        heirs = [n for n in alive if self.children[n].region.touches(dead.region)] or alive
        moved_agents = {}
        for a, state in sorted(dead.agents.items()):
            heir = min(
                heirs,
                key=lambda n: (
                    self.children[n].region.distance(state[0], state[1]),
                    heirs.index(n),
                ),
            )
            self.children[heir].agents[a] = state
            moved_agents[a] = heir
        moved_goals = {}
        for g in self._goals_of(name):
            x, y = self.places.goals[g]
            heir = min(
                heirs, key=lambda n: (self.children[n].region.distance(x, y), heirs.index(n))
            )
            self.ledger[g] = heir
            moved_goals[g] = heir
        dead.agents = {}
        self.takeovers.append(
            {"layer": self.name, "lost": name, "agents": moved_agents, "goals": moved_goals}
        )
        changed = sorted(set(moved_agents.values()) | set(moved_goals.values()))
        for n in changed:
            self.children[n].sent = None
        self._send_plans(sorted(set(moved_agents.values())))

    def _status(self) -> dict[str, Any]:
        requests: list[tuple[str, str, dict[str, Any]]] = [(n, "status", {}) for n in self._alive()]
        self._call(requests)
        lost = [t["lost"] for t in self.takeovers]
        return {"alive": True, "lost": lost}

    # ------------------------------------------------------------------ results
    def _summary(self) -> dict[str, Any]:
        assignment: dict[int, int] = {}
        times: dict[int, float] = {}
        for name in self._alive():
            child = self.children[name]
            mine = set(self._goals_of(name))
            assignment.update({g: a for g, a in child.assignment.items() if g in mine})
            times.update({g: t for g, t in child.times.items() if g in mine})
        return {
            "score": list(self.score()),
            "assignment": assignment,
            "times": times,
            "simulations": sum(c.simulations for c in self.children.values()),
        }


class LayeredSupervisor:
    """The whole tree: a :class:`Layer` per region with children, in this process, and
    a leaf supervisor per leaf on ``backend`` (``"local"`` or ``"ray"``), all talking
    through one :class:`~sdql.multiagent.layers.messages.Postbox`.

    ``source`` predicts times (:mod:`sdql.multiagent.layers.times`); ``loss`` and
    ``late`` are the chances that a message is lost or its reply late; ``seed`` draws
    them. ``keep_log`` keeps every message (counts are kept either way).
    """

    def __init__(
        self,
        root: Region,
        places: Places,
        source: Any,
        backend: str = "local",
        loss: float = 0.0,
        late: float = 0.0,
        seed: int = 0,
        keep_log: bool = True,
    ) -> None:
        from sdql.multiagent.layers.backends import leaves_for

        if root.is_leaf:
            raise ValueError("a layered supervisor needs the top region split into regions")
        self.root = root
        self.places = places
        self.postbox = Postbox(self._deliver_many, loss, late, seed, keep_log)
        self.layers = {r.name: Layer(r, places, self.postbox) for r in root.walk() if not r.is_leaf}
        self.leaves = leaves_for(backend, [r.name for r in root.leaves()], source)
        self.top = self.layers[root.name]

    def _deliver_many(self, requests: Sequence[tuple[str, str, dict[str, Any]]]) -> list[Any]:
        out: list[Any] = [None] * len(requests)
        to_leaves = [i for i, (r, _, _) in enumerate(requests) if r not in self.layers]
        for i, (receiver, kind, content) in enumerate(requests):
            if receiver in self.layers:
                out[i] = self.layers[receiver].handle(kind, content)
        if to_leaves:
            answers = self.leaves.deliver_many([requests[i] for i in to_leaves])
            for i, answer in zip(to_leaves, answers, strict=True):
                out[i] = answer
        return out

    def decide(
        self,
        agents: Mapping[int, Sequence[float]] | None = None,
        goals: Sequence[int] | None = None,
    ) -> dict[str, Any]:
        """Plan ``agents`` (id -> x, y, ψ deg, departure s; every agent from its start
        at 0 s by default) and assign ``goals`` (every goal by default). Returns the top
        layer's answer: score, assignment (goal -> agent), predicted times, simulations."""
        if agents is None:
            agents = {a: [*map(float, s), 0.0] for a, s in enumerate(self.places.starts)}
        if goals is None:
            goals = list(range(len(self.places.goals)))
        self._until_answered("plan", {"agents": dict(agents)})
        return self._until_answered("assign", {"goals": list(goals)})

    def _until_answered(self, kind: str, content: dict[str, Any]) -> dict[str, Any]:
        for _ in range(RESENDS):
            answer = self.postbox.call("mission", self.root.name, kind, content)
            if answer is not None:
                return answer
        raise MessagesLost(f"the top supervisor did not answer {kind}")

    def heartbeat(self) -> list[str]:
        """Every layer asks its children whether they are alive; returns the leaves
        found gone (so far)."""
        for layer in self.layers.values():
            layer.handle("status", {})
        return [t["lost"] for layer in self.layers.values() for t in layer.takeovers]

    def kill(self, leaf: str) -> None:
        """A fault: the leaf supervisor is gone (a killed actor on Ray)."""
        self.leaves.kill(leaf)

    @property
    def exchanges(self) -> list[dict[str, Any]]:
        return [e for layer in self.layers.values() for e in layer.exchanges]

    @property
    def takeovers(self) -> list[dict[str, Any]]:
        return [t for layer in self.layers.values() for t in layer.takeovers]

    def leaf_of_agent(self) -> dict[int, str]:
        """Which leaf holds each agent now."""
        out: dict[int, str] = {}
        for layer in self.layers.values():
            for name, child in layer.children.items():
                if child.region.is_leaf and not child.dead:
                    out.update({a: name for a in child.agents})
        return out

    def close(self) -> None:
        self.leaves.close()
