"""The report's section on the modes of coupled linear plants: tables, figures and the
sentences they support, all computed from ``results["modes"]``
(:mod:`sdql.reproduction.beyond_modes`)."""

from __future__ import annotations

import math
import statistics
from typing import Any

import numpy as np

from sdql._figure import subplots
from sdql.reproduction.beyond_modes import (
    ADEQUATE,
    AIRCRAFT_SHARE,
    BAND_HORIZON,
    FAST_TARGET,
    METHODS,
    MODELS,
    MODES,
    SLOW_TARGET,
)
from sdql.reproduction.document import Report, candidates_clause, spread, workable_criterion

#: The aircraft's modes, fastest first.
AIRCRAFT_NAMES = ("short period", "phugoid")
_LABELS = {"sdql": "sdql", "era": "ERA", "n4sid": "N4SID"}


def render_modes(report: Report, results: dict[str, Any]) -> None:
    if MODES not in results:
        return
    r = results[MODES]
    settings = r["settings"]
    report.doc.h(2, "Beyond the dissertation: the modes of coupled linear plants")
    report.doc.p(
        "sdql's mode learning (dynamics.modes) on linear plants, beside ERA (python-control) "
        "and N4SID (nfoursid) on the same transitions. The truth of every mode is the "
        f"eigenvalues of the plant's A, computed here. {settings_sentence(r)}"
    )
    if r["aircraft"]["seeds"]:
        render_aircraft(report, r["aircraft"])
    if r["heading"]:
        render_higher_order(report, r["heading"])
    if r["noise"]:
        render_noise(report, r["noise"], settings["noise_lag"])
    if r["disturbance"]:
        render_disturbance(report, r["disturbance"])


def _count(values: list[int]) -> str:
    """One count ("300") or the range of several ("300–2,000")."""
    lo, hi = min(values), max(values)
    return f"{lo:,}" if lo == hi else f"{lo:,}–{hi:,}"


def part_episodes(r: dict[str, Any], part: str) -> list[int]:
    """The training episodes of one part's runs, as the results record them (older results
    record one number for the mode-learning parts; a range study records its own)."""
    if part == "disturbance":
        return part_episodes_of(r["disturbance"])
    settings = r["settings"]
    return list(settings.get("episodes_by_part", {}).get(part) or [settings["episodes"]])


_LEAD = "Training episodes and seeds of each part, as the results record them: "


def part_episodes_of(studies: list[dict[str, Any]]) -> list[int]:
    """The training episodes of the disturbance part's range studies."""
    return [int(s["episodes"]) for s in studies]


def settings_sentence(r: dict[str, Any]) -> str:
    """Each part's training episodes and seeds, counted from ``results["modes"]``."""
    parts = []
    for part, what, per, rows in (
        ("aircraft", "the aircraft", "", r["aircraft"]["seeds"]),
        ("heading", "the higher-order sweep", " per τ_a", r["heading"]),
        ("noise", "the noise part", " per σ", r["noise"]),
    ):
        if rows:
            seeds = len({row["seed"] for row in rows})
            parts.append(f"{what} {_count(part_episodes(r, part))} episodes on {seeds} seeds{per}")
    text = ""
    if parts:
        text = (
            f"{_LEAD}{'; '.join(parts)}; each of these runs learns its modes from its first "
            f"{r['settings']['record']:,} samples"
        )
    if r["disturbance"]:
        per_level = _count([int(s["seeds"]) for s in r["disturbance"]])
        text += "; " if text else _LEAD
        text += (
            f"the disturbance part {_count(part_episodes(r, 'disturbance'))} episodes on "
            f"{per_level} seeds per σ and candidate T, learning no modes"
        )
    return text + " (small settings, to keep this section to a few minutes)." if text else ""


def _pair(mode: dict[str, Any] | None, digits: int = 4) -> str:
    if mode is None:
        return "none of this kind"
    if mode["kind"] == "real":
        return f"τ {mode['tau']:.{digits}g}"
    return f"({mode['omega_n']:.{digits}g}, {mode['zeta']:.{digits}g})"


# ------------------------------------------------------------------ aircraft
def render_aircraft(report: Report, aircraft: dict[str, Any]) -> None:
    doc = report.doc
    seeds = aircraft["seeds"]
    doc.h(3, "aircraft-pitch: the Boeing 747's short period and phugoid")
    rows = []
    for s in seeds:
        for i, m in enumerate(s["modes"]):
            name = AIRCRAFT_NAMES[i] if i < len(AIRCRAFT_NAMES) else f"mode {i + 1}"
            cells = [_pair(m[k], 5) + (" ✓" if m["meets"][k] else "") for k in METHODS]
            rows.append(
                [
                    s["seed"],
                    name,
                    _pair(m["truth"], 5),
                    cells[0],
                    _pair(m["grid"]),
                    *cells[1:],
                    f"{100 * s['success']:.1f}%" if i == 0 else "",
                ]
            )
    doc.table(
        [
            "seed",
            "mode",
            "truth (ω_n, ζ)",
            "sdql refined",
            "sdql grid",
            "ERA",
            "N4SID",
            "greedy success",
        ],
        rows,
    )
    doc.p(aircraft_sentence(seeds))
    if aircraft.get("response"):
        report.figure(
            response_figure(aircraft["response"]),
            "modes-aircraft-response.png",
            "aircraft-pitch, seed 0: θ after an elevator step from rest, the plant's against "
            "what sdql's learned modes imply",
        )
        doc.p(response_sentence(aircraft["response"]))


def aircraft_sentence(seeds: list[dict[str, Any]]) -> str:
    n = len(seeds)
    count = {
        k: [
            sum(bool(s["modes"][i]["meets"][k]) for s in seeds if len(s["modes"]) > i)
            for i in (0, 1)
        ]
        for k in METHODS
    }
    parts = [
        f"{_LABELS[k]} on {count[k][0]}/{n} seeds for the short period and {count[k][1]}/{n} "
        "for the phugoid"
        for k in METHODS
    ]
    need, of = AIRCRAFT_SHARE
    held = min(count["sdql"]) * of >= need * n
    return (
        "✓ marks an estimate within the issue's target: the short period within "
        f"{100 * FAST_TARGET[0]:g}% in ω_n and {100 * FAST_TARGET[1]:g}% in ζ, the phugoid "
        f"within {100 * SLOW_TARGET[0]:g}% in ω_n and {SLOW_TARGET[1]:g} in ζ (absolute). "
        f"Met by {'; '.join(parts)}. The issue asks for both modes on at least {need} of "
        f"{of} seeds: "
        f"sdql's refined estimate {'meets' if held else 'does not meet'} it here. The "
        f"seeds' runs recorded {spread([s['episodes'] for s in seeds])} episodes in their "
        "first samples."
    )


def response_figure(response: dict[str, Any]) -> Any:
    dt = response["sample_time"]
    t = dt * np.arange(len(response["true"]))
    fig, axes = subplots(1, 2, figsize=(10, 3.8))
    for ax, end in zip(axes, (10.0, t[-1]), strict=True):
        keep = t <= end + 1e-9
        ax.plot(t[keep], np.array(response["true"])[keep], "k-", lw=2.5, label="plant (A, B)")
        for key, style, color, label in (
            ("sdql", "--", "tab:orange", "sdql refined modes"),
            ("grid", ":", "tab:blue", "sdql grid modes"),
        ):
            ax.plot(t[keep], np.array(response[key])[keep], style, color=color, label=label)
        ax.set_xlabel("time after the step [s]")
        ax.set_ylabel(f"{response['output']} [rad]")
    axes[0].set_title("the short period (first 10 s)")
    axes[1].set_title("the phugoid")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def response_sentence(response: dict[str, Any]) -> str:
    true = np.array(response["true"])
    peak = float(np.max(np.abs(true)))
    gaps = {k: float(np.max(np.abs(np.array(response[k]) - true))) / peak for k in ("sdql", "grid")}
    horizon = response["sample_time"] * (len(true) - 1)
    return (
        f"The predicted θ uses only the learned modes and input weights fitted to the run's "
        f"recorded samples (least squares), from rest under a held elevator step of "
        f"{response['step']:g} rad. Over {horizon:g} s its largest gap to the plant's θ is "
        f"{100 * gaps['sdql']:.3g}% of the plant's largest |θ| with the refined modes and "
        f"{100 * gaps['grid']:.3g}% with the grid modes."
    )


# -------------------------------------------------------------- higher order
def _adequate(err: dict[str, float] | None) -> bool:
    return err is not None and err["omega_n"] <= ADEQUATE[0] and err["zeta"] <= ADEQUATE[1]


def _err_cell(rows: list[dict[str, Any]], key: str) -> str:
    errs = [r["errors"][key] for r in rows]
    found = [e for e in errs if e is not None]
    if not found:
        return f"not oscillatory ({len(errs)}/{len(errs)})"
    w = statistics.median(e["omega_n"] for e in found)
    z = statistics.median(e["zeta"] for e in found)
    ok = sum(_adequate(e) for e in errs)
    return f"{100 * w:.3g}%, {z:.3g} ({ok}/{len(errs)})"


def render_higher_order(report: Report, heading: list[dict[str, Any]]) -> None:
    doc = report.doc
    lags = sorted({r["lag"] for r in heading})
    by_lag = {lag: [r for r in heading if r["lag"] == lag] for lag in lags}
    pair = heading[0]["pair"]
    doc.h(3, "linear-heading-lag: where one second-order mode stops being adequate")
    doc.p(
        f"The robot's heading, second order with (ω_n, ζ) = {_pair(pair)}, behind an actuator "
        "lag τ_a (order 3). The ratio is the lag's pole 1/τ_a over the pair's decay rate ζω_n. "
        "Each cell: the median over the seeds of the ω_n error (relative) and the ζ error "
        "(absolute) against the dominant pair, and on how many seeds both lie within "
        f"{100 * ADEQUATE[0]:g}% and {ADEQUATE[1]:g}. One mode is learned from the same "
        "recorded samples scored on ψ alone (SODL's question: the dominant mode of the output), "
        "where extra input lags let the fast pole's response pass into the input weights, and "
        "scored on every state; balred is python-control's balanced reduction of ψ to order 2. "
        "Learning both modes (order 3) recovers the pair with the error shown last."
    )
    rows = []
    for lag in lags:
        rs = by_lag[lag]
        two = [next((m for m in r["two"] if m["kind"] == "oscillatory"), None) for r in rs]
        two_err = [
            abs(m["omega_n"] / r["pair"]["omega_n"] - 1) if m else math.inf
            for m, r in zip(two, rs, strict=True)
        ]
        rows.append(
            [
                lag,
                f"{rs[0]['ratio']:.3g}",
                *(_err_cell(rs, key) for key, _, _ in MODELS),
                f"{100 * max(two_err):.2g}%",
            ]
        )
    doc.table(
        [
            "τ_a (s)",
            "ratio",
            *(column for _, column, _ in MODELS),
            "two modes: largest ω_n error",
        ],
        rows,
    )
    doc.p(adequacy_sentence(by_lag))
    render_band_times(report, by_lag)


def adequacy_sentence(by_lag: dict[float, list[dict[str, Any]]]) -> str:
    sentences = []
    for key, _, what in MODELS:
        good = [lag for lag, rs in by_lag.items() if all(_adequate(r["errors"][key]) for r in rs)]
        bad = [lag for lag in by_lag if lag not in good]
        ratio = {lag: rs[0]["ratio"] for lag, rs in by_lag.items()}
        if not bad:
            text = f"is adequate on every seed at every τ_a measured (ratio down to {min(ratio.values()):.3g})"
        elif not good:
            text = "is adequate at no τ_a measured"
        else:
            text = (
                f"is adequate on every seed at τ_a = {', '.join(f'{g:g}' for g in good)} s "
                f"(ratio {', '.join(f'{ratio[g]:.3g}' for g in good)}) and not at "
                f"{', '.join(f'{b:g}' for b in bad)} s"
            )
            if max(good) < min(bad):
                text += (
                    f": it stops being adequate between ratio {ratio[max(good)]:.3g} and "
                    f"{ratio[min(bad)]:.3g}"
                )
        sentences.append(f"{what} {text}.")
    return " ".join(sentences)


def render_band_times(report: Report, by_lag: dict[float, list[dict[str, Any]]]) -> None:
    """Seed 0's time into the goal band: the plant's, and each model's prediction."""
    rows = []
    for lag, rs in by_lag.items():
        t = rs[0]["band_time"]
        rows.append([lag, *(_seconds(t[k]) for k in ("plant", "pair", *BAND_MODELS))])
    report.doc.p(
        "Time (s) for ψ to enter its goal band for good after the command steps to the target "
        "from rest (the task's band, seed 0's modes), on the plant and as predicted by a "
        "unit-gain second-order model of each pair. This is the quantity a supervisor's "
        "time-to-goal prediction rests on; sdql allocate itself plans for robots in the plane "
        "and refuses a linear agent."
    )
    columns = [column for key, column, _ in MODELS if key in BAND_MODELS]
    report.doc.table(["τ_a (s)", "plant", "dominant pair", *columns], rows)
    report.doc.p(band_time_sentence(by_lag))


#: The models whose time into the band is predicted (every one but the all-states mode).
BAND_MODELS = tuple(key for key, _, _ in MODELS if key != "all")


def _seconds(value: float | None) -> str:
    return f"not within {BAND_HORIZON:g} s" if value is None else f"{value:.3g}"


def _close(times: dict[str, float | None], key: str, within: float) -> bool:
    plant, predicted = times["plant"], times[key]
    if plant is None or predicted is None:
        return plant is None and predicted is None
    return abs(predicted - plant) <= within * plant


def band_time_sentence(by_lag: dict[float, list[dict[str, Any]]], within: float = 0.10) -> str:
    """Where each model's time into the band lies within ``within`` of the plant's."""
    parts = []
    subjects = [("pair", "the dominant pair")]
    subjects += [(key, what[0].lower() + what[1:]) for key, _, what in MODELS if key in BAND_MODELS]
    for key, what in subjects:
        good = [lag for lag, rs in by_lag.items() if _close(rs[0]["band_time"], key, within)]
        where = f"τ_a = {', '.join(f'{g:g}' for g in good)} s" if good else "no τ_a measured"
        parts.append(f"{what} at {where}")
    return f"Predicted within {100 * within:g}% of the plant's time: {'; '.join(parts)}."


# ------------------------------------------------------------------ noise
_ERROR_KEYS = (("tau", "τ", True), ("omega_n", "ω_n", True), ("zeta", "ζ", False))


def _noise_cells(rows: list[dict[str, Any]], method: str) -> dict[str, list[float | None]]:
    """Per error key, the values over the seeds (None where the mode was not found)."""
    out: dict[str, list[float | None]] = {k: [] for k, _, _ in _ERROR_KEYS}
    for r in rows:
        for i, err in enumerate(r["errors"][method]):
            for k in _keys_of(r["truth"], i):
                out[k].append(None if err is None else err[k])
    return out


def _keys_of(truth: list[dict[str, Any]], i: int) -> tuple[str, ...]:
    return ("tau",) if truth[i]["kind"] == "real" else ("omega_n", "zeta")


def render_noise(report: Report, noise: list[dict[str, Any]], lag: float) -> None:
    doc = report.doc
    sigmas = sorted({r["sigma"] for r in noise})
    truth = noise[0]["truth"]
    doc.h(3, "Measurement noise: recovery error of τ, ω_n and ζ")
    doc.p(
        f"linear-heading-lag at τ_a = {lag:g} s, both modes learned (truth "
        f"{', '.join(_pair(t) for t in truth)}), with measurement noise of σ on every "
        "recorded state (rad, rad/s, rad). Median [min, max] over the seeds; τ and ω_n "
        "relative, ζ absolute; a dash where the method found no mode of that kind."
    )
    rows = []
    for sigma in sigmas:
        at = [r for r in noise if r["sigma"] == sigma]
        for method in METHODS:
            cells = _noise_cells(at, method)
            rows.append(
                [sigma, _LABELS[method]]
                + [_fmt_errors(cells[k], relative) for k, _, relative in _ERROR_KEYS]
            )
    doc.table(["σ", "method", "τ error (%)", "ω_n error (%)", "ζ error"], rows)
    report.figure(
        noise_figure(noise, sigmas),
        "modes-noise.png",
        "Recovery error of τ, ω_n and ζ against measurement noise (median and range over seeds)",
    )
    doc.p(noise_sentence(noise, sigmas))


def _fmt_errors(values: list[float | None], relative: bool) -> str:
    found = [v for v in values if v is not None]
    text = spread([100 * v for v in found] if relative else found)
    missing = len(values) - len(found)
    return text + (f" (missing on {missing})" if missing else "")


def noise_sentence(noise: list[dict[str, Any]], sigmas: list[float]) -> str:
    parts = []
    for method in METHODS:
        within = []
        for sigma in sigmas:
            cells = _noise_cells([r for r in noise if r["sigma"] == sigma], method)
            ok = all(
                v is not None and v <= (ADEQUATE[0] if relative else ADEQUATE[1])
                for k, _, relative in _ERROR_KEYS
                for v in cells[k]
            )
            within.append(ok)
        held = [s for s, ok in zip(sigmas, within, strict=True) if ok]
        parts.append(
            f"{_LABELS[method]} at σ = {', '.join(f'{s:g}' for s in held)}"
            if held
            else f"{_LABELS[method]} at no σ measured"
        )
    return (
        f"Every seed's τ and ω_n within {100 * ADEQUATE[0]:g}% and ζ within {ADEQUATE[1]:g}, "
        f"both modes: {'; '.join(parts)}."
    )


def noise_figure(noise: list[dict[str, Any]], sigmas: list[float]) -> Any:
    positive = [s for s in sigmas if s > 0]
    zero_at = min(positive) / 10 if positive else 1e-6  # σ = 0 drawn a decade below
    x = np.array([s if s > 0 else zero_at for s in sigmas])
    fig, axes = subplots(1, 3, figsize=(12, 3.6))
    for ax, (key, symbol, relative) in zip(axes, _ERROR_KEYS, strict=True):
        for method, style in zip(METHODS, ("o-", "s--", "^:"), strict=True):
            med, low, high = [], [], []
            for sigma in sigmas:
                vals = _noise_cells([r for r in noise if r["sigma"] == sigma], method)[key]
                found = [max(v, 1e-12) for v in vals if v is not None]
                med.append(float(np.median(found)) if found else np.nan)
                low.append(min(found) if found else np.nan)
                high.append(max(found) if found else np.nan)
            med_a = np.array(med)
            ax.errorbar(
                x,
                med_a,
                yerr=[med_a - np.array(low), np.array(high) - med_a],
                fmt=style,
                capsize=2,
                label=_LABELS[method],
            )
        ax.axhline(ADEQUATE[0] if relative else ADEQUATE[1], color="tab:red", lw=1, ls="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(x)
        ax.set_xticklabels([f"{s:g}" for s in sigmas], fontsize=8)
        ax.minorticks_off()
        ax.set_xlabel("measurement noise σ")
        ax.set_title(f"{symbol} error ({'relative' if relative else 'absolute'})")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


# -------------------------------------------------------------- disturbance
def render_disturbance(report: Report, studies: list[dict[str, Any]]) -> None:
    doc = report.doc
    first = studies[0]
    seeds = _count([int(s["seeds"]) for s in studies])
    doc.h(3, "Process disturbance: the largest workable T")
    doc.p(
        f"{first['config']} with white noise of σ (N) on the force at every sample, unknown to "
        "the learner: fixed-T Q-learning from scratch at each candidate T on "
        f"{seeds} seeds ({_count(part_episodes_of(studies))} episodes each), a T workable "
        f"when {workable_criterion(first)} (sdql range's rule). Each T column: the median "
        "greedy success over the seeds."
    )
    times = first["sample_times"]
    rows = []
    for s in studies:
        largest = s["largest_workable"]
        rows.append(
            [s["sigma"], "none" if largest is None else f"{largest:g} s"]
            + [f"{100 * m:.1f}%" for m in s["median_success"]]
        )
    doc.table(["σ (N)", "largest workable T", *(f"T = {t:g} s" for t in times)], rows)
    report.figure(
        disturbance_figure(studies),
        "modes-disturbance.png",
        f"{first['config']}: median success against T per disturbance level, and the largest "
        "workable T against the level",
    )
    pairs = [
        f"{'none' if s['largest_workable'] is None else format(s['largest_workable'], 'g') + ' s'} "
        f"at σ = {s['sigma']:g}"
        for s in studies
    ]
    doc.p(
        f"Largest workable T on the candidates {candidates_clause(times)}: {', '.join(pairs)} "
        f"({seeds} seeds per candidate: a small study, an indication rather than a "
        "distribution)."
    )


def disturbance_figure(studies: list[dict[str, Any]]) -> Any:
    fig, (left, right) = subplots(1, 2, figsize=(10, 3.8))
    for s in studies:
        left.plot(s["sample_times"], s["median_success"], "o-", label=f"σ = {s['sigma']:g} N")
    left.axhline(studies[0]["target"], color="tab:red", ls="--", lw=1)
    left.set_xlabel("sample time T [s]")
    left.set_ylabel("median greedy success")
    left.legend(fontsize=7)
    sig = [s["sigma"] for s in studies]
    largest = [np.nan if s["largest_workable"] is None else s["largest_workable"] for s in studies]
    right.plot(sig, largest, "ko-")
    right.set_xlabel("disturbance σ [N]")
    right.set_ylabel("largest workable T [s]")
    right.set_ylim(0, max(studies[0]["sample_times"]) * 1.05)
    fig.tight_layout()
    return fig
