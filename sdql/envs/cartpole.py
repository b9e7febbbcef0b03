"""``sdql/CartPole-v0``: the dissertation's inverted pendulum on a cart (§3.4.1)."""

from __future__ import annotations

from sdql.envs.base import SampledDataEnv
from sdql.integrate import DEFAULT_STEP
from sdql.systems.cartpole import CartPoleParams
from sdql.tasks.balance import BalanceTask


class CartPoleEnv(SampledDataEnv):
    """Balance a pendulum on a cart by pushing the cart, sampled every T seconds.

    ## Description
    A point mass m on a massless rod of length L is hinged on a cart of mass M
    (Eq. 3.39, Appendix A). Unlike Gymnasium's ``CartPole-v1``, the cart is unbounded,
    the physics is integrated with RK4 (step ≤ h) and the sample time T is a parameter.

    ## Action Space
    ``Discrete(5)``: the force on the cart, ``forces = (-40, -20, 0, 20, 40)`` N by default.

    ## Observation Space
    ``Box(-inf, inf, (3,), float64)``, the RL state of Eq. 3.41 without T:

    | index | observation | unit |
    |---|---|---|
    | 0 | ẍ_est = (ẋ_t − ẋ_{t−T})/T (Eq. 3.40) | m/s² |
    | 1 | θ, from the upward vertical | rad |
    | 2 | θ̇ | rad/s |

    The full physical state (x, ẋ, θ, θ̇) is ``env.unwrapped.state``.

    ## Rewards
    Eq. 3.43: +10 when |θ| < 1° and |θ̇| < 2°/s; −10 when |θ| > 12° or |θ̇| > 20°/s;
    0 otherwise. Sample-time shaping f(T) is applied by the learner, not here.

    ## Starting State
    Cart at rest at x = 0; θ₀ uniform in ±10°, θ̇₀ = 0 (``BalanceTask.initial_*``).

    ## Episode End
    - Termination: |θ| > 12°, or a diverged (non-finite) state, ``info["diverged"]``
      (``info["outcome"] == "boundary"`` for both).
    - Truncation: t reaches t_f = 5 s (``"timeout"``, a success: the pendulum stayed up).

    ## Arguments
    ``params`` (:class:`~sdql.systems.CartPoleParams`), ``task``
    (:class:`~sdql.tasks.BalanceTask`), ``sample_time`` T in s (default 0.01), ``h`` the
    largest RK4 step in s (default 0.01). ``reset(options={"sample_time": T})`` changes T.

    ## Version History
    - v0: first version.
    """

    def __init__(
        self,
        params: CartPoleParams | None = None,
        task: BalanceTask | None = None,
        sample_time: float = 0.01,
        h: float = DEFAULT_STEP,
    ):
        super().__init__(params or CartPoleParams(), task or BalanceTask(), sample_time, h)

    @property
    def forces(self) -> tuple[float, ...]:
        """The force in N applied by each action."""
        return self.task.forces  # type: ignore[attr-defined]
