"""The regions of a layered mission: axis-aligned rectangles, nested to any depth.

The top supervisor's region is the whole arena. It is split into child regions, each
of which may be split again; the leaves are the regions whose supervisors hold agents
and simulate them. A scenario states the layers in TOML, as a grid per layer
(``split = [[2, 1]]``: two regions side by side; ``[[2, 2], [2, 1]]``: four, each in two)
or as rectangles by name (``[[layers.regions]] name, bounds = [x0, x1, y0, y1], parent``).

Why rectangles on a grid, and not clusters of the agents: a region is a patch of ground
a supervisor is responsible for, whoever enters it later (a fault hands a dead region's
agents to the region they stand in next to); it is known before any agent is placed;
rectangles are checked for overlap and cover exactly; and a grid of equal cells keeps
the number of agents per region, and so a region's simulations, near the mean on the
missions of the benchmark. Clusters would balance the counts better but move with the
agents, and a region would no longer be a place.

A point on a shared border belongs to the first leaf, in tree order, whose closed
rectangle holds it: every point of the arena has exactly one leaf.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sdql.errors import ConfigError

Bounds = tuple[float, float, float, float]  # x0, x1, y0, y1 in m


@dataclass(frozen=True)
class Region:
    """One region: its name, its rectangle and its child regions (none for a leaf)."""

    name: str
    bounds: Bounds
    children: tuple[Region, ...] = field(default=())

    @property
    def is_leaf(self) -> bool:
        return not self.children

    def holds(self, x: float, y: float) -> bool:
        """Whether the closed rectangle holds the point."""
        x0, x1, y0, y1 = self.bounds
        return x0 <= x <= x1 and y0 <= y <= y1

    def distance(self, x: float, y: float) -> float:
        """Distance from the point to the rectangle, in m (0 inside)."""
        x0, x1, y0, y1 = self.bounds
        return math.hypot(max(x0 - x, 0.0, x - x1), max(y0 - y, 0.0, y - y1))

    def touches(self, other: Region) -> bool:
        """Whether the two rectangles share a border or a corner (neighbours)."""
        a, b = self.bounds, other.bounds
        return a[0] <= b[1] and b[0] <= a[1] and a[2] <= b[3] and b[2] <= a[3]

    def leaves(self) -> Iterator[Region]:
        if self.is_leaf:
            yield self
        for child in self.children:
            yield from child.leaves()

    def walk(self) -> Iterator[Region]:
        """This region and every region below it, parents first."""
        yield self
        for child in self.children:
            yield from child.walk()

    def child_for(self, x: float, y: float) -> Region:
        """The child holding the point (the first, on a border), else the nearest."""
        for child in self.children:
            if child.holds(x, y):
                return child
        return min(self.children, key=lambda c: c.distance(x, y))

    def leaf_for(self, x: float, y: float) -> Region:
        region = self
        while not region.is_leaf:
            region = region.child_for(x, y)
        return region

    @property
    def depth(self) -> int:
        return 0 if self.is_leaf else 1 + max(c.depth for c in self.children)


def distances(points: np.ndarray, regions: Sequence[Region]) -> np.ndarray:
    """:meth:`Region.distance` of each point (rows) to each region (columns), in m."""
    bounds = np.array([r.bounds for r in regions], dtype=float).reshape(-1, 4)
    x, y = points[:, :1], points[:, 1:2]
    dx = np.maximum(np.maximum(bounds[:, 0] - x, 0.0), x - bounds[:, 1])
    dy = np.maximum(np.maximum(bounds[:, 2] - y, 0.0), y - bounds[:, 3])
    return np.hypot(dx, dy)


def grid(splits: Sequence[tuple[int, int]], arena: float = 10.0, name: str = "top") -> Region:
    """The arena split layer by layer: each region of a layer into ``nx × ny`` equal
    cells. Children are named after their parent and their cell, south-west first, row
    by row (``R1`` .. ``R4`` below the top; ``R1.1`` below ``R1``)."""

    def split(region_name: str, bounds: Bounds, rest: Sequence[tuple[int, int]]) -> Region:
        if not rest:
            return Region(region_name, bounds)
        nx, ny = rest[0]
        x0, x1, y0, y1 = bounds
        children = []
        for j in range(ny):
            for i in range(nx):
                cell = (
                    x0 + (x1 - x0) * i / nx,
                    x0 + (x1 - x0) * (i + 1) / nx,
                    y0 + (y1 - y0) * j / ny,
                    y0 + (y1 - y0) * (j + 1) / ny,
                )
                prefix = "R" if region_name == name else f"{region_name}."
                children.append(split(f"{prefix}{j * nx + i + 1}", cell, rest[1:]))
        return Region(region_name, bounds, tuple(children))

    return split(name, (-arena, arena, -arena, arena), list(splits))


def _split_list(value: Any) -> list[tuple[int, int]]:
    where = "layers.split"
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where} must be a non-empty list of [nx, ny] per layer, got {value!r}")
    out = []
    for k, item in enumerate(value):
        ok = (
            isinstance(item, list)
            and len(item) == 2
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in item)
        )
        if not ok or item == [1, 1]:
            raise ConfigError(
                f"{where}[{k}] must be [nx, ny], whole numbers >= 1 and not both 1, got {item!r}"
            )
        out.append((item[0], item[1]))
    return out


def _explicit(value: Any, arena: float) -> Region:
    """Regions given by name and rectangle, each under its parent (the top if none)."""
    where = "layers.regions"
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where} must be a non-empty list of tables, got {value!r}")
    specs: dict[str, tuple[Bounds, str]] = {}
    for k, raw in enumerate(value):
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}[{k}] must be a table, got {raw!r}")
        bad = sorted(set(raw) - {"name", "bounds", "parent"})
        if bad:
            raise ConfigError(f"unknown key {where}[{k}].{bad[0]}; allowed: bounds, name, parent")
        region_name = raw.get("name")
        if not isinstance(region_name, str) or not region_name or region_name == "top":
            raise ConfigError(
                f"{where}[{k}].name must be a non-empty string other than 'top', got {region_name!r}"
            )
        if region_name in specs:
            raise ConfigError(f"{where}[{k}].name {region_name!r} is given twice")
        bounds: Any = raw.get("bounds")
        ok = isinstance(bounds, list) and len(bounds) == 4
        ok = ok and all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
        if not ok or not (bounds[0] < bounds[1] and bounds[2] < bounds[3]):
            raise ConfigError(
                f"{where}[{k}].bounds must be [x0, x1, y0, y1] m with x0 < x1 and y0 < y1, "
                f"got {bounds!r}"
            )
        if any(abs(float(b)) > arena for b in bounds):
            raise ConfigError(
                f"{where}[{k}].bounds must lie inside the ±{arena:g} m arena, got {bounds!r}"
            )
        parent = raw.get("parent", "top")
        if not isinstance(parent, str):
            raise ConfigError(f"{where}[{k}].parent must be a region name, got {parent!r}")
        x0, x1, y0, y1 = (float(b) for b in bounds)
        specs[region_name] = ((x0, x1, y0, y1), parent)
    for region_name, (_, parent) in specs.items():
        if parent != "top" and parent not in specs:
            raise ConfigError(
                f"layers.regions: {region_name!r} has parent {parent!r}, which is no region; "
                f"regions: top, {', '.join(specs)}"
            )

    def build(region_name: str, bounds: Bounds, seen: tuple[str, ...]) -> Region:
        kids = [n for n, (_, p) in specs.items() if p == region_name]
        for kid in kids:
            if kid in seen:
                raise ConfigError(f"layers.regions: {kid!r} is its own ancestor")
        return Region(
            region_name,
            bounds,
            tuple(build(k, specs[k][0], (*seen, k)) for k in kids),
        )

    root = build("top", (-arena, arena, -arena, arena), ("top",))
    if sum(1 for _ in root.walk()) != len(specs) + 1:
        raise ConfigError("layers.regions: some regions are their own ancestors")
    return root


def from_table(raw: Any, arena: float = 10.0) -> Region:
    """The region tree of a scenario's ``[layers]`` table (``split`` or ``regions``)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"layers must be a table, got {raw!r}")
    bad = sorted(set(raw) - {"split", "regions"})
    if bad:
        raise ConfigError(f"unknown key layers.{bad[0]}; allowed: regions, split")
    if ("split" in raw) == ("regions" in raw):
        raise ConfigError(
            "layers must give either split = [[nx, ny], ...] (a grid per layer) or "
            "[[layers.regions]] tables (name, bounds, parent), not both and not neither"
        )
    if "split" in raw:
        return grid(_split_list(raw["split"]), arena)
    return _explicit(raw["regions"], arena)


def check(
    root: Region,
    agents: dict[str, tuple[float, float]],
    goals: dict[str, tuple[float, float]],
) -> None:
    """Refuse, in one line, overlapping regions, a child outside its parent, a goal or
    an agent in no region, and a region without agents."""
    for region in root.walk():
        kids = region.children
        for child in kids:
            x0, x1, y0, y1 = child.bounds
            p0, p1, q0, q1 = region.bounds
            if x0 < p0 or x1 > p1 or y0 < q0 or y1 > q1:
                raise ConfigError(
                    f"layers: region {child.name!r} {list(child.bounds)} reaches outside its "
                    f"parent {region.name!r} {list(region.bounds)}"
                )
        for i, a in enumerate(kids):
            for b in kids[i + 1 :]:
                width = min(a.bounds[1], b.bounds[1]) - max(a.bounds[0], b.bounds[0])
                height = min(a.bounds[3], b.bounds[3]) - max(a.bounds[2], b.bounds[2])
                if width > 0 and height > 0:
                    raise ConfigError(
                        f"layers: regions {a.name!r} {list(a.bounds)} and {b.name!r} "
                        f"{list(b.bounds)} overlap; regions of one layer must not overlap"
                    )
    leaves = list(root.leaves())
    for what, points in (("goal", goals), ("agent", agents)):
        for name, (x, y) in points.items():
            if not any(leaf.holds(x, y) for leaf in leaves):
                raise ConfigError(
                    f"layers: {what} {name} at {[x, y]} lies in no region; the regions must "
                    "cover every goal and every agent's start"
                )
    for region in root.walk():
        if not any(region.holds(x, y) and _leaf_of(root, x, y, region) for x, y in agents.values()):
            raise ConfigError(
                f"layers: region {region.name!r} {list(region.bounds)} has no agent; every "
                "region of every layer needs at least one agent's start inside it"
            )


def _leaf_of(root: Region, x: float, y: float, region: Region) -> bool:
    """Whether the point's leaf lies in ``region`` (a point on a border has one leaf)."""
    leaf = root.leaf_for(x, y)
    return any(leaf is r for r in region.leaves())
