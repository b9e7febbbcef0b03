"""sdql: time-aware reinforcement-learning control.

Sampled-Data Q-learning learns the largest workable sample time with its policy;
first- and second-order dynamics learning identify time constants, natural frequencies
and damping ratios inside the same loop; a hierarchical supervisor assigns goals to
heterogeneous agents from what they learned.
"""

from sdql._version import __version__
from sdql.envs import register_envs

register_envs()

__all__ = ["__version__"]
