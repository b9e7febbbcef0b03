"""Hierarchical multiagent control (Chapter 5): scenarios, agent profiles, the supervisor,
missions and a PettingZoo world."""
