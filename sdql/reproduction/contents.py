"""The sections of the reproduction, in report order: the one place that says which
experiments ``sdql reproduce`` runs and how the report shows them."""

from __future__ import annotations

from sdql.reproduction import (
    beyond,
    beyond_holds,
    beyond_reuse,
    calibration,
    chapter2,
    chapter3,
    chapter4,
    chapter5,
    sensitivity,
)
from sdql.reproduction.section import Section

SECTIONS: list[Section] = [
    *chapter2.SECTIONS,
    *chapter3.SECTIONS,
    *chapter4.SECTIONS,
    *chapter5.SECTIONS,
    *beyond.SECTIONS,
    *beyond_holds.SECTIONS,
    *beyond_reuse.SECTIONS,
    *sensitivity.SECTIONS,
    *calibration.SECTIONS,
]


def experiments(optional: bool = True) -> list[str]:
    """Every experiment name ``sdql reproduce`` knows, in report order (without the
    optional sections' unless ``optional``)."""
    return [
        name
        for section in SECTIONS
        if optional or not section.optional
        for name in section.experiments
    ]
