"""FODL and SODL (Alg. 4.1–4.4): learning a plant's τ or (ω_n, ζ) on a grid of candidates.

Covers recovery of grid-point parameters of the heading robot (first and second order,
every SODL rate source), true values between grid points (argmax on a neighbour, the
refined estimate closer), the speed-and-heading robot with both states learned, the
combined runs that learn T, Q and the dynamics together, the frozen policy (in code and
through a config's ``dynamics.policy``), determinism, resume and save/load, measurement
noise, and the validation of every setting.

The compiled loop takes seconds to compile per (plant, task) pair, so the file uses only
three: the heading robot of order 1 and of order 2, and the speed-and-heading robot of
order 2, each with the §3.4.2 heading task. Episodes are cheap once compiled; the value
tables settle within the first ~100 episodes (the argmax after 300 episodes equalled the
one after 2000 on every run measured), so most runs here are 300 episodes.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdql.experiments import config as cfg
from sdql.experiments import runner
from sdql.learn import SDQL, QGrid
from sdql.learn.dynamics import (
    DEFAULT_OMEGAS,
    DEFAULT_TAUS,
    DEFAULT_ZETAS,
    DynamicsLearning,
    DynamicsState,
)
from sdql.response import second_order_scalar
from sdql.systems import HeadingRobotParams, SpeedHeadingRobotParams
from sdql.tasks import HeadingGoalTask
from sdql.tasks.navigation import heading_task_for

# The observation grid of robot-sdql.toml: (x [m], y [m], ψ [rad]), 1 m cells, 22.5°.
GRID = QGrid((-10.0, -10.0, -3.14159), (10.0, 10.0, 3.14159), (21, 21, 17))
EPISODES = 300
SEEDS = range(5)
HEADING = (DynamicsState("heading", 1),)
SODL_TRUTHS = ((6.0, 0.8), (10.0, 1.2))
# SODL grid spacing, the unit of "how far" for (ω_n, ζ) estimates.
OMEGA_STEP, ZETA_STEP = 2.0, 0.4

# Passing compiled plant and task functions to the loop is by design (see kernels).
pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")


def heading1(tau: float) -> HeadingRobotParams:
    return HeadingRobotParams(heading_order=1, tau_heading=tau)


def heading2(omega: float, zeta: float) -> HeadingRobotParams:
    return HeadingRobotParams(heading_order=2, omega_heading=omega, zeta_heading=zeta)


def make(
    plant,
    states=HEADING,
    *,
    seed: int = 0,
    sample_times=(0.05,),
    noise: float = 0.0,
    **kwargs,
) -> SDQL:
    """A learner on the §3.4.2 heading task with the robot-sdql hyper-parameters."""
    task = heading_task_for(HeadingGoalTask(), plant)
    return SDQL(
        plant,
        task,
        GRID,
        sample_times=sample_times,
        gamma=0.99,
        seed=seed,
        dynamics=DynamicsLearning(states=states, noise=noise),
        **kwargs,
    )


def trained(plant, states=HEADING, episodes: int = EPISODES, **kwargs) -> SDQL:
    return make(plant, states, **kwargs).learn(episodes)


def grid_distance(omega: float, zeta: float, truth: tuple[float, float]) -> float:
    """Euclidean distance to ``truth`` in grid cells, (Δω_n / 2, Δζ / 0.4).

    ω_n and ζ have different units; one grid spacing is the resolution the argmax claims,
    so measuring both in cells weighs them by what the grid can tell apart.
    """
    return math.hypot((omega - truth[0]) / OMEGA_STEP, (zeta - truth[1]) / ZETA_STEP)


def sodl_estimate(entry: dict) -> tuple[float, float]:
    return entry["omega_n_hat"], entry["zeta_hat"]


# ------------------------------------------------------------------ FODL on the grid
@pytest.fixture(scope="module")
def fodl_on_grid() -> dict[float, SDQL]:
    return {tau: trained(heading1(tau)) for tau in (0.2, 1.0)}


@pytest.mark.parametrize("tau", [0.2, 1.0])
def test_fodl_recovers_tau_on_the_grid(fodl_on_grid, tau):
    learner = fodl_on_grid[tau]
    result = learner.dynamics_results()["heading"]
    assert result["order"] == 1
    assert result["tau_hat"] == tau
    assert result["values"]["tau"] == list(DEFAULT_TAUS)
    assert result["transitions"] == learner.dynamics.record  # the buffer filled up
    fit = result["least_squares"]
    assert fit["warning"] == ""
    assert fit["tau_hat"] == pytest.approx(tau, abs=1e-6)
    # The true candidate predicts every sample up to the RK4 error, so its value is ~0
    # and every other candidate's is clearly below it.
    values = learner.dynamics_values_[0, : len(DEFAULT_TAUS)]
    i = DEFAULT_TAUS.index(tau)
    assert values[i] > -1e-5
    assert np.delete(values, i).max() < -1e-2


def test_fodl_transitions_are_the_measured_samples(fodl_on_grid):
    """Each recorded (s0, ṡ0, s_c, T, s1) is a sample of the true first-order response,
    followed by (s_prev, s_c,prev, has_prev), the sample before it."""
    learner = fodl_on_grid[0.2]
    data = learner.transitions_[0, : learner.n_transitions_[0]]
    s0, rate, command, sample_time, s1, s_prev, command_prev, has_prev = data.T
    assert np.isnan(rate).all()  # first order uses no rate
    assert np.all(sample_time == 0.05)
    exact = command + (s0 - command) * np.exp(-sample_time / 0.2)
    assert np.abs(s1 - exact).max() < 1e-7
    # Consecutive samples of an episode chain: s1 of one is s0 of the next.
    chained = s1[:-1] == s0[1:]
    assert chained.mean() > 0.95
    # ... and the next row remembers this one as its previous sample.
    follows = has_prev[1:] == 1.0
    assert np.array_equal(follows, chained)
    assert np.array_equal(s_prev[1:][follows], s0[:-1][follows])
    assert np.array_equal(command_prev[1:][follows], command[:-1][follows])


def test_dynamics_history_is_recorded_per_episode(fodl_on_grid):
    learner = fodl_on_grid[0.2]
    assert learner.dynamics_history_.shape == (EPISODES, 1, len(DEFAULT_TAUS))
    assert np.array_equal(learner.dynamics_history_[-1], learner.dynamics_values_)
    # V^π is a running sum of non-positive rewards, so it never increases.
    assert np.all(np.diff(learner.dynamics_history_, axis=0) <= 0.0)


# ------------------------------------------------------------------ SODL on the grid
@pytest.fixture(scope="module")
def sodl_on_grid() -> dict[tuple, dict]:
    """Results per (truth, rate source, seed) after ``EPISODES`` episodes."""
    out = {}
    for truth in SODL_TRUTHS:
        for source in ("model", "state", "difference", "zero"):
            states = (DynamicsState("heading", 2, rate_source=source),)
            for seed in SEEDS:
                learner = trained(heading2(*truth), states, seed=seed)
                out[truth, source, seed] = learner.dynamics_results()["heading"]
    return out


@pytest.mark.parametrize("truth", SODL_TRUTHS)
@pytest.mark.parametrize("source", ["model", "state"])
def test_sodl_recovers_omega_zeta_on_the_grid(sodl_on_grid, truth, source):
    """The default rate source ("model") and the oracle ("state") recover on every seed."""
    for seed in SEEDS:
        result = sodl_on_grid[truth, source, seed]
        assert result["order"] == 2
        assert result["rate_source"] == source
        assert sodl_estimate(result) == truth, seed
        assert result["values"]["omega_n"] == list(DEFAULT_OMEGAS)
        assert result["values"]["zeta"] == list(DEFAULT_ZETAS)
        table = np.array(result["values"]["V2"])
        i, j = DEFAULT_OMEGAS.index(truth[0]), DEFAULT_ZETAS.index(truth[1])
        assert table[i, j] > -1e-5  # the true candidate predicts exactly
        # "state" fits on the plant's rates; "model" infers ṡ0 from the previous sample
        # with each trial (ω_n, ζ), as SODL does (measured errors <= 1.3e-4 on (10, 1.2)).
        fit = result["least_squares"]
        assert fit["warning"] == ""
        assert fit["omega_n_hat"] == pytest.approx(truth[0], abs=1e-3)
        assert fit["zeta_hat"] == pytest.approx(truth[1], abs=1e-3)


@pytest.mark.parametrize("truth", SODL_TRUTHS)
@pytest.mark.parametrize("source", ["difference", "zero"])
def test_sodl_alternative_rate_sources_are_no_better_than_model(sodl_on_grid, truth, source):
    """ṡ(0) from a finite difference or zero biases every prediction, so the argmax wanders.

    Measured over seeds 0-4 (the same after 300 and 2000 episodes): "difference"
    recovers (6, 0.8) on 0 seeds and (10, 1.2) on 1; "zero" on 1 and 0. Seed 0 gives
    (4, 0.8) for (6, 0.8) with both, and (10, 2.0) / (10, 0.8) for (10, 1.2); the
    estimates scatter over the whole grid, from (2, 0.8) to (10, 2.0). "model" recovers
    on 5 of 5. (Before the dynamics had their own generator: 1 of 5 in each case.)
    """
    recovered = {s: 0 for s in ("model", source)}
    distance = {s: 0.0 for s in ("model", source)}
    for seed in SEEDS:
        for s in recovered:
            estimate = sodl_estimate(sodl_on_grid[truth, s, seed])
            recovered[s] += estimate == truth
            distance[s] += grid_distance(*estimate, truth)
    assert recovered["model"] == len(SEEDS)
    assert distance["model"] == 0.0
    assert recovered[source] < recovered["model"]
    assert distance[source] > distance["model"]


# ------------------------------------------------------------ between grid points
BETWEEN_SEEDS = range(20)
TAU_BETWEEN = 0.25
SODL_BETWEEN = (7.0, 1.0)


@pytest.fixture(scope="module")
def fodl_between() -> dict[int, dict]:
    return {
        seed: trained(heading1(TAU_BETWEEN), seed=seed).dynamics_results()["heading"]
        for seed in BETWEEN_SEEDS
    }


@pytest.fixture(scope="module")
def sodl_between() -> dict[int, dict]:
    states = (DynamicsState("heading", 2),)
    return {
        seed: trained(heading2(*SODL_BETWEEN), states, seed=seed).dynamics_results()["heading"]
        for seed in BETWEEN_SEEDS
    }


def test_fodl_between_grid_points_lands_on_a_neighbour_and_refines(fodl_between):
    """τ = 0.25 s on the 0.1 s grid: argmax 0.2 or 0.3, the refined estimate closer.

    Measured over seeds 0-19 (300 and 1000 episodes alike): 18 land on a neighbour (13
    on 0.3 with refined 0.284-0.294, 5 on 0.2 with refined 0.241-0.242), and on all 18
    the refined τ is closer to 0.25 than the argmax; seed 0 lands on 1.3 and seed 7 on
    0.4 (see the xfail test below).
    """
    neighbours = {s: r for s, r in fodl_between.items() if r["tau_hat"] in (0.2, 0.3)}
    assert len(neighbours) >= 15
    for seed, result in neighbours.items():
        refined = result["refined"]["tau"]
        assert 0.2 <= refined <= 0.3, seed
        assert abs(refined - TAU_BETWEEN) < abs(result["tau_hat"] - TAU_BETWEEN), seed
        # The least-squares fit does not need a grid.
        assert result["least_squares"]["tau_hat"] == pytest.approx(TAU_BETWEEN, abs=1e-6)


@pytest.mark.xfail(
    strict=True,
    reason=(
        "τ = 0.25 s does not land on a neighbouring grid point on every seed: seeds 0-19 "
        "give 18 on 0.2/0.3, seed 0 on 1.3 and seed 7 on 0.4 (with the shared generator "
        "before: 17, with 0.7, 0.8, 1.1), decided in the first ~10 episodes and unchanged "
        "after 3000. Each episode adds "
        "local/visits to V^π with local an EMA of the reward, so a candidate chosen N "
        "times in an episode loses ~|r|/N while an explored one loses ~0.1|r|: the early "
        "greedy candidate is barely penalised. With a plain sum as the local value "
        "(mean reward per episode) 20 of 20 seeds land on a neighbour."
    ),
)
def test_fodl_between_grid_points_every_seed_lands_on_a_neighbour(fodl_between):
    assert all(r["tau_hat"] in (0.2, 0.3) for r in fodl_between.values())


def test_sodl_between_grid_points_lands_on_a_neighbour_and_refines(sodl_between):
    """(ω_n, ζ) = (7, 1.0): argmax in {6, 8} × {0.8, 1.2}, the refined estimate closer.

    "Closer" is the Euclidean distance in grid cells (see :func:`grid_distance`); it is
    also checked per coordinate. Measured over seeds 0-19 (300 and 1000 episodes alike):
    18 land on a neighbour, (6, 0.8) on 9, (8, 1.2) on 8 and (8, 0.8) on 1, with refined
    estimates (6.47-6.64, 0.96-1.07), (7.07-7.22, 1.12-1.17) and (6.93, 1.005):
    0.04-0.43 cells from the truth against 0.71 for the argmax. Seeds 0 and 17 land on
    (6, 1.6) (refined (6.78, 1.39) and (6.74, 1.41), also closer than the argmax).
    """
    neighbours = {
        s: r
        for s, r in sodl_between.items()
        if r["omega_n_hat"] in (6.0, 8.0) and r["zeta_hat"] in (0.8, 1.2)
    }
    assert len(neighbours) >= 15
    for seed, result in neighbours.items():
        omega, zeta = result["refined"]["omega_n"], result["refined"]["zeta"]
        argmax = sodl_estimate(result)
        assert grid_distance(omega, zeta, SODL_BETWEEN) < grid_distance(*argmax, SODL_BETWEEN)
        assert abs(omega - SODL_BETWEEN[0]) <= abs(argmax[0] - SODL_BETWEEN[0]), seed
        assert abs(zeta - SODL_BETWEEN[1]) <= abs(argmax[1] - SODL_BETWEEN[1]), seed
    # The least-squares fit does not need a grid (measured error 1e-5).
    for result in sodl_between.values():
        fit = result["least_squares"]
        assert fit["omega_n_hat"] == pytest.approx(SODL_BETWEEN[0], abs=1e-3)
        assert fit["zeta_hat"] == pytest.approx(SODL_BETWEEN[1], abs=1e-3)


# ------------------------------------------------------------------ two states
def test_multistate_recovers_speed_tau_and_heading_omega_zeta():
    """§4.3.3: FODL on V and SODL on ψ of the speed-and-heading robot, in one run."""
    plant = SpeedHeadingRobotParams(
        max_speed=2.0, tau_speed=1.0, heading_order=2, omega_heading=6.0, zeta_heading=0.8
    )
    states = (DynamicsState("speed", 1), DynamicsState("heading", 2))
    for seed in (0, 1):
        learner = trained(plant, states, seed=seed)
        assert learner.dynamics_values_.shape == (2, 25)  # padded to the larger grid
        results = learner.dynamics_results()
        assert list(results) == ["speed", "heading"]
        assert results["speed"]["tau_hat"] == 1.0
        assert results["speed"]["least_squares"]["tau_hat"] == pytest.approx(1.0, abs=1e-6)
        assert sodl_estimate(results["heading"]) == (6.0, 0.8)
        fit = results["heading"]["least_squares"]
        assert (fit["omega_n_hat"], fit["zeta_hat"]) == pytest.approx((6.0, 0.8), abs=1e-3)
        # The padding beyond the 20 τ candidates is never chosen.
        assert np.all(learner.dynamics_values_[0, len(DEFAULT_TAUS) :] == 0.0)


# ------------------------------------------------------------- combined runs
SAMPLE_TIMES = (0.03, 0.05, 0.07)


@pytest.fixture(scope="module")
def combined() -> SDQL:
    return trained(heading1(0.2), sample_times=SAMPLE_TIMES)


def test_combined_run_learns_sample_time_policy_and_dynamics(combined):
    """Alg. 4.2 in Alg. 3.1: V_T, Q and V^π all learn in the same episodes."""
    assert combined.episodes_ == EPISODES
    assert np.all(combined.v_sample_time_ != 0.0)
    assert np.all(combined.sample_time_visits_ > 0)
    for i in range(len(SAMPLE_TIMES)):
        assert np.count_nonzero(combined.q_table_[i]) > 0
    for name, curve in combined.curves_.items():
        assert curve.shape == (EPISODES,), name
    assert set(combined.curves_["sample_time_index"]) == {0, 1, 2}
    assert combined.dynamics_history_.shape == (EPISODES, 1, len(DEFAULT_TAUS))
    result = combined.dynamics_results()["heading"]
    assert result["tau_hat"] == 0.2
    # The transitions mix the three T, so the fit takes its several-T path.
    data = combined.transitions_[0, : combined.n_transitions_[0]]
    assert set(np.round(data[:, 3], 12)) == set(SAMPLE_TIMES)
    assert "a_hat" not in result["least_squares"]
    assert result["least_squares"]["tau_hat"] == pytest.approx(0.2, abs=1e-6)


def test_frozen_policy_learns_only_the_dynamics(combined):
    """Alg. 4.1: with ``learn_policy=False`` and ε = 0, Q and V_T stay exactly as trained."""
    frozen = make(heading1(1.0), sample_times=SAMPLE_TIMES, learn_policy=False, epsilon=0.0)
    frozen.q_table_[:] = combined.q_table_
    frozen.v_sample_time_[:] = combined.v_sample_time_
    q_before = frozen.q_table_.copy()
    v_before = frozen.v_sample_time_.copy()
    frozen.learn(EPISODES)
    assert np.array_equal(frozen.q_table_, q_before)
    assert np.array_equal(frozen.v_sample_time_, v_before)
    assert frozen.curves_["steps"].shape == (EPISODES,)
    assert frozen.sample_time_visits_.sum() == EPISODES
    assert np.count_nonzero(frozen.dynamics_values_) > 0
    assert frozen.dynamics_results()["heading"]["tau_hat"] == 1.0


def test_learning_dynamics_does_not_change_what_sdql_learns(combined):
    """The dynamics draw from their own generator: Q, V_T and the curves are the same."""
    plain = SDQL(
        heading1(0.2),
        heading_task_for(HeadingGoalTask(), heading1(0.2)),
        GRID,
        sample_times=SAMPLE_TIMES,
        gamma=0.99,
        seed=0,
    ).learn(EPISODES)
    assert np.array_equal(plain.q_table_, combined.q_table_)
    assert np.array_equal(plain.v_sample_time_, combined.v_sample_time_)
    assert np.array_equal(plain.rng_state_, combined.rng_state_)
    assert np.array_equal(plain.counters_, combined.counters_)
    for name, curve in plain.curves_.items():
        assert np.array_equal(curve, combined.curves_[name]), name
    # Noise on the measured heading does not reach the policy either.
    noisy_run = trained(heading1(0.2), sample_times=SAMPLE_TIMES, noise=0.05)
    assert np.array_equal(noisy_run.q_table_, combined.q_table_)
    assert not np.array_equal(noisy_run.dynamics_values_, combined.dynamics_values_)


def test_no_dynamics_gives_empty_results():
    learner = SDQL(heading1(0.2), heading_task_for(HeadingGoalTask(), heading1(0.2)), GRID)
    assert learner.dynamics_results() == {}
    assert learner.dynamics_values_.shape[0] == 0
    assert learner.state_arrays()["transitions"].shape[0] == 0


# ------------------------------------------------------- through the config files
RUN_OVERRIDES = ["learning.episodes=200", "run.checkpoint_every=100"]


@pytest.fixture(scope="module")
def policy_run(tmp_path_factory):
    """A short robot-fodl-tau0.2 run folder (10 candidate T, τ = 0.2 s)."""
    out = tmp_path_factory.mktemp("runs") / "policy"
    config = cfg.load("robot-fodl-tau0.2", RUN_OVERRIDES)
    summary = runner.train(config, out, progress=False, evaluate=False, figures=False)
    return out, summary


def test_dynamics_run_summary(policy_run):
    out, summary = policy_run
    on_disk = json.loads((out / runner.SUMMARY_FILE).read_text("utf-8"))
    heading = on_disk["dynamics"]["heading"]
    assert {"tau_hat", "refined", "values", "least_squares"} <= set(heading)
    assert heading["tau_hat"] == 0.2
    assert heading["least_squares"]["tau_hat"] == pytest.approx(0.2, abs=1e-6)
    assert len(heading["values"]["V1"]) == len(heading["values"]["tau"]) == 20
    assert on_disk["dynamics"] == json.loads(json.dumps(summary["dynamics"]))


def test_frozen_policy_from_a_run_folder(policy_run, tmp_path):
    out, _ = policy_run
    trained_run, _ = runner.load_run(out)
    best = trained_run.sample_time_index(None)
    overrides = [*RUN_OVERRIDES, f'dynamics.policy="{out}"', "system.tau_heading=0.5"]
    config = cfg.load("robot-fodl-tau0.2", overrides)
    frozen = cfg.build_learner(config)
    assert frozen.learn_policy is False
    assert frozen.plant.tau_heading == 0.5
    assert frozen.sample_times == (trained_run.best_sample_time_,)
    assert frozen.epsilon.start == frozen.epsilon.end == 0.0
    assert np.array_equal(frozen.q_table_[0], trained_run.q_table_[best])
    assert np.count_nonzero(frozen.q_table_) > 0
    q_before = frozen.q_table_.copy()
    frozen.learn(200)
    assert np.array_equal(frozen.q_table_, q_before)
    result = frozen.dynamics_results()["heading"]
    assert result["tau_hat"] == 0.5
    assert result["least_squares"]["tau_hat"] == pytest.approx(0.5, abs=1e-6)

    # The same through a run folder of its own.
    second = tmp_path / "frozen"
    summary = runner.train(config, second, progress=False, evaluate=False, figures=False)
    assert summary["dynamics"]["heading"]["tau_hat"] == 0.5
    reloaded, _ = runner.load_run(second)
    assert np.array_equal(reloaded.q_table_, q_before)
    assert np.array_equal(reloaded.dynamics_values_[0], frozen.dynamics_values_[0])


def test_frozen_policy_config_errors(policy_run, tmp_path):
    out, _ = policy_run
    missing = tmp_path / "nowhere"
    with pytest.raises(cfg.ConfigError, match="does not exist"):
        cfg.load("robot-fodl-tau0.2", [f'dynamics.policy="{missing}"'])
    coarse = "learning.grid={low=[-10.0,-10.0,-3.14159],high=[10.0,10.0,3.14159],bins=[11,11,9]}"
    with pytest.raises(cfg.ConfigError, match=r"dynamics\.policy"):
        cfg.load("robot-fodl-tau0.2", [f'dynamics.policy="{out}"', coarse])
    with pytest.raises(cfg.ConfigError, match=r"dynamics\.policy"):
        cfg.load("robot-fodl-tau0.2", ["dynamics.policy=3"])


@pytest.mark.parametrize(
    "name", ["robot-fodl-tau0.2", "robot-fodl-tau1", "robot-sodl-6-0.8", "robot-multistate"]
)
def test_shipped_dynamics_configs_resolve(name):
    learner = cfg.build_learner(cfg.load(name))
    assert learner.dynamics is not None
    assert learner.learn_policy is True
    truth = learner.plant
    for state in learner.dynamics.states:
        if state.order == 1:
            true_tau = truth.tau_speed if state.name == "speed" else truth.tau_heading
            assert true_tau in state.taus
        else:
            assert truth.omega_heading in state.omegas
            assert truth.zeta_heading in state.zetas
            assert state.rate_source == "model"


# -------------------------------------------------- determinism, resume, save/load
def dynamics_arrays(learner: SDQL) -> dict[str, np.ndarray]:
    arrays = learner.state_arrays()
    return {k: v for k, v in arrays.items() if k != "wall_time_s"}


def assert_same(a: SDQL, b: SDQL) -> None:
    sa, sb = dynamics_arrays(a), dynamics_arrays(b)
    assert sa.keys() == sb.keys()
    for key in sa:
        assert np.array_equal(sa[key], sb[key], equal_nan=True), key


def test_same_seed_same_dynamics():
    a = trained(heading2(6.0, 0.8), (DynamicsState("heading", 2),), episodes=100, seed=3)
    b = trained(heading2(6.0, 0.8), (DynamicsState("heading", 2),), episodes=100, seed=3)
    assert np.array_equal(a.dynamics_values_, b.dynamics_values_)
    assert np.array_equal(a.transitions_, b.transitions_, equal_nan=True)
    assert_same(a, b)
    c = trained(heading2(6.0, 0.8), (DynamicsState("heading", 2),), episodes=100, seed=4)
    assert not np.array_equal(a.dynamics_values_, c.dynamics_values_)


def test_learning_in_parts_equals_learning_at_once(fodl_on_grid):
    whole = fodl_on_grid[0.2]
    parts = make(heading1(0.2))
    parts.learn(120).learn(EPISODES - 120, chunk=37)
    assert_same(parts, whole)


def without_timing(results: dict) -> dict:
    """``dynamics_results()`` without the least-squares wall time."""
    out = json.loads(json.dumps(results))
    for entry in out.values():
        entry["least_squares"].pop("seconds")
    return out


def test_save_load_round_trip_keeps_dynamics(tmp_path):
    learner = trained(heading1(0.2), sample_times=SAMPLE_TIMES, episodes=100, noise=0.01)
    path = tmp_path / "learner.npz"
    learner.save(path)
    loaded = SDQL.load(path)
    assert loaded.dynamics == learner.dynamics
    assert loaded.episodes_ == 100
    assert_same(loaded, learner)
    assert without_timing(loaded.dynamics_results()) == without_timing(learner.dynamics_results())
    # Continuing both gives the same run: the generator state travels too.
    learner.learn(50)
    loaded.learn(50)
    assert_same(loaded, learner)


# ------------------------------------------------------------------ measurement noise
NOISE_SEEDS = range(3)


@pytest.fixture(scope="module")
def noisy() -> dict[tuple[float, int], SDQL]:
    return {
        (sigma, seed): trained(heading1(0.2), seed=seed, noise=sigma)
        for sigma in (0.005, 0.01, 0.05)
        for seed in NOISE_SEEDS
    }


def test_noise_changes_the_values(fodl_on_grid, noisy):
    clean = fodl_on_grid[0.2]
    assert not np.array_equal(noisy[0.005, 0].dynamics_values_, clean.dynamics_values_)
    # The recorded measurements are noisy: they no longer fit the exact response.
    learner = noisy[0.05, 0]
    data = learner.transitions_[0, : learner.n_transitions_[0]]
    s0, _, command, sample_time, s1 = data[:, :5].T
    exact = command + (s0 - command) * np.exp(-sample_time / 0.2)
    assert 0.03 < np.std(s1 - exact) < 0.1


def test_small_noise_still_recovers_tau(noisy):
    """σ = 0.005 rad: τ̂ = 0.2 on every seed, least squares within 1e-3 (measured 1e-4)."""
    for seed in NOISE_SEEDS:
        result = noisy[0.005, seed].dynamics_results()["heading"]
        assert result["tau_hat"] == 0.2, seed
        assert result["least_squares"]["tau_hat"] == pytest.approx(0.2, abs=1e-3)


def test_noise_degrades_least_squares_monotonically(noisy):
    """Noise on s0 attenuates the fitted decay, so τ̂_LS falls below τ as σ grows.

    Measured over seeds 0-9 after 300 episodes (2000 alike): σ = 0.005 gives
    τ̂ = 0.2 on 10 and τ̂_LS = 0.1998-0.2000; σ = 0.01: τ̂ = 0.2 on 10, τ̂_LS =
    0.1996-0.1999; σ = 0.02: τ̂ = 0.2 on 9, τ̂_LS = 0.1987-0.1995; σ = 0.05: τ̂ = 0.2 on
    only 2 (the others anywhere from 0.3 to 1.8), τ̂_LS = 0.1941-0.1959. The grid argmax
    breaks down first: at σ = 0.05 the noise is as large as the difference between
    neighbouring candidates' predictions of a 45° turn (~0.05 rad).
    """
    error = {}
    for sigma in (0.005, 0.01, 0.05):
        fits = [
            noisy[sigma, s].dynamics_results()["heading"]["least_squares"]["tau_hat"]
            for s in NOISE_SEEDS
        ]
        error[sigma] = float(np.mean(np.abs(np.array(fits) - 0.2)))
    assert error[0.005] < error[0.01] < error[0.05]
    big = [noisy[0.05, s].dynamics_results()["heading"] for s in NOISE_SEEDS]
    assert all(0.19 < r["least_squares"]["tau_hat"] < 0.2 for r in big)


# ------------------------------------------------------------------ bad inputs
@pytest.mark.parametrize(
    ("build", "key"),
    [
        (lambda: DynamicsState("altitude", 1), "dynamics.states.name"),
        (lambda: DynamicsState("heading", 3), "dynamics.states.heading.order"),
        (lambda: DynamicsState("heading", True), "dynamics.states.heading.order"),
        (lambda: DynamicsState("heading", 1, taus=()), "dynamics.states.heading.taus"),
        (lambda: DynamicsState("heading", 1, taus=(0.1, 0.1)), "dynamics.states.heading.taus"),
        (lambda: DynamicsState("heading", 1, taus=(0.0,)), r"dynamics.states.heading.taus\[0\]"),
        (
            lambda: DynamicsState("heading", 2, zetas=(0.4, -0.8)),
            r"dynamics.states.heading.zetas\[1\]",
        ),
        (
            lambda: DynamicsState("heading", 2, omegas=(float("nan"),)),
            r"dynamics.states.heading.omegas\[0\]",
        ),
        (
            lambda: DynamicsState("heading", 2, rate_source="foo"),
            "dynamics.states.heading.rate_source",
        ),
        (
            lambda: make(heading1(0.2), (DynamicsState("speed", 1),)),
            "dynamics.states.speed",
        ),
        (
            lambda: make(heading1(0.2), (DynamicsState("heading", 2, rate_source="state"),)),
            "dynamics.states.heading.rate_source",
        ),
        (lambda: DynamicsLearning(()), "dynamics.states"),
        (
            lambda: DynamicsLearning((DynamicsState("heading", 1), DynamicsState("heading", 2))),
            "dynamics.states",
        ),
        (lambda: DynamicsLearning(HEADING, alpha=0.0), "dynamics.alpha"),
        (lambda: DynamicsLearning(HEADING, alpha=1.5), "dynamics.alpha"),
        (lambda: DynamicsLearning(HEADING, noise=-1.0), "dynamics.noise"),
        (lambda: DynamicsLearning(HEADING, epsilon=2.0), "dynamics.epsilon"),
        (lambda: DynamicsLearning(HEADING, record=-1), "dynamics.record"),
    ],
)
def test_bad_dynamics_settings_name_the_key(build, key):
    with pytest.raises(ValueError, match=key):
        build()


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ('dynamics.states=[{name="heading", order=3}]', "dynamics.states.heading.order"),
        ('dynamics.states=[{name="heading", order=1, taus=[]}]', "dynamics.states.heading.taus"),
        ('dynamics.states=[{name="heading", order=1, tau=[0.2]}]', r"dynamics.states\[0\].tau"),
        ('dynamics.states=[{name="heading"}]', r"dynamics.states\[0\]"),
        ("dynamics.states=[]", "dynamics.states"),
        ('dynamics.states="heading"', "dynamics.states"),
        ('dynamics.states=[{name="speed", order=1}]', "dynamics.states.speed"),
        ("dynamics.alpha=0", "dynamics.alpha"),
        ("dynamics.noise=-1", "dynamics.noise"),
        ("dynamics.speed=1", "dynamics.speed"),
    ],
)
def test_bad_dynamics_config_names_the_key(override, key):
    with pytest.raises(cfg.ConfigError, match=key):
        cfg.load("robot-fodl-tau0.2", [override])


@pytest.mark.parametrize("source", ["model", "state"])
def test_recorded_rate_reproduces_the_sample_under_the_truth(source):
    """``model``: ṡ(0) implied by two samples and the held command is the plant's rate.

    Each recorded (s0, ṡ0, s_c, T) predicts s1 under the true (ω_n, ζ) up to the RK4
    error whenever the greedy (true) candidate supplied ṡ0, i.e. on all but the ε
    explorations; with the oracle "state" on every sample.
    """
    omega, zeta = 6.0, 0.8
    learner = trained(
        heading2(omega, zeta), (DynamicsState("heading", 2, rate_source=source),), episodes=30
    )
    data = learner.transitions_[0, : learner.n_transitions_[0]]
    assert len(data) > 1000
    predicted = np.array(
        [second_order_scalar(s0, r, sc, t, omega, zeta)[0] for s0, r, sc, t in data[:, :4]]
    )
    exact = np.abs(predicted - data[:, 4]) < 1e-6
    if source == "state":
        assert exact.all()
    else:
        assert 0.75 < exact.mean() < 1.0  # measured 0.84-0.87 on seeds 0-2 (ε = 0.1)
