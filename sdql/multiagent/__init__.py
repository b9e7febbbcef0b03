"""Multiagent supervision: assigning goals to agents from predicted times to goal."""

from sdql.multiagent.assign import Assignment, assign

__all__ = ["Assignment", "assign"]
