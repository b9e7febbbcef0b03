"""Where the leaf supervisors run: in this process (the default) or as Ray actors.

Both answer :meth:`deliver_many` (a round of requests, each to one leaf) and
:meth:`kill` (a fault: the leaf is gone, and every later request to it is answered by
:class:`~sdql.multiagent.layers.messages.SupervisorLost`). On Ray each leaf is an
actor, the requests of a round run at the same time, and a kill is ``ray.kill``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from sdql.errors import ConfigError
from sdql.multiagent.layers.messages import SupervisorLost
from sdql.multiagent.layers.region import RegionSupervisor

BACKENDS = ("local", "ray")

#: How long a killed Ray actor may go on answering before the kill is an error.
KILL_WAIT_S = 30.0


class LocalLeaves:
    """Every leaf supervisor an object of this process."""

    name = "local"

    def __init__(self, names: Sequence[str], source: Any) -> None:
        self.leaves = {n: RegionSupervisor(n, source) for n in names}
        self.dead: set[str] = set()

    def deliver_many(self, requests: Sequence[tuple[str, str, dict[str, Any]]]) -> list[Any]:
        out: list[Any] = []
        for receiver, kind, content in requests:
            if receiver in self.dead:
                out.append(SupervisorLost(f"region supervisor {receiver} is gone"))
            else:
                out.append(self.leaves[receiver].handle(kind, content))
        return out

    def kill(self, name: str) -> None:
        self.dead.add(name)
        self.leaves[name] = None  # type: ignore[assignment]  # its state is gone with it

    def close(self) -> None:
        pass


def _actor_class() -> Any:
    import ray

    @ray.remote(num_cpus=0)  # light: a region's simulations are small; many fit a core
    class RegionActor:
        def __init__(self, name: str, source: Any) -> None:
            self.supervisor = RegionSupervisor(name, source)

        def handle(self, kind: str, content: dict[str, Any]) -> dict[str, Any]:
            return self.supervisor.handle(kind, content)

    return RegionActor


class RayLeaves:
    """Every leaf supervisor a Ray actor, on the Ray instance this process is attached
    to (``ray.init`` first; see :mod:`sdql.distribute` for starting a local one)."""

    name = "ray"

    def __init__(self, names: Sequence[str], source: Any) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError("backend 'ray' needs Ray: pip install 'sdql[ray]'") from None
        if not ray.is_initialized():
            raise ConfigError("backend 'ray' needs a Ray instance: call ray.init() first")
        self._ray = ray
        actor = _actor_class()
        shared = ray.put(source)
        self.actors = {n: actor.remote(n, shared) for n in names}

    def deliver_many(self, requests: Sequence[tuple[str, str, dict[str, Any]]]) -> list[Any]:
        ray = self._ray
        futures = [self.actors[r].handle.remote(k, c) for r, k, c in requests]
        out: list[Any] = []
        for (receiver, _, _), future in zip(requests, futures, strict=True):
            try:
                out.append(ray.get(future))
            except (ray.exceptions.RayActorError, ray.exceptions.ActorDiedError):
                out.append(SupervisorLost(f"region supervisor {receiver} (a Ray actor) is gone"))
        return out

    def kill(self, name: str) -> None:
        """``ray.kill``, then wait until the actor is down: the kill only asks, and until
        it takes effect the actor still answers, so a heartbeat right after could find
        it alive, against this class's promise that every later request is lost."""
        ray, actor = self._ray, self.actors[name]
        ray.kill(actor, no_restart=True)
        deadline = time.monotonic() + KILL_WAIT_S
        while time.monotonic() < deadline:
            try:
                ray.get(actor.__ray_ready__.remote(), timeout=1.0)
            except (ray.exceptions.RayActorError, ray.exceptions.ActorDiedError):
                return
            except ray.exceptions.GetTimeoutError:
                continue
            time.sleep(0.05)
        raise RuntimeError(
            f"region supervisor {name} (a Ray actor) still answers {KILL_WAIT_S} s after ray.kill"
        )

    def close(self) -> None:
        for actor in self.actors.values():
            self._ray.kill(actor, no_restart=True)


def leaves_for(backend: str, names: Sequence[str], source: Any) -> LocalLeaves | RayLeaves:
    if backend == "local":
        return LocalLeaves(names, source)
    if backend == "ray":
        return RayLeaves(names, source)
    raise ConfigError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
