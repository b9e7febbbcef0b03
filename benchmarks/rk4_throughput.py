"""RK4 steps per second: the compiled sampled-data path against a plain NumPy loop.

For every plant, the compiled path is one call of :func:`sdql.integrate.hold_for`'s
whose sample time is ``steps * h``, so all steps run inside compiled code (a short
warm-up call, excluded from the timing, loads or compiles it first). The NumPy path is
a Python loop of classical RK4 steps of the same ``h`` whose derivative builds NumPy
arrays. Both start from the same state with the same held input, and the script checks
that they end at the same state, so the two rates measure the same arithmetic.

Usage::

    python benchmarks/rk4_throughput.py [--steps N] [--numpy-steps M] [--repeat R] [--json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from sdql.integrate import DEFAULT_STEP, hold_for, work_array
from sdql.systems import (
    CartPoleParams,
    HeadingRobotParams,
    PlanarRobotParams,
    SpeedHeadingRobotParams,
)

# --------------------------------------------------------------------------------------
# Plain NumPy derivatives: f(state, u, params) -> new array
# --------------------------------------------------------------------------------------


def cartpole_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    big_m, m, length, g = p
    sin, cos = np.sin(s[2]), np.cos(s[2])
    x_ddot = (u[0] + m * length * s[3] ** 2 * sin - m * g * sin * cos) / (big_m + m * sin**2)
    return np.array([s[1], x_ddot, s[3], (g * sin - x_ddot * cos) / length])


def planar_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    return (u - s) / p[0]


def heading_1_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    speed, tau = p[0], p[1]
    return np.array([speed * np.cos(s[2]), speed * np.sin(s[2]), (u[0] - s[2]) / tau])


def heading_2_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    speed, omega, zeta = p[0], p[2], p[3]
    psi_ddot = -2.0 * zeta * omega * s[3] + omega**2 * (u[0] - s[2])
    return np.array([speed * np.cos(s[2]), speed * np.sin(s[2]), s[3], psi_ddot])


def speed_heading_1_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    v_max, tau_v, tau_psi = p[0], p[1], p[2]
    v_dot = (np.clip(u[0], 0.0, v_max) - s[2]) / tau_v
    return np.array([s[2] * np.cos(s[3]), s[2] * np.sin(s[3]), v_dot, (u[1] - s[3]) / tau_psi])


def speed_heading_2_numpy(s: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    v_max, tau_v, omega, zeta = p[0], p[1], p[3], p[4]
    v_dot = (np.clip(u[0], 0.0, v_max) - s[2]) / tau_v
    psi_ddot = -2.0 * zeta * omega * s[4] + omega**2 * (u[1] - s[3])
    return np.array([s[2] * np.cos(s[3]), s[2] * np.sin(s[3]), v_dot, s[4], psi_ddot])


def numpy_rk4(f: Callable, state: np.ndarray, u: np.ndarray, p: np.ndarray, h: float, n: int):
    """``n`` classical RK4 steps of ``h`` (Eq. 2.11–2.15) in a Python loop; returns the state."""
    x = state.copy()
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        k1 = f(x, u, p)
        k2 = f(x + half * k1, u, p)
        k3 = f(x + half * k2, u, p)
        k4 = f(x + h * k3, u, p)
        x = x + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


# --------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    name: str
    plant: object
    state: tuple[float, ...]
    action: tuple[float, ...]
    numpy_derivative: Callable


CASES = (
    Case("cartpole", CartPoleParams(), (0.0, 0.2, 0.3, -0.1), (0.0,), cartpole_numpy),
    Case("planar", PlanarRobotParams(), (1.0, -2.0), (3.0, 4.0), planar_numpy),
    Case("heading-1", HeadingRobotParams(), (0.0, 0.0, 0.1), (0.7,), heading_1_numpy),
    Case(
        "heading-2",
        HeadingRobotParams(heading_order=2),
        (0.0, 0.0, 0.1, 0.0),
        (0.7,),
        heading_2_numpy,
    ),
    Case(
        "speed-heading-1",
        SpeedHeadingRobotParams(),
        (0.0, 0.0, 0.0, 0.1),
        (0.8, 0.7),
        speed_heading_1_numpy,
    ),
    Case(
        "speed-heading-2",
        SpeedHeadingRobotParams(heading_order=2),
        (0.0, 0.0, 0.0, 0.1, 0.0),
        (0.8, 0.7),
        speed_heading_2_numpy,
    ),
)


def measure(case: Case, steps: int, numpy_steps: int, h: float, repeat: int) -> dict:
    plant = case.plant
    advance_inplace = hold_for(plant)
    params = plant.as_array()
    state0 = np.array(case.state, dtype=np.float64)
    u = np.array(case.action, dtype=np.float64)
    work = work_array(state0.shape[0])

    # Warm-up: load (or compile) this plant's specialisation; not timed.
    advance_inplace(state0.copy(), u, params, 10 * h, h, work)

    compiled_best = np.inf
    for _ in range(repeat):
        x = state0.copy()
        start = time.perf_counter()
        n = advance_inplace(x, u, params, steps * h, h, work)
        compiled_best = min(compiled_best, time.perf_counter() - start)
        if n != steps:
            raise RuntimeError(f"{case.name}: advance_inplace took {n} steps, not {steps}")

    numpy_best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        numpy_final = numpy_rk4(case.numpy_derivative, state0, u, params, h, numpy_steps)
        numpy_best = min(numpy_best, time.perf_counter() - start)

    # Same arithmetic: the compiled path over numpy_steps steps ends at the same state.
    check = state0.copy()
    advance_inplace(check, u, params, numpy_steps * h, h, work)
    max_abs_diff = float(np.max(np.abs(check - numpy_final)))

    compiled_rate = steps / compiled_best
    numpy_rate = numpy_steps / numpy_best
    return {
        "compiled_steps_per_s": compiled_rate,
        "numpy_steps_per_s": numpy_rate,
        "ratio": compiled_rate / numpy_rate,
        "compiled_ns_per_step": 1e9 / compiled_rate,
        "numpy_us_per_step": 1e6 / numpy_rate,
        "max_abs_diff": max_abs_diff,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--steps",
        type=int,
        default=1_000_000,
        help="RK4 steps in one timed compiled call (default 1,000,000)",
    )
    parser.add_argument(
        "--numpy-steps",
        type=int,
        default=None,
        help="RK4 steps in the timed NumPy loop (default: steps / 200, at least 1,000)",
    )
    parser.add_argument("--repeat", type=int, default=3, help="timings per path; best is kept")
    parser.add_argument("--h", type=float, default=DEFAULT_STEP, help="RK4 step in s")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    numpy_steps = args.numpy_steps if args.numpy_steps is not None else max(1000, args.steps // 200)
    if args.steps < 1 or numpy_steps < 1 or args.repeat < 1 or not args.h > 0:
        parser.error("--steps, --numpy-steps and --repeat must be >= 1 and --h > 0")

    results = {c.name: measure(c, args.steps, numpy_steps, args.h, args.repeat) for c in CASES}

    if args.json:
        report = {
            "h": args.h,
            "steps": args.steps,
            "numpy_steps": numpy_steps,
            "repeat": args.repeat,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "machine": platform.machine(),
            "plants": results,
        }
        json.dump(report, sys.stdout, indent=2)
        print()
        return 0

    print(
        f"RK4 throughput, h = {args.h} s: compiled {args.steps:,} steps per call, "
        f"NumPy {numpy_steps:,} steps, best of {args.repeat}"
    )
    header = f"{'plant':<16} {'compiled steps/s':>17} {'NumPy steps/s':>14} {'ratio':>8}"
    print(header)
    print("-" * len(header))
    for name, r in results.items():
        print(
            f"{name:<16} {r['compiled_steps_per_s']:>17,.0f} {r['numpy_steps_per_s']:>14,.0f} "
            f"{r['ratio']:>7,.0f}x"
        )
    worst = max(r["max_abs_diff"] for r in results.values())
    print(f"largest |compiled - NumPy| final-state difference: {worst:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
