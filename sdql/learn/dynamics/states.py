"""The plant states FODL and SODL learn, and the signals each reads and is driven by.

A module of its own so that the learners (:mod:`~sdql.learn.dynamics.learning`) and the
python-control conversions (:mod:`~sdql.learn.dynamics.lti`) both name them without
importing each other.
"""

#: Learnable states: plant state name, rate state name (or None) and command input name.
STATES = {
    "heading": ("psi", "psi_dot", "heading_command"),
    "speed": ("speed", None, "speed_command"),
}
