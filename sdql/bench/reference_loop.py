"""Plain-Python SDQL on the pendulum: the interpreter baseline of ``sdql bench``.

The same algorithm as the compiled loop (Alg. 3.1 with Eq. 3.39–3.43, nearest-grid
Q table, ε-greedy for T and actions, RK4 hold of T), written as an ordinary Python
program with floats, lists and :mod:`random`, the way the algorithm reads on paper.
It draws its own random numbers, so its episodes are statistically alike, not equal,
to the compiled loop's; the benchmark compares rates per decision.
"""

from __future__ import annotations

import math
import random
import time
from typing import Any

from sdql.tasks.base import TIME_SLACK


def _derivative(s: list[float], force: float, p: tuple[float, float, float, float]) -> list[float]:
    cart_mass, pole_mass, length, g = p
    sin_t, cos_t = math.sin(s[2]), math.cos(s[2])
    x_ddot = (force + pole_mass * length * s[3] ** 2 * sin_t - pole_mass * g * sin_t * cos_t) / (
        cart_mass + pole_mass * sin_t**2
    )
    return [s[1], x_ddot, s[3], (g * sin_t - x_ddot * cos_t) / length]


def _rk4(
    s: list[float], force: float, p: tuple[float, float, float, float], dt: float
) -> list[float]:
    k1 = _derivative(s, force, p)
    k2 = _derivative([a + 0.5 * dt * b for a, b in zip(s, k1, strict=True)], force, p)
    k3 = _derivative([a + 0.5 * dt * b for a, b in zip(s, k2, strict=True)], force, p)
    k4 = _derivative([a + dt * b for a, b in zip(s, k3, strict=True)], force, p)
    return [
        a + dt / 6 * (b + 2 * c + 2 * d + e)
        for a, b, c, d, e in zip(s, k1, k2, k3, k4, strict=True)
    ]


def pendulum_sdql(learner: Any, episodes: int, seed: int = 0) -> dict[str, float]:
    """Run ``episodes`` of plain-Python SDQL with ``learner``'s settings; return rates.

    ``learner`` is an :class:`~sdql.learn.SDQL` on the cart-pole with a balance task,
    k = 1, used only for its hyper-parameters. Returns decisions and RK4 steps per second.
    """
    from sdql.tasks.shaping import SHAPINGS, shaping_factor

    task, grid = learner.task, learner.grid
    p = (
        learner.plant.cart_mass,
        learner.plant.pole_mass,
        learner.plant.pole_length,
        learner.plant.gravity,
    )
    rad = math.radians
    goal_t, goal_r = rad(task.goal_theta_deg), rad(task.goal_theta_dot_deg)
    fail_t, fail_r = rad(task.fail_theta_deg), rad(task.fail_theta_dot_deg)
    forces = list(task.forces)
    times = list(learner.sample_times)
    low, high, bins = list(grid.low), list(grid.high), list(grid.bins)
    n_cells = math.prod(bins)
    q = [[[0.0] * len(forces) for _ in range(n_cells)] for _ in times]
    v_t = [0.0] * len(times)
    rng = random.Random(seed)
    shaping = SHAPINGS.index(learner.shaping)
    multiplicative = learner.shaping_form == "multiplicative"

    def cell(obs: list[float]) -> int:
        flat = 0
        for c in range(len(bins)):
            spacing = (high[c] - low[c]) / (bins[c] - 1)
            n = min(max(math.ceil((obs[c] - low[c]) / spacing - 0.5), 0), bins[c] - 1)
            flat = flat * bins[c] + n
        return flat

    def argmax(values: list[float]) -> int:
        best = max(values)
        return rng.choice([i for i, v in enumerate(values) if v == best])

    decisions = rk4_steps = 0
    began = time.perf_counter()
    for episode in range(episodes):
        eps_a = learner.epsilon(episode)
        eps_t = learner.epsilon_sample_time(episode)
        i_t = rng.randrange(len(times)) if rng.random() < eps_t else argmax(v_t)
        t_s = times[i_t]
        factor = float(shaping_factor(shaping, t_s))
        n_sub = max(math.ceil(t_s / learner.h * (1 - 1e-9)), 1)
        dt = t_s / n_sub
        lo, hi = task.initial_theta_deg
        s = [0.0, 0.0, rad(lo + (hi - lo) * rng.random()), 0.0]
        obs = [0.0, s[2], s[3]]
        state_cell = cell(obs)
        total, steps, done = 0.0, 0, False
        while not done:
            row = q[i_t][state_cell]
            a = rng.randrange(len(forces)) if rng.random() < eps_a else argmax(row)
            x_dot_before = s[1]
            for _ in range(n_sub):
                s = _rk4(s, forces[a], p, dt)
            rk4_steps += n_sub
            steps += 1
            theta, rate = abs(s[2]), abs(s[3])
            terminal = theta > fail_t
            r_c = (
                -10.0
                if (terminal or rate > fail_r)
                else (10.0 if theta < goal_t and rate < goal_r else 0.0)
            )
            r = r_c * factor if multiplicative else r_c + factor
            # timed_out of sdql.tasks.base, in plain Python like the rest of this loop
            done = terminal or steps * t_s >= task.max_time - TIME_SLACK
            obs = [(s[1] - x_dot_before) / t_s, s[2], s[3]]
            next_cell = cell(obs)
            target = r if terminal else r + learner.gamma * max(q[i_t][next_cell])
            row[a] += learner.alpha * (target - row[a])
            total += r
            state_cell = next_cell
        alpha_t = learner.alpha if learner.alpha_sample_time is None else learner.alpha_sample_time
        v_t[i_t] += alpha_t * (total / steps - v_t[i_t])
        decisions += steps
    elapsed = time.perf_counter() - began
    return {
        "decisions_per_s": decisions / elapsed,
        "rk4_steps_per_s": rk4_steps / elapsed,
        "decisions": decisions,
        "rk4_steps": rk4_steps,
        "seconds": elapsed,
    }
