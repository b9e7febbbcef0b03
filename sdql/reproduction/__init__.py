"""``sdql reproduce``: every experiment of the dissertation over seeds, and a report that
sets sdql's figures beside the dissertation's.

:mod:`~sdql.reproduction.contents` lists the sections (one place); each chapter module
(:mod:`~sdql.reproduction.chapter2` … :mod:`~sdql.reproduction.chapter5`, and
:mod:`~sdql.reproduction.beyond`) plans its runs, collects their figures and renders
its tables and claims; :mod:`~sdql.reproduction.run` runs them all as one sweep and
:mod:`~sdql.reproduction.report` writes the report.
"""

from sdql.reproduction.document import dissertation
from sdql.reproduction.report import write
from sdql.reproduction.run import reproduce

__all__ = ["dissertation", "reproduce", "write"]
