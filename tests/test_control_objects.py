"""What a run learned as python-control objects (issue 36, item 6): FODL's τ and SODL's
(ω_n, ζ) as TransferFunctions with the learned poles, the 747's learned modes as a
modal StateSpace with the modes' poles as eigenvalues, kept rollouts with a time vector,
and a core that imports without python-control."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sdql.experiments import config as cfg
from sdql.experiments.runner import summarize
from sdql.learn.dynamics import DynamicsResults, lti
from sdql.learn.dynamics import modes as modes_module

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

#: Poles and eigenvalues agree to this (absolute, in 1/s; the poles here are O(1)-O(10)).
TOLERANCE = 1e-9


def _same_roots(found, expected, tolerance: float = TOLERANCE) -> None:
    np.testing.assert_allclose(
        np.sort_complex(np.asarray(found, dtype=complex)),
        np.sort_complex(np.asarray(expected, dtype=complex)),
        rtol=0.0,
        atol=tolerance,
    )


def _as_summary(learner, name: str) -> dict:
    """What ``summary.json`` holds for the learner, through JSON as a run folder has it."""
    config = cfg.load(name)
    return json.loads(json.dumps(summarize(learner, config)))


# ------------------------------------------------------------------ the core
def test_the_core_imports_without_control():
    code = (
        "import sys, sdql, sdql.learn, sdql.learn.dynamics, sdql.learn.dynamics.lti, "
        "sdql.learn.evaluation; print('control' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"


def test_without_control_a_conversion_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # import control now fails
    with pytest.raises(ImportError) as error:
        lti.first_order(1.0)
    message = str(error.value)
    assert "\n" not in message
    assert 'python -m pip install "sdql[sysid]"' in message


# ------------------------------------------------------------- FODL and SODL
@pytest.fixture(scope="module")
def sodl():
    """SODL on the shipped config, one episode: enough for a learned (ω_n, ζ)."""
    return cfg.build_learner(cfg.load("robot-sodl-6-0.8")).learn(1)


@pytest.mark.parametrize("estimate", lti.STATE_ESTIMATES)
def test_sodl_transfer_function_has_the_learned_pair_as_poles(sodl, estimate):
    pytest.importorskip("control")
    result = sodl.dynamics_results()
    assert isinstance(result, DynamicsResults)
    entry = result["heading"]
    omega, zeta = {
        "refined": (entry["refined"].get("omega_n"), entry["refined"].get("zeta")),
        "grid": (entry["omega_n_hat"], entry["zeta_hat"]),
        "least_squares": (
            entry["least_squares"]["omega_n_hat"],
            entry["least_squares"]["zeta_hat"],
        ),
    }[estimate]
    g = result.to_transfer_function("heading", estimate=estimate)
    _same_roots(g.poles(), np.roots([1.0, 2.0 * zeta * omega, omega * omega]))
    assert float(np.real(g.dcgain())) == pytest.approx(1.0, abs=1e-12)
    assert (g.input_labels, g.output_labels, g.name) == (["heading_command"], ["psi"], "heading")


def test_a_run_folders_summary_gives_the_same_transfer_functions(sodl):
    pytest.importorskip("control")
    summary = _as_summary(sodl, "robot-sodl-6-0.8")
    from_folder = lti.transfer_functions(summary)
    assert list(from_folder) == ["heading"]
    _same_roots(
        from_folder["heading"].poles(), sodl.dynamics_results().to_transfer_function().poles()
    )
    # A summary's "dynamics" alone, or wrapped in the result object, reads the same.
    again = DynamicsResults(summary).to_transfer_functions()["heading"]
    _same_roots(again.poles(), lti.transfer_function(summary["dynamics"]).poles())


def test_fodl_transfer_function_has_the_pole_minus_one_over_tau():
    pytest.importorskip("control")
    learner = cfg.build_learner(cfg.load("robot-fodl-tau1")).learn(1)
    result = learner.dynamics_results()
    for estimate, tau in (
        ("refined", result["heading"]["refined"]["tau"]),
        ("grid", result["heading"]["tau_hat"]),
        ("least_squares", result["heading"]["least_squares"]["tau_hat"]),
    ):
        g = result.to_transfer_function(estimate=estimate)
        _same_roots(g.poles(), [-1.0 / tau])
        assert float(np.real(g.dcgain())) == pytest.approx(1.0, abs=1e-12)


def test_bad_requests_are_refused_in_one_line(sodl):
    pytest.importorskip("control")
    result = sodl.dynamics_results()
    with pytest.raises(ValueError, match="no learned state 'speed'; it has heading"):
        result.to_transfer_function("speed")
    with pytest.raises(ValueError, match="estimate must be one of"):
        result.to_transfer_function(estimate="best")
    with pytest.raises(ValueError, match="learned no modes"):
        result.to_state_space()
    with pytest.raises(ValueError, match="zeta must be >= 0"):
        lti.second_order(1.0, -0.1)


def _simulated(a, b, sample_time, episodes, length, seed=0):
    """Exact zero-order-hold episodes of ẋ = A x + B u under random held inputs."""
    from sdql.reproduction.beyond_modes import sampled

    rng = np.random.default_rng(seed)
    ad, bd = sampled(a, b, sample_time)
    out = []
    for _ in range(episodes):
        x = [rng.uniform(-0.2, 0.2, ad.shape[0])]
        u = rng.choice([-1.0, 0.0, 1.0], size=(length, bd.shape[1]))
        for k in range(length):
            x.append(ad @ x[-1] + bd @ u[k])
        out.append((np.array(x), u))
    return out


# ---------------------------------------------------------- the 747's modes
@pytest.fixture(scope="module")
def aircraft():
    """The shipped aircraft-pitch config, its modes from the first 500 samples
    (3 episodes); the ERA and N4SID baselines run too."""
    pytest.importorskip("control")
    pytest.importorskip("nfoursid")
    learner = cfg.build_learner(cfg.load("aircraft-pitch", ["dynamics.record=500"])).learn(3)
    return learner, learner.dynamics_results()


def test_the_747s_learned_modes_as_a_state_space_have_their_poles(aircraft):
    learner, result = aircraft
    modes = result["modes"]
    assert [m["kind"] for m in modes] == ["oscillatory", "oscillatory"]
    refined = [m["refined"] for m in modes]
    poles = np.concatenate(
        [np.roots([1.0, 2 * m["zeta"] * m["omega_n"], m["omega_n"] ** 2]) for m in refined]
    )
    _same_roots(lti.mode_poles(modes), poles)
    fitted = result.to_state_space()
    _same_roots(np.linalg.eigvals(fitted.A), poles)
    assert fitted.output_labels == ["u", "w", "q", "theta"]
    assert fitted.input_labels == ["elevator"]
    # From the run folder's summary: the same eigenvalues, one output per mode.
    summary = _as_summary(learner, "aircraft-pitch")
    alone = lti.state_space(summary)
    _same_roots(np.linalg.eigvals(alone.A), poles)
    assert alone.output_labels == ["mode0", "mode1"]
    # The learned modes are the plant's (the short period and the phugoid).
    _same_roots(poles, np.linalg.eigvals(np.array(learner.plant.A)), tolerance=1e-3)


def test_each_mode_alone_is_its_unit_gain_second_order(aircraft):
    """Modes only: output i's transfer from the one input is mode i's unit-DC-gain
    ω_n²/(s² + 2ζω_n s + ω_n²)."""
    _, result = aircraft
    system = result.to_state_space(fit_inputs=False)
    for i, mode in enumerate(m["refined"] for m in result["modes"]):
        model = lti.second_order(mode["omega_n"], mode["zeta"])
        for s in (0.0, 0.05j, 1j, 0.3 + 2j):
            np.testing.assert_allclose(system[i, 0](s), model(s), rtol=1e-9)


def test_the_fitted_state_space_sampled_is_the_implied_response(aircraft):
    """B and C from the recorded samples: sampled with a hold at T, the StateSpace gives
    the θ step response the learned modes imply (the report's figure)."""
    import control

    _, result = aircraft
    steps, step, sample_time = 600, -0.02, result.sample_time
    learned = [m["refined"] | {"kind": m["kind"]} for m in result["modes"]]
    theta = modes_module.implied_response(
        result.episodes, learned, sample_time, 3, np.full((steps, 1), step)
    )
    sampled = control.sample_system(result.to_state_space(), sample_time, "zoh")
    response = control.forced_response(
        sampled, np.arange(steps + 1) * sample_time, np.full(steps + 1, step)
    )
    np.testing.assert_allclose(
        response.outputs[3], theta, rtol=0, atol=1e-7 * np.max(np.abs(theta))
    )


def _plants():
    """(A, B) of the 747 with its elevator, with a second input, and of the heading
    with an actuator lag of 0.05 s (a real pole beside the pair (6, 0.8))."""
    from sdql.reproduction.beyond_modes import heading_matrices

    config = cfg.load("aircraft-pitch")
    a, b = np.array(config["system"]["A"]), np.array(config["system"]["B"])
    lag_a, lag_b = heading_matrices(0.05)
    return {
        "747": (a, b),
        "747, two inputs": (a, np.hstack([b, [[0.1], [1.0], [0.2], [0.0]]])),
        "heading lag": (np.array(lag_a, float), np.array(lag_b, float)),
    }


@pytest.mark.parametrize("plant", ["747", "747, two inputs", "heading lag"])
def test_with_the_true_modes_the_fitted_state_space_is_the_plant(plant):
    """Exact samples of a plant and its true modes: B and C fitted to them give the
    plant's own transfer matrix (C = I), to rounding."""
    control = pytest.importorskip("control")
    a, b = _plants()[plant]
    truth = modes_module.modes_of_eigenvalues(np.linalg.eigvals(a))
    episodes = _simulated(a, b, 0.05, episodes=6, length=300)
    fitted = lti.modes_state_space(truth, episodes=episodes, sample_time=0.05)
    reference = control.ss(a, b, np.eye(len(a)), 0)
    _same_roots(
        np.linalg.eigvals(fitted.A), np.linalg.eigvals(a), tolerance=1e-9 * np.max(np.abs(a))
    )
    for s in (0.01j, 0.1j, 1j, 0.5 + 0.3j):
        gap = np.max(np.abs(fitted(s) - reference(s))) / np.max(np.abs(reference(s)))
        assert gap < 1e-8, (s, gap)


def test_modes_only_real_and_overdamped_modes_are_their_unit_gain_models():
    control = pytest.importorskip("control")
    modes = [
        {"kind": "real", "tau": 0.25},
        {"kind": "oscillatory", "omega_n": 3.0, "zeta": 1.5},
        {"kind": "oscillatory", "omega_n": 1.0, "zeta": 0.0},
    ]
    system = lti.modes_state_space(modes)
    assert isinstance(system, control.StateSpace)
    expected = [-4.0, -4.5 + 3.0 * np.sqrt(1.25), -4.5 - 3.0 * np.sqrt(1.25), 1j, -1j]
    _same_roots(np.linalg.eigvals(system.A), expected)
    _same_roots(lti.mode_poles(modes), expected)
    models = [lti.first_order(0.25), lti.second_order(3.0, 1.5), lti.second_order(1.0, 0.0)]
    for i, model in enumerate(models):
        for s in (0.0, 0.5j, 0.3 + 2j):
            np.testing.assert_allclose(system[i, 0](s), model(s), rtol=1e-12)


# -------------------------------------------------------------- rollouts
def test_kept_rollouts_have_a_time_vector(sodl):
    evaluation = sodl.evaluate(3, keep=2)
    rollout = evaluation.trajectory(1)
    states, actions = evaluation.trajectories[1]
    np.testing.assert_array_equal(rollout.states, states)
    np.testing.assert_array_equal(rollout.actions, actions)
    np.testing.assert_array_equal(rollout.time, np.arange(states.shape[0]) * evaluation.sample_time)
    assert rollout.states.shape[0] == rollout.actions.shape[0] + 1
    with pytest.raises(IndexError, match="kept 2"):
        evaluation.trajectory(2)

    pytest.importorskip("control")
    response = evaluation.time_response(1)
    np.testing.assert_array_equal(response.time, rollout.time)
    np.testing.assert_array_equal(response.outputs, states.T)
    np.testing.assert_array_equal(response.states, states.T)
    np.testing.assert_array_equal(response.inputs[0, : len(actions)], actions)
    assert response.inputs.shape == (1, len(rollout.time)) and np.isnan(response.inputs[0, -1])
    assert response.output_labels == list(evaluation.state_names)
    assert response.input_labels == ["action"]
