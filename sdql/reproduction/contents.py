"""The sections of the reproduction, in report order: the one place that says which
experiments ``sdql reproduce`` runs and how the report shows them."""

from __future__ import annotations

from sdql.reproduction import beyond, chapter2, chapter3, chapter4, chapter5
from sdql.reproduction.section import Section

SECTIONS: list[Section] = [
    *chapter2.SECTIONS,
    *chapter3.SECTIONS,
    *chapter4.SECTIONS,
    *chapter5.SECTIONS,
    *beyond.SECTIONS,
]


def experiments() -> list[str]:
    """Every experiment name ``sdql reproduce`` knows, in report order."""
    return [name for section in SECTIONS for name in section.experiments]
