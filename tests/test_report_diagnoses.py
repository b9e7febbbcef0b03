"""The report's diagnoses are written from results.json when it renders.

Each test takes the committed reproduction (docs/reproduction/results.json, so no
training runs), breaks the premise of one diagnosis, and checks that the sentence built
on it changes or disappears. The checklist shows a diagnosis only where its claim does
not hold, so most checks call the diagnosis functions themselves; a few render the
whole report.
"""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import pytest

from sdql.reproduction import chapter3, chapter4, chapter5, report

COMMITTED = Path(__file__).resolve().parent.parent / "docs" / "reproduction" / "results.json"


@pytest.fixture(scope="module")
def committed():
    return json.loads(COMMITTED.read_text())


@pytest.fixture(scope="module")
def rendered(committed, tmp_path_factory):
    """The report of the committed results, rendered once (without the shipped figures)."""
    return markdown(copy.deepcopy(committed), tmp_path_factory.mktemp("rendered"))


@pytest.fixture
def results(committed):
    return copy.deepcopy(committed)


def markdown(results, out: Path) -> str:
    return report.build(results, out).markdown()


def checklist_row(text: str, claim: str) -> str:
    start = text.index("## Checklist of the dissertation's claims")
    return next(line for line in text[start:].splitlines() if line.startswith(f"| {claim}"))


# ---------------------------------------------------------------- Table 3.3
def test_quadratic_sign_and_size_are_measured(results):
    said = chapter3.quadratic_diagnosis(results, _ref_table_3_3())
    assert "is positive on every seed" in said
    assert "not its sign" in said
    for row in results["pendulum-quadratic"]["seeds"]:  # every longer T's V_T negative
        for t in row["V_T"]:
            if t != "0.01":
                row["V_T"][t] = -abs(row["V_T"][t]) - 0.01
    said = chapter3.quadratic_diagnosis(results, _ref_table_3_3())
    assert "is positive on no seed" in said
    assert "not its sign" not in said


def test_quadratic_names_only_the_settings_that_hold(results):
    said = chapter3.quadratic_diagnosis(results, _ref_table_3_3())
    assert "The claim holds on every seed under «k = 4, w_T = gap», «k = 4, w_T = 2 gaps»" in said
    for entry in results["sensitivity"]["table_3_3"]["settings"].values():
        entry["holds"] = 0
    said = chapter3.quadratic_diagnosis(results, _ref_table_3_3())
    assert "No setting of the sensitivity study makes it hold on every seed" in said
    assert "k = 4, w_T = gap" not in said


def _ref_table_3_3():
    from sdql.reproduction import dissertation

    return dissertation()["section_3_4_1_inverted_pendulum"]["table_3_3_quadratic_reward"]


# ---------------------------------------------------------------- Table 3.4
def test_robot_band_counts_and_workable_clause_follow_the_numbers(results):
    said = chapter3.robot_diagnosis(results)
    assert "every T ≤ 0.1 s is workable" not in said  # the old, unmeasured claim
    assert "inside 0.75–0.95 on 2/5 seeds" in said
    assert "measured 0.05, 0.1 s, and 2 of them are workable by its criterion" in said
    assert "one-sided Clopper–Pearson lower bound" in said  # the criterion, not the median
    study = results["workable-range"]["robot-sdql"]
    study["range"]["workable"] = [False] * len(study["sample_times"])
    for row in results["robot-sdql"]["seeds"]:
        row["success"] = 0.9
    said = chapter3.robot_diagnosis(results)
    assert "and 0 of them are workable" in said
    assert "inside 0.75–0.95 on every seed" in said


def test_robot_rise_of_v_t_is_computed(results):
    assert "rises with T at every step, as" in chapter3.robot_diagnosis(results)
    for row in results["robot-sdql"]["seeds"]:
        row["V_T"]["0.05"] = 10.0  # a peak in the middle
    said = chapter3.robot_diagnosis(results)
    assert "at every step" not in said and "as the average reward" not in said
    assert re.search(r"rises with T at \d/9 steps", said)


def test_robot_five_times_the_episodes_counts(results):
    five = results["sensitivity"]["table_3_4"]["settings"]["5 × the episodes"]
    assert "above on 2/5 seeds" in chapter3.robot_diagnosis(results)
    for f in five["seeds"]:
        f["success"]["config"] = 0.5
    said = chapter3.robot_diagnosis(results)
    assert "With 5 × the episodes it is 0.5 [0.5, 0.5]: inside 0.75–0.95 on no seed" in said


# ---------------------------------------------------------------- §3.4.2
def test_degrade_clauses_follow_their_conditions(results):
    said = chapter3.degrade_diagnosis(results)
    assert "it holds on no seed" in said
    assert "so a hold of 0.08 s is inside what it tolerates" in said
    assert "The dissertation's drop is not reproduced." in said
    results["workable-range"]["robot-sdql"]["largest_workable"] = 0.05
    live = results["sensitivity"]["section_3_4_2"]["settings"]["ψ_c from the last command"]
    live["holds"] = 3
    said = chapter3.degrade_diagnosis(results)
    assert "inside what it tolerates" not in said
    assert "it holds on some seeds: «ψ_c from the last command» (3/5)" in said
    assert "not reproduced" not in said


def test_degrade_does_not_count_settings_that_cannot_change_the_runs(results):
    said = chapter3.degrade_diagnosis(results)
    assert "Under the 5 other settings" in said  # 11 less ε_T, both R and the three w_T
    # An inert setting holding would not be a finding about these runs: it is not counted.
    results["sensitivity"]["section_3_4_2"]["settings"]["R = total per second"]["holds"] = 5
    assert "some seeds" not in chapter3.degrade_diagnosis(results)


def test_degrade_calibration_clause(results):
    cal = results["calibration"]
    said = chapter3.degrade_diagnosis(results)
    assert f"With {cal['episodes']:,} episodes" in said and "holds on no seed" in said
    cal["holds"] = 2
    said = chapter3.degrade_diagnosis(results)
    assert "the claim holds on 2/5 seeds" in said and "not reproduced" not in said
    del results["calibration"]
    assert "episodes, so that" not in chapter3.degrade_diagnosis(results)


# ---------------------------------------------------------------- Table 3.1
def test_shaping_fall_words_are_computed(results):
    said = chapter3.shaping_diagnosis(results)
    assert "higher at 0.1 s on every seed." in said
    assert "No setting of the sensitivity study shows the fall" in said
    none = results["reward-shaping-study"]["none"]["success_by_T"]
    none["0.1"][0], none["0.01"][0] = 0.01, 0.9
    results["sensitivity"]["table_3_1_falls"]["settings"]["k = 8, w_T = gap"]["holds"] = 1
    said = chapter3.shaping_diagnosis(results)
    assert "higher at 0.1 s on 4/5 seeds." in said
    assert "The fall appears on some seeds under «k = 8, w_T = gap»." in said


def test_grows_most_seeds_is_computed(results):
    said = chapter3.grows_diagnosis(results)
    assert "Under «R = total per second» (the sensitivity study's best setting)" in said
    assert "f = 1 picks 0.06–0.1 s" in said  # not "that bias is gone"
    assert "on most seeds (4/5)" in said
    settings = results["sensitivity"]["table_3_1_grows"]["settings"]
    for name in ("R = total per second", "k = 4, w_T = gap", "ψ_c from the last command"):
        settings[name]["holds"] = 2
    said = chapter3.grows_diagnosis(results)
    assert "Under «k = 2, w_T = 2 gaps»" in said  # now the first of the settings tied best
    assert "a minority of seeds (2/5)" in said


def test_grows_little_room_only_when_f1_picks_the_longest(results):
    assert "little room" not in chapter3.grows_diagnosis(results)  # one seed picks 0.05 s
    results["reward-shaping-study"]["none"]["best_T"] = [0.1, 0.1, 0.09, 0.1, 0.1]
    assert "little room" in chapter3.grows_diagnosis(results)


# ---------------------------------------------------------------- Chapter 4
def test_bounded_range_is_split_and_each_part_judged(results, rendered, tmp_path):
    text = rendered
    inside = checklist_row(text, "Accurate inside 0.006 < T < 1")
    outside = checklist_row(text, "Fails outside 0.006 < T < 1")
    assert "| holds |" in inside and "| does not hold |" in outside
    assert "the dissertation misses it at 16 of its 18 table T there" in outside
    # Break the premise: sdql fails outside the range too.
    for key, table in results["fodl-sample-times"].items():
        if key.startswith("exact/"):
            for t, values in table.items():
                if not 0.006 < float(t) < 1:
                    table[t] = [0.5] * len(values)
    outside = checklist_row(markdown(results, tmp_path), "Fails outside 0.006 < T < 1")
    assert "| 90/90 | holds |" in outside


def test_rounded_hold_note_compares_with_the_dissertation(results):
    from sdql.reproduction import dissertation

    ref = dissertation()["section_4_4_sample_time_ranges"]["table_4_10_tiny"]
    theirs = {f"{t:g}": v for t, v in zip(ref["T"], ref["argmax_tau"], strict=True)}
    ours = results["fodl-sample-times"]["rounded/table_4_10"]
    note = chapter4._rounded_note("fodl-sample-times", ours, 0.2, 0.006, theirs)
    assert "the T at which the dissertation's table misses it" in note
    assert "at T = 0.001, 0.002, 0.003, 0.004 s that is no step" in note
    ours["0.005"] = [0.2] * 5
    note = chapter4._rounded_note("fodl-sample-times", ours, 0.2, 0.006, theirs)
    assert "the T at which the dissertation's table misses it" not in note
    assert "the dissertation's table misses it at 0.001, 0.002" in note


# ---------------------------------------------------------------- Chapter 5
def test_homogeneous_picks_are_explained_by_predicted_times_not_a_tie_break(results):
    row = results["chapter_5"]["homogeneous-sim2"]
    ref = {"G1": "A2", "G2": "A3", "G3": "A1"}
    said = chapter5.diagnosis("homogeneous-sim2", row, ref)
    assert "lowest agent index" not in said
    # The committed runs (trained until flown): 5/5 pick another, 4 slower, 1 tied.
    assert "slower in the makespan on 4 of them" in said and "tied on 1" in said
    # Make every run's predicted times tie the dissertation's assignment with its pick.
    for run in row["makespan"]:
        for agent in run["predicted_times"]:
            for goal in run["predicted_times"][agent]:
                run["predicted_times"][agent][goal] = 5.0
    said = chapter5.diagnosis("homogeneous-sim2", row, ref)
    assert "slower in the makespan on 0 of them and tied on 5" in said


def test_legs_are_counted_by_the_controller_that_flew_them(results):
    # The committed missions: 100 legs of the makespan missions, every one on its policy
    # (each pair trained until its policy flies its legs).
    assert chapter5.legs_by_controller(results) == {"policy": 100, "planned": 0, "pursuit": 0}
    assert chapter5.legs_by_controller(results, scope="heterogeneous") == {
        "policy": 50,
        "planned": 0,
        "pursuit": 0,
    }
    said = chapter5.controller_paragraph(results)
    assert "fly 100 legs, one per assigned goal: 100 on the learned policy, 0 on a policy" in said
    assert "Every leg of these missions flew on its learned policy." in said
    row = results["chapter_5"]["homogeneous-sim2"]["makespan"][0]
    agent = row["assignment"]["G1"]
    row["controllers"][agent] = "pursuit"
    assert chapter5.legs_by_controller(results) == {"policy": 99, "planned": 0, "pursuit": 1}
    assert (
        "99 on the learned policy, 0 on a policy planned on the learned dynamics and 1 on "
        "the pursuit" in chapter5.controller_paragraph(results)
    )


def test_a_leg_off_its_policy_is_named_with_its_measured_reason(results):
    said = chapter5.controller_paragraph(results)
    assert "The legs off their policy" not in said
    run = results["chapter_5"]["homogeneous-sim2"]["makespan"][3]
    agent = run["assignment"]["G2"]
    pair = f"{agent}-G2"
    reason = "its policy, on its learned dynamics, did not reach the goal within 30 s"
    run["controllers"][agent] = "pursuit"
    run["fallbacks"][pair] = {"controller": "pursuit", "reason": reason}
    record = results["chapter_5"]["homogeneous-sim1"]["makespan"][3]["training"][pair]
    record.update(extra_chunks=record["max_chunks"], flown=False, success_rate=0.5)
    record.update(episodes=10_000 + record["max_chunks"] * record["chunk_episodes"])
    said = chapter5.controller_paragraph(results)
    assert (
        f"The legs off their policy (1): homogeneous-sim2 seed 3, {agent} to G2 (pursuit): {reason}; trained 110,000 episodes, 10 extra chunks (the cap), greedy success 0.5 from the training's uniform starts."
        in said
    )
    assert "Every leg of these missions" not in said


def test_the_training_sentence_counts_the_chunks_and_names_the_capped_pairs(results):
    records = chapter5.training_records(results)
    assert len(records) == 90  # 2 families × 5 seeds × 3 agents × 3 goals
    said = chapter5.training_sentence(results)
    assert (
        "each pair first trains 10,000 episodes, then, while its greedy policy fails a leg, 10,000 more at a time"
        in said
    )
    capped = [k for k, r in records.items() if not r["flown"]]
    assert f"{len(capped)} still failed a leg at the cap: " in said
    for family, seed, pair in capped:
        assert f"{family} seed {seed}, {pair.replace('-', ' to ')}: from (" in said
    for row in results["chapter_5"].values():
        for run in row["makespan"]:
            for record in run["training"].values():
                record["flown"] = True
    assert "every one flew all its legs by the end." in chapter5.training_sentence(results)
    for row in results["chapter_5"].values():
        for run in row["makespan"]:
            del run["training"]
    assert chapter5.training_sentence(results) == ""  # an older results.json says nothing


def test_sim1_note_needs_the_sum_runs_to_agree_more(results):
    row = results["chapter_5"]["homogeneous-sim1"]
    ref = {"G1": "A3", "G2": "A2", "G3": "A1"}
    assert "reference NOTES item 5" in chapter5.diagnosis("homogeneous-sim1", row, ref)
    row["sum"] = copy.deepcopy(row["makespan"])
    assert "reference NOTES item 5" not in chapter5.diagnosis("homogeneous-sim1", row, ref)


# ---------------------------------------------------------------- the whole report
def test_checklist_states_each_criterion_in_numbers(rendered):
    text = rendered
    assert "| claim | holds when | seeds agreeing | verdict |" in text
    row = checklist_row(text, "Robot SDQL picks a non-minimal T with ≈ 85% success (Table 3.4) |")
    assert "greedy success at it in [0.75, 0.95]" in row
    assert "success at 0.08 s < success at 0.05 s − 0.05" in checklist_row(
        text, "Fixed-T Q-learning degrades at a longer T (§3.4.2) |"
    )
    calibrated = checklist_row(text, "Fixed-T Q-learning degrades at a longer T (§3.4.2), cal")
    assert "median success at 0.05 s is 0.82 ± 0.05" in calibrated


def test_settings_marked_as_the_same_runs_are_the_same_runs(committed, rendered):
    """The rule that marks a setting "not counted" agrees with the measured runs."""
    from sdql.reproduction import sensitivity

    marked = 0
    for entry in committed["sensitivity"].values():
        settings = entry["settings"]
        for name, outcome in settings.items():
            copy_of = sensitivity.same_runs(name, entry["config"])
            if copy_of is not None:
                marked += 1
                assert outcome["seeds"] == settings[copy_of]["seeds"], (entry["claim"], name)
    assert marked == 6  # ε_T, both R and the three 2-gap w_T, on the one-T claim only
    assert rendered.count("not counted: the runs of «default»") == 3


def test_a_render_changes_with_the_results(committed, rendered, tmp_path):
    before = rendered
    changed = copy.deepcopy(committed)
    changed["reward-shaping-study"]["none"]["success_by_T"]["0.1"] = [0.0] * 5
    after = markdown(changed, tmp_path)
    old = checklist_row(before, "Success falls with T under f = 1 (Table 3.1) |")
    assert "higher at 0.1 s on every seed" in old
    new = checklist_row(after, "Success falls with T under f = 1 (Table 3.1) |")
    assert "| 5/5 | holds |" in new and "higher at 0.1 s" not in new


def test_render_only_writes_the_report_from_results_json(committed, rendered, tmp_path, capsys):
    from sdql.cli import main

    (tmp_path / "results.json").write_text(json.dumps(committed))
    assert main(["reproduce", "--render-only", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "report.md").read_text()
    assert text == rendered  # no figures in either folder
    assert "(rendered, nothing run)" in capsys.readouterr().out
    assert main(["reproduce", "--render-only", "--out", str(tmp_path / "empty")]) == 2
    assert "no results.json" in capsys.readouterr().err


def test_the_committed_report_is_the_render_of_the_committed_results(committed, tmp_path):
    """docs/reproduction/report.md is what this code renders from its results.json."""
    shipped = COMMITTED.parent
    out = tmp_path / "r"
    out.mkdir()
    for png in shipped.glob("*.png"):
        (out / png.name).write_bytes(png.read_bytes())
    assert markdown(copy.deepcopy(committed), out) == (shipped / "report.md").read_text()


def test_constant_diagnosis_counts_the_seeds(results):
    said = chapter3.constant_diagnosis(results)
    assert "SDQL picks 0.01 s; some longer T's V_T exceeds V_T at 0.01 s on no seed." == said
    results["pendulum-constant"]["seeds"][0]["V_T"]["0.05"] = 99.0
    results["pendulum-constant"]["seeds"][0]["best_T"] = 0.05
    said = chapter3.constant_diagnosis(results)
    assert "SDQL picks 0.01–0.05 s" in said and "on 1/5 seeds" in said


def test_dynamics_and_arrival_rows_follow_the_results(results, tmp_path):
    for row in results["robot-fodl-tau1"]["seeds"][:2]:
        row["dynamics"]["heading"]["tau_hat"] = 0.7
    arrivals = results["chapter_5"]["heterogeneous-sim3"]["makespan"][0]["arrivals"]
    arrivals[next(iter(arrivals))] = None
    text = markdown(results, tmp_path)
    dynamics = checklist_row(text, "Dynamics recovered: robot-fodl-tau1")
    assert "| 3/5 | partly |" in dynamics and "[0.7, 0.7, 1.0, 1.0, 1.0]" in dynamics
    reached = checklist_row(text, "heterogeneous-sim3: every goal reached within 30 s")
    assert (
        "| 4/5 | partly |" in reached and "late or missing arrivals over all seeds: 1;" in reached
    )
