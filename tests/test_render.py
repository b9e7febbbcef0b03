"""``sdql render RUN``: an animation of a run's greedy rollouts (issue 36, item 7).

Tiny runs (50 episodes) of the pendulum, the heading robot and Gymnasium's CartPole-v1
are rendered to GIFs; each GIF has exactly the frames its rollouts' lengths and the
stride give (``ceil(L / stride) + 1`` per rollout), its frames differ, and the same
seed writes the same bytes. Under a hold chosen per state, the decisions marked on the
timeline are the evaluation's own. Bad input exits 2 in one line and writes nothing.
"""

from __future__ import annotations

import itertools
import math
import shutil
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from _refusal import assert_refused, nothing_written, run_cli
from PIL import Image, ImageSequence

from sdql.experiments import runner
from sdql.plots import animate, clips

pytestmark = pytest.mark.filterwarnings("ignore::numba.core.errors.NumbaExperimentalFeatureWarning")

CONFIGS = {"pendulum": "pendulum-constant", "robot": "robot-sdql", "gym": "cartpole-v1"}


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """``sdql train NAME --episodes 50 --no-eval`` of each shipped config."""
    code, listed, err = run_cli(["list"])
    assert code == 0, err
    shipped = {line.split()[0] for line in listed.splitlines()}
    assert set(CONFIGS.values()) <= shipped
    root = tmp_path_factory.mktemp("render")
    out = {}
    for key, name in CONFIGS.items():
        out[key] = root / key
        argv = ["train", name, "--episodes", "50", "--no-eval", "--out", str(out[key])]
        code, _, err = run_cli(argv)
        assert code == 0, err
    return out


def gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as image:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(image)]


def rollout_lengths(run: Path, episodes: int, seed: int) -> list[int]:
    """L of each greedy rollout ``sdql render`` draws: the evaluation's, in samples (at
    CartPole-v1's T = 0.02 s one sample is one environment step)."""
    learner, _ = runner.load_run(run)
    evaluation = learner.evaluate(episodes, keep=episodes, seed=seed)
    return [evaluation.trajectory(i).actions.shape[0] for i in range(episodes)]


@pytest.mark.parametrize(("key", "stride"), [("pendulum", 5), ("robot", 25), ("gym", 4)])
def test_render_writes_every_frame(runs, tmp_path, key, stride):
    out = tmp_path / f"{key}.gif"
    argv = ["render", str(runs[key]), "--episodes", "2", "--stride", str(stride)]
    code, stdout, err = run_cli([*argv, "--out", str(out)])
    assert code == 0, err
    assert stdout.startswith(f"render: {out} (") and stdout.count("\n") == 1
    assert out.stat().st_size > 0
    frames = gif_frames(out)
    expected = sum(math.ceil(n / stride) + 1 for n in rollout_lengths(runs[key], 2, 0))
    assert len(frames) == expected
    assert f"({expected:,} frames of 2 greedy rollouts" in stdout
    # Every frame is new (the clock moves), and the scene itself moved: below the
    # title, the first and the last frame of the first rollout differ.
    assert all(not np.array_equal(a, b) for a, b in itertools.pairwise(frames))
    first_end = math.ceil(rollout_lengths(runs[key], 1, 0)[0] / stride)
    assert not np.array_equal(frames[0][40:300], frames[first_end][40:300])


def test_same_seed_same_file_other_seed_other_rollouts(runs, tmp_path):
    run = runs["pendulum"]
    paths = [tmp_path / "a.gif", tmp_path / "b.gif", tmp_path / "c.gif"]
    for path, seed in zip(paths, ("0", "0", "1"), strict=True):
        code, _, err = run_cli(["render", str(run), "--seed", seed, "--out", str(path)])
        assert code == 0, err
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].read_bytes() != paths[2].read_bytes()


def test_default_output_and_stride(runs):
    """Into RUN_DIR/render.gif, at a stride near real time within the frame budget."""
    run = runs["pendulum"]
    code, stdout, err = run_cli(["render", str(run)])
    assert code == 0, err
    lengths = rollout_lengths(run, 3, 0)
    learner, _ = runner.load_run(run)
    stride = clips.auto_stride(lengths, learner.best_sample_time_, animate.DEFAULT_FPS)
    assert len(gif_frames(run / animate.DEFAULT_FILE)) == clips.frame_count(lengths, stride)
    assert clips.frame_count(lengths, stride) <= clips.MAX_FRAMES
    assert f"a frame every {stride} × " in stdout


def test_holds_chosen_per_state_are_the_evaluations(tmp_path):
    """The timeline's decisions: as many, and with the same holds, as the evaluation's."""
    run = tmp_path / "adaptive"
    sets = ["--set", "sdql.selection=adaptive", "--set", "sdql.sample_times=[0.02,0.04,0.08]"]
    argv = ["train", "pendulum-constant", *sets, "--episodes", "200", "--no-eval"]
    code, _, err = run_cli([*argv, "--out", str(run)])
    assert code == 0, err
    learner, _ = runner.load_run(run)
    found, timeline = clips.plant_clips(learner, 5, seed=3)
    evaluation = learner.evaluate(5, keep=5, seed=3)
    assert timeline.holds == evaluation.holds == (0.02, 0.04, 0.08)
    assert [len(c.decisions) for c in found] == evaluation.steps.tolist()
    chosen = np.bincount(np.concatenate([c.hold_index for c in found]), minlength=3)
    assert chosen.tolist() == evaluation.hold_counts.tolist()
    assert np.count_nonzero(chosen) > 1, "a run that holds one way shows nothing"
    for clip in found:  # each decision holds its samples, the last cut at the end
        spans = np.diff(np.append(clip.decisions, clip.length))
        multiples = np.array([1, 2, 4])[clip.hold_index]
        assert np.all(spans[:-1] == multiples[:-1]) and spans[-1] <= multiples[-1]
    out = tmp_path / "adaptive.gif"
    code, _, err = run_cli(["render", str(run), "--stride", "3", "--out", str(out)])
    assert code == 0, err
    assert out.stat().st_size > 0


def test_render_leaves_matplotlib_alone(runs, tmp_path):
    had_pyplot = "matplotlib.pyplot" in sys.modules
    backend = matplotlib.rcParams._get("backend")  # read without resolving a default
    code, _, err = run_cli(["render", str(runs["pendulum"]), "--out", str(tmp_path / "p.gif")])
    assert code == 0, err
    assert matplotlib.rcParams._get("backend") == backend
    assert had_pyplot or "matplotlib.pyplot" not in sys.modules


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg is not installed")
def test_mp4_with_ffmpeg(runs, tmp_path):
    out = tmp_path / "p.mp4"
    code, _, err = run_cli(["render", str(runs["pendulum"]), "--out", str(out)])
    assert code == 0, err
    assert out.read_bytes()[4:8] == b"ftyp"


def test_refusals(runs, tmp_path, monkeypatch):
    run = runs["pendulum"]
    (tmp_path / "folder.gif").mkdir()
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", "sdql-no-ffmpeg-here")
    cases = [
        ([str(tmp_path)], "is not a run folder"),
        ([str(tmp_path / "missing")], "does not exist"),
        ([str(run), "--out", str(tmp_path / "x.png")], "--out must end in .gif or .mp4"),
        ([str(run), "--out", str(tmp_path / "folder.gif")], "is a folder"),
        ([str(run), "--out", str(tmp_path / "x.mp4")], "needs ffmpeg"),
        ([str(run), "--fps", "0"], "--fps must be > 0"),
        ([str(run), "--fps", "60"], "--fps must be at most 50 for a GIF"),
        ([str(run), "--episodes", "0"], "--episodes must be an integer >= 1"),
        ([str(run), "--stride", "0"], "--stride must be an integer >= 1"),
        ([str(run), "--seed", "-1"], "--seed must be an integer >= 0"),
    ]
    for argv, needle in cases:
        with nothing_written(tmp_path), nothing_written(run):
            assert_refused(*run_cli(["render", *argv]), needle)


def test_frame_indices():
    assert clips.frame_indices(10, 4).tolist() == [0, 4, 8, 10]
    assert clips.frame_indices(8, 4).tolist() == [0, 4, 8]
    assert clips.frame_indices(1, 5).tolist() == [0, 1]
    assert clips.frame_count([10, 8, 1], 4) == 4 + 3 + 2
    # Near real time at 20 fps: 0.01 s samples, a frame every 5; longer ones, every one.
    assert clips.auto_stride([100], 0.01, 20.0) == 5
    assert clips.auto_stride([100], 0.2, 20.0) == 1
    assert clips.frame_count([5000], clips.auto_stride([5000], 0.01, 20.0)) <= clips.MAX_FRAMES


def test_a_missing_pygame_is_named_in_one_line(runs, tmp_path, monkeypatch):
    # Gymnasium's classic-control environments draw their frames with pygame (the render
    # extra); without it the command says so, as on an install without the extra.
    import gymnasium as gym

    from sdql.plots import animate

    def no_pygame(*args, **kwargs):
        raise gym.error.DependencyNotInstalled("pygame is not installed")

    monkeypatch.setattr(animate, "gym_clips", no_pygame)
    out = tmp_path / "x.gif"
    assert_refused(*run_cli(["render", str(runs["gym"]), "--out", str(out)]), "sdql[render]")
    assert not out.exists()
