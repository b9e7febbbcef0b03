"""First- and second-order dynamics learning (FODL, SODL; Alg. 4.1–4.4).

:mod:`~sdql.learn.dynamics.learning` says which plant states are learned on which
candidate grids and reads the results back; :mod:`~sdql.learn.dynamics.kernels` is the
compiled side the episode loop calls at every sample step;
:mod:`~sdql.learn.dynamics.identify` fits the same transitions by least squares, the
baseline; :mod:`~sdql.learn.dynamics.refine` estimates between grid points;
:mod:`~sdql.learn.dynamics.modes` learns the dominant modes of a coupled plant; and
:mod:`~sdql.learn.dynamics.lti` turns what was learned into python-control objects
(:class:`DynamicsResults`, what a learner's ``dynamics_results()`` returns, offers them
as methods).
"""

from sdql.learn.dynamics.learning import (
    DEFAULT_OMEGAS,
    DEFAULT_TAUS,
    DEFAULT_ZETAS,
    STATES,
    DynamicsLearning,
    DynamicsResults,
    DynamicsState,
    results,
)

__all__ = [
    "DEFAULT_OMEGAS",
    "DEFAULT_TAUS",
    "DEFAULT_ZETAS",
    "STATES",
    "DynamicsLearning",
    "DynamicsResults",
    "DynamicsState",
    "results",
]
