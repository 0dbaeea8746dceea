"""The policy experiment's analysis of whatever cells exist: identity checks, success per condition, the
pre-registered comparisons, power by simulation, the probe table, plots, and the report (results/summary.json,
results/report.md, and the README blocks of the real run)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from policy import stats
from policy.stack import CONDITIONS

COMPARISONS = (("aimbot", "plain"), ("random", "plain"), ("aimbot", "random"), ("fixed_only", "plain"),
               ("wrist_only", "plain"))  # fmt: skip
POWER_EFFECTS = (0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30)
# Before any plain cell exists, the power simulation assumes these logit-scale spreads (an audit's order of
# magnitude for shared initial states and training seeds); replaced by estimates from the plain cells.
ASSUMED_STATE_SD, ASSUMED_SEED_SD = 1.5, 0.5
# The probe table's columns: (name, per-frame squared-error key, frames' phases).
PROBE_ROWS = (
    ("A-to-B, place frames", "place_squared_cm2", ("carry", "lower")),
    ("A-to-B, carry frames", "place_squared_cm2", ("carry",)),
    ("EE-to-A, approach frames", "approach_squared_cm2", ("approach", "descend")),
)
BLOCK = re.compile(r"(<!-- {name}:begin -->\n).*?(<!-- {name}:end -->)", re.S)
COLOURS = {"plain": "#888888", "aimbot": "#2ca02c", "random": "#9467bd", "fixed_only": "#1f77b4",
           "wrist_only": "#ff7f0e"}  # fmt: skip


def _read(path: Path) -> Any:
    return json.loads(path.read_text()) if path.exists() else None


def load_cells(results: Path) -> dict[tuple[str, int], dict[str, Any]]:
    """The finished cells under ``results/cells``, by (condition, seed)."""
    cells = {}
    for path in sorted((results / "cells").glob("*.json")):
        cell = json.loads(path.read_text())
        cells[(cell["condition"], cell["seed"])] = cell
    return cells


def outcome_matrix(cells: dict[tuple[str, int], dict[str, Any]], condition: str, seeds: list[int]) -> np.ndarray:
    """``(S, T)`` 0/1 successes of ``condition`` for ``seeds`` (rows) on the shared states (columns, in order)."""
    return np.array([[float(e["success"]) for e in cells[(condition, s)]["episodes"]] for s in seeds])


def identity_checks(cells: dict[tuple[str, int], dict[str, Any]], states: list[int], demos: dict[str, Any]) -> dict:
    """That every cell trained on the same actions and ran the same initial states, bit for bit."""
    hashes_per_state: list[set[str]] = [set() for _ in states]
    same_states = True
    for cell in cells.values():
        same_states &= [e["seed"] for e in cell["episodes"]] == states
        for i, e in enumerate(cell["episodes"][: len(states)]):
            hashes_per_state[i].add(e["state_hash"])
    actions = {(c["actions_sha256"], c["settings"]["demos_used"]) for c in cells.values()}
    return {
        "cells": len(cells),
        "same_state_seeds_in_every_cell": bool(same_states),
        "same_handoff_state_hash_per_state": all(len(h) <= 1 for h in hashes_per_state),
        "handoff_state_hashes": [sorted(h)[0] if h else None for h in hashes_per_state],
        "training_actions_sha256": sorted(a for a, _ in actions),
        "same_training_actions_in_every_cell": len(actions) <= 1,
        "demos_actions_sha256": demos["actions_sha256"] if demos else None,
    }


def condition_summary(cells: dict[tuple[str, int], dict[str, Any]], condition: str, rounds: int) -> dict | None:
    seeds = sorted(s for c, s in cells if c == condition)
    if not seeds:
        return None
    outcomes = outcome_matrix(cells, condition, seeds)
    episodes = [e for s in seeds for e in cells[(condition, s)]["episodes"]]
    low, high = stats.seed_state_bootstrap(outcomes, np.zeros_like(outcomes), rounds)
    return {
        "seeds": seeds,
        "rate": float(outcomes.mean()),
        "interval95": [low, high],
        "per_seed": [float(r) for r in outcomes.mean(axis=1)],
        "successes": int(outcomes.sum()),
        "n": int(outcomes.size),
        "dropped": float(np.mean([e["dropped"] for e in episodes])),
        "median_closest_xy_cm": float(np.median([e["min_xy_m"] for e in episodes]) * 100),
        "final_train_loss": [cells[(condition, s)]["train"]["final_loss"] for s in seeds],
    }


def probe_summary(paths_results: Path, rounds: int) -> dict[str, Any]:
    """Per condition the probe's losses and held-out RMSE (cm) with 95% intervals over held-out episodes; the
    built-in sanity check on carry frames."""
    probes = {c: _read(paths_results / "probe" / f"{c}.json") for c in CONDITIONS}
    table: dict[str, Any] = {}
    for c, p in probes.items():
        if p is None:
            continue
        held = p["held_out"]
        phase, episode = np.array(held["phase"]), np.array(held["episode"])
        rows = {}
        for name, key, phases in PROBE_ROWS:
            select = np.isin(phase, phases)
            if select.any():
                rows[name] = stats.episode_bootstrap(np.array(held[key])[select], episode[select], rounds)
        table[c] = {"train_loss": p["train_loss"], "held_out_loss": p["held_out_loss"], "rmse_cm": rows,
                    "train_seconds": p["train"]["train_seconds"]}  # fmt: skip

    def difference(a: str, b: str, key: str, phases: tuple[str, ...]) -> dict[str, Any]:
        """RMSE(a) - RMSE(b) on the same held-out frames, 95% interval over held-out episodes."""
        held = probes[a]["held_out"]
        select = np.isin(np.array(held["phase"]), phases)
        d = stats.paired_episode_bootstrap(np.array(held[key])[select],
                                           np.array(probes[b]["held_out"][key])[select],
                                           np.array(held["episode"])[select], rounds)  # fmt: skip
        return {"difference_cm": d[0], "interval95": [d[1], d[2]], "matches": d[1] <= 0 <= d[2]}

    sanity = {
        f"{a} - {b}": difference(a, b, "place_squared_cm2", ("carry",))
        for a, b in (("fixed_only", "aimbot"), ("wrist_only", "plain"))
        if probes.get(a) and probes.get(b)
    }
    versus_plain = {
        f"{c} - plain": {name: difference(c, "plain", key, phases) for name, key, phases in PROBE_ROWS}
        for c in CONDITIONS
        if c != "plain" and probes.get(c) and probes.get("plain")
    }
    return {"table": table, "sanity_carry_frames": sanity, "versus_plain": versus_plain}


def summarise(config: Any, paths: Any) -> dict[str, Any]:
    """summary.json's content from whatever exists under ``paths.results``."""
    ev = config.evaluation
    cells = load_cells(paths.results)
    states = (_read(paths.results / "states.json") or {}).get("evaluation", [])
    demos = _read(paths.results / "demos.json")
    calibration = _read(paths.results / "calibration.json")
    total = ev.seeds * len(CONDITIONS)
    conditions = {c: condition_summary(cells, c, ev.bootstrap_rounds) for c in CONDITIONS}
    comparisons = {}
    for treated, baseline in COMPARISONS:
        seeds = sorted(s for c, s in cells if c == treated and (baseline, s) in cells)
        if not seeds:
            continue
        v = stats.verdict(outcome_matrix(cells, treated, seeds), outcome_matrix(cells, baseline, seeds),
                          ev.bootstrap_rounds, ev.permutation_rounds)  # fmt: skip
        # Final once both conditions have every seed: later cells (other conditions) cannot change it.
        comparisons[f"{treated} - {baseline}"] = {"seeds": seeds, "difference": v.difference, "p_permutation": v.p,
                                                  "interval95": list(v.interval), "reading": v.outcome,
                                                  "final": len(seeds) == ev.seeds}  # fmt: skip
    plain_seeds = sorted(s for c, s in cells if c == "plain")
    if len(plain_seeds) >= 2:
        spread = stats.estimate_spread(outcome_matrix(cells, "plain", plain_seeds))
        source = f"estimated from the {len(plain_seeds)} plain cells"
    else:
        calibrated = bool(calibration and calibration.get("attempts"))
        base = calibration["attempts"][-1]["rate"] if calibrated else 0.5
        spread = stats.Spread(float(np.clip(base, 0.05, 0.95)), ASSUMED_STATE_SD, ASSUMED_SEED_SD)
        source = (f"assumed (no two plain cells yet): base rate {'from the calibration' if calibrated else '50%'}, "
                  f"state sd {ASSUMED_STATE_SD}, seed sd {ASSUMED_SEED_SD} (logit)")  # fmt: skip
    curve = stats.power_curve(spread, list(POWER_EFFECTS), ev.seeds, ev.states, ev.power_simulations)
    cell_seconds = [c["cell_seconds"] for c in cells.values()]
    probe = probe_summary(paths.results, config.probe.bootstrap_rounds)
    wall = (
        (demos or {}).get("seconds", 0.0)
        + sum(cell_seconds)
        + sum(a["cell"]["cell_seconds"] for a in (calibration or {}).get("attempts", []))
        + sum(p["train_seconds"] for p in probe["table"].values())
        + (_read(paths.results / "probe_episodes.json") or {}).get("seconds", 0.0)
    )
    return {
        "status": {"cells_done": len(cells), "cells_total": total, "complete": len(cells) == total},
        "identity": identity_checks(cells, states, demos),
        "calibration": calibration
        and {k: v for k, v in calibration.items() if k != "attempts"}
        | {"attempts": [{k: v for k, v in a.items() if k != "cell"} for a in calibration["attempts"]]},
        "demos": demos and {k: v for k, v in demos.items() if k != "seeds"},
        "conditions": {c: s for c, s in conditions.items() if s is not None},
        "comparisons": comparisons,
        "power": {
            "spread": spread.__dict__,
            "source": source,
            "seeds": ev.seeds,
            "states": ev.states,
            "simulations": ev.power_simulations,
            "curve": curve,
            "effect_at_80_percent_power": stats.effect_at_power(curve),
        },  # fmt: skip
        "probe": probe,
        "timing": {
            "cell_seconds_mean": float(np.mean(cell_seconds)) if cell_seconds else None,
            "cell_seconds_range": [min(cell_seconds), max(cell_seconds)] if cell_seconds else None,
            "wall_seconds_sum": wall,
        },  # fmt: skip
    }


def plot_success(summary: dict[str, Any], path: Path) -> None:
    """Success per condition: mean over seeds and states with its two-way bootstrap 95% interval, seeds as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    names = [c for c in CONDITIONS if c in summary["conditions"]]
    for i, c in enumerate(names):
        s = summary["conditions"][c]
        low, high = s["interval95"]
        ax.bar(i, s["rate"], width=0.6, color=COLOURS[c], alpha=0.85)
        ax.errorbar(i, s["rate"], yerr=[[s["rate"] - low], [high - s["rate"]]], color="black", capsize=5)
        ax.scatter(i + np.linspace(-0.2, 0.2, len(s["per_seed"])), s["per_seed"], color="black", s=8, zorder=3)
    ax.set_xticks(range(len(names)), [f"{c}\n{len(summary['conditions'][c]['seeds'])} seeds" for c in names],
                  fontsize=8)  # fmt: skip
    ax.set_ylim(0, 1)
    ax.set_ylabel("success (95% CI, seeds x states; dots: seeds)", fontsize=8)
    status = summary["status"]
    progress = f"{status['cells_done']}/{status['cells_total']} cells"
    cmp = summary["comparisons"].get("aimbot - plain")
    head = "" if status["complete"] else f"INTERIM {progress}"
    if cmp:
        result = f"aimbot - plain = {cmp['difference'] * 100:+.1f} pts [{cmp['interval95'][0] * 100:+.1f}, " \
                 f"{cmp['interval95'][1] * 100:+.1f}], p = {cmp['p_permutation']:.3f}"  # fmt: skip
        if status["complete"]:
            head = result
        elif cmp["final"]:
            head = f"{result} ({len(cmp['seeds'])} pairs, final)\nother conditions INTERIM, {progress}"
        else:
            head = f"{head}: {result}"
    ax.set_title(f"Stack-place, image BC. {head}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_loss(cells: dict[tuple[str, int], dict[str, Any]], path: Path) -> None:
    """Training loss against gradient step per condition: the mean over seeds, the seeds' range shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=120)
    for c in CONDITIONS:
        curves = [np.array(cell["train"]["loss_curve"]) for (k, _), cell in sorted(cells.items()) if k == c]
        if not curves:
            continue
        length = min(len(x) for x in curves)
        steps = curves[0][:length, 0]
        losses = np.stack([x[:length, 1] for x in curves])
        ax.plot(steps, losses.mean(axis=0), color=COLOURS[c], label=f"{c} ({len(curves)} seeds)", lw=1.2)
        ax.fill_between(steps, losses.min(axis=0), losses.max(axis=0), color=COLOURS[c], alpha=0.15)
    ax.set_yscale("log")
    ax.set_xlabel("gradient step")
    ax.set_ylabel("training loss (chunk MSE + 0.5 BCE)", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _pts(x: float) -> str:
    return f"{x * 100:+.1f}"


def _interval(pair: list[float]) -> str:
    return f"[{_pts(pair[0])}, {_pts(pair[1])}]"


def markdown(summary: dict[str, Any]) -> str:
    """The report: status, gates, identity checks, tables, power, probe, wall time, reading."""
    status = summary["status"]
    cal = summary["calibration"]
    stopped = bool(cal and cal.get("enforced") and cal.get("passed") is False)
    lines = []
    if stopped:
        lines.append(f"**Run stopped at the calibration gate, as pre-registered: {status['cells_done']} of "
                     f"{status['cells_total']} cells.** The plain policy was outside the 30-70% gate after the "
                     "adjustment rule, so no cell was run and there is no reading of the cues' effect; the probe, "
                     "which involves no policy, was run.")  # fmt: skip
    elif status["complete"]:
        lines.append(f"**Run complete: {status['cells_done']} of {status['cells_total']} cells.**")
    else:
        lines.append(f"**Run in progress: {status['cells_done']} of {status['cells_total']} cells.** A comparison's "
                     "reading is stated once both of its conditions have all their seeds (no later cell can "
                     "change it); every other number below is INTERIM (the cells finished so far), not the "
                     "result.")  # fmt: skip
    lines.append("")
    lines.append("**Gates.**")
    if cal:
        for i, a in enumerate(cal["attempts"], 1):
            train = a["settings"]["train"]
            lines.append(f"- calibration attempt {i} (plain, seed 0, {train['steps']} steps, "
                         f"{a['settings']['demos_used']} demos): {a['successes']}/{a['n']} = {a['rate'] * 100:.0f}% "
                         f"(95% Wilson {a['wilson95'][0] * 100:.0f}-{a['wilson95'][1] * 100:.0f}%) on the calibration "
                         f"states; gate {cal['gate'][0] * 100:.0f}-{cal['gate'][1] * 100:.0f}%: "
                         f"{'inside' if a['inside_gate'] else 'outside'}")  # fmt: skip
        if cal.get("adjustment"):
            lines.append(f"- adjustment (the pre-registered rule, README): {cal['adjustment']}")
        verdict = "passed" if cal.get("passed") else ("FAILED: the run stopped" if cal.get("frozen") is None
                                                      else "not passed (smoke run: not enforced)")  # fmt: skip
        lines.append(f"- gate: **{verdict}**")
    else:
        lines.append("- calibration not run yet")
    ident = summary["identity"]
    demos = summary["demos"]
    if demos:
        lines.append(
            f"- demonstrations: {demos['episodes']} kept of {demos['attempts']} expert attempts, "
            f"{demos['frames']} frames ({demos['frames_per_episode'][0]}-{demos['frames_per_episode'][2]} per "
            f"episode), actions sha256 `{demos['actions_sha256']}`; fixed-only's fixed view and wrist-only's "
            f"wrist view equal aimbot's on every frame: {all(demos['ablation_views_equal_aimbot'].values())}"
        )
    same_states = ident["same_state_seeds_in_every_cell"] and ident["same_handoff_state_hash_per_state"]
    lines.append(
        f"- identity over {ident['cells']} cells: same training actions in every cell "
        f"{ident['same_training_actions_in_every_cell']}, same initial states (seeds and hand-off state "
        f"hashes) in every cell {same_states}"
    )
    lines += [
        "",
        "| condition | seeds | success (seeds x states) | 95% interval | per seed | A dropped | median closest "
        "A-B | final training loss |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c, s in summary["conditions"].items():
        lines.append(f"| {c} | {len(s['seeds'])} | {s['successes']}/{s['n']} = {s['rate'] * 100:.1f}% | "
                     f"{s['interval95'][0] * 100:.1f}-{s['interval95'][1] * 100:.1f}% | "
                     f"{', '.join(f'{r * 100:.0f}' for r in s['per_seed'])} | {s['dropped'] * 100:.0f}% | "
                     f"{s['median_closest_xy_cm']:.1f} cm | {np.mean(s['final_train_loss']):.4f} |")  # fmt: skip
    lines += ["", "| comparison | paired seeds | difference (points) | seed permutation p | 95% interval (seeds x "
              "states bootstrap) | pre-registered reading |", "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for name, cmp in summary["comparisons"].items():
        reading = cmp["reading"] if cmp["final"] else f"(interim: {cmp['reading']})"
        lines.append(f"| {name} | {len(cmp['seeds'])} | {_pts(cmp['difference'])} | {cmp['p_permutation']:.3f} | "
                     f"{_interval(cmp['interval95'])} | {reading} |")  # fmt: skip
    power = summary["power"]
    sp = power["spread"]
    effect = power["effect_at_80_percent_power"]
    lines += ["", f"**Power** (simulation, {power['simulations']} experiments per effect, {power['seeds']} seeds x "
              f"{power['states']} shared states, the same tests; spread {power['source']}: base rate "
              f"{sp['base_rate'] * 100:.0f}%, state sd {sp['state_sd']:.2f}, seed sd {sp['seed_sd']:.2f} logit): "
              f"80% power to read \"cues help\" at "
              f"{'an effect of ' + _pts(effect) + ' points' if effect is not None else 'no effect up to +30 points'}.",
              "", "| true effect (points) | " + " | ".join(_pts(r["effect"]) for r in power["curve"]) + " |",
              "| --- |" + " --- |" * len(power["curve"]),
              "| P(\"cues help\") | " + " | ".join(f"{r['p_cues_help']:.2f}" for r in power["curve"]) + " |",
              "| P(\"no effect of 10 points or more\") | "
              + " | ".join(f"{r['p_no_large_effect']:.2f}" for r in power["curve"]) + " |"]  # fmt: skip
    probe = summary["probe"]
    if probe["table"]:
        names = sorted({n for t in probe["table"].values() for n in t["rmse_cm"]})
        lines += ["", "**Probe** (the policy's encoder, trained from scratch with a linear head; held-out episodes; "
                  "RMSE of the 3-D offset in cm, 95% interval over held-out episodes):", "",
                  "| condition | training loss | held-out loss | " + " | ".join(names) + " |",
                  "| --- | --- | --- |" + " --- |" * len(names)]  # fmt: skip
        for c, t in probe["table"].items():
            cols = [f"{t['rmse_cm'][n][0]:.2f} [{t['rmse_cm'][n][1]:.2f}, {t['rmse_cm'][n][2]:.2f}]"
                    if n in t["rmse_cm"] else "-" for n in names]  # fmt: skip
            lines.append(f"| {c} | {t['train_loss']:.4f} | {t['held_out_loss']:.4f} | " + " | ".join(cols) + " |")
        if probe["versus_plain"]:
            lines += ["", "| RMSE difference (cm), 95% interval over held-out episodes | "
                      + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]  # fmt: skip
            for pair, rows in probe["versus_plain"].items():
                cells = [f"{rows[n]['difference_cm']:+.2f} [{rows[n]['interval95'][0]:+.2f}, "
                         f"{rows[n]['interval95'][1]:+.2f}]" for n in names]  # fmt: skip
                lines.append(f"| {pair} | " + " | ".join(cells) + " |")
            lines.append("")
        for name, s in probe["sanity_carry_frames"].items():
            lines.append(f"- sanity, carry frames, RMSE {name}: {s['difference_cm']:+.2f} cm "
                         f"[{s['interval95'][0]:+.2f}, {s['interval95'][1]:+.2f}]: "
                         f"{'matches (interval holds 0)' if s['matches'] else 'DOES NOT match'}")  # fmt: skip
    timing = summary["timing"]
    if timing["cell_seconds_mean"] is not None:
        so_far = "" if status["complete"] else " so far"
        lines += ["", f"**Wall time**{so_far}: {timing['wall_seconds_sum'] / 3600:.1f} h summed over stages "
                  f"(demos, probe episodes, calibration, cells, probe); a cell "
                  f"{timing['cell_seconds_mean'] / 60:.0f} min on average "
                  f"({timing['cell_seconds_range'][0] / 60:.0f}-{timing['cell_seconds_range'][1] / 60:.0f} min; "
                  "cells run two at a time; per-cell times and load averages in results/cells/)."]  # fmt: skip
    lines.append("")
    main = summary["comparisons"].get("aimbot - plain")
    if main and main["final"]:
        lines.append(f"**Reading (pre-registered criteria): {main['reading']}.** aimbot - plain = "
                     f"{_pts(main['difference'])} points, 95% interval {_interval(main['interval95'])}, seed "
                     f"permutation p = {main['p_permutation']:.3f}, over all {len(main['seeds'])} paired seeds"
                     + ("." if status["complete"] else "; the primary comparison is complete, the secondary "
                        "conditions' cells are still running."))  # fmt: skip
    elif stopped:
        rates = ", ".join(f"{a['successes']}/{a['n']}" for a in cal["attempts"])
        lines.append(f"**Reading:** none of the three outcomes: the calibration gate failed (plain {rates} on the "
                     "calibration states). A task the plain policy solves almost always leaves no room for a gain of "
                     "10 points; the experiment needs a harder placement before it can answer.")  # fmt: skip
    else:
        lines.append("**Reading:** none yet (run in progress).")
    if summary["conditions"]:  # write_all draws the plots once a cell exists
        lines += ["", "![success per condition](plot.png)", "", "![training loss](loss.png)"]
    return "\n".join(lines) + "\n"


def evidence_paragraph(summary: dict[str, Any]) -> str:
    """The top-level README's paragraph."""
    status = summary["status"]
    main = summary["comparisons"].get("aimbot - plain")
    text = (
        "Stack-place on robosuite (the expert grasps cube A, an image-only ACT-style CNN carries, aligns, lowers "
        "and releases), plain vs AimBot vs misaligned cues, paired training seeds on shared held-out states. "
    )
    cal = summary["calibration"]
    if cal and cal.get("enforced") and cal.get("passed") is False:
        rates = ", ".join(f"{a['successes']}/{a['n']}" for a in cal["attempts"])
        text += (f"**Stopped at the pre-registered calibration gate**: the plain policy stacked {rates} "
                 "calibration states (gate 30-70%), a ceiling that leaves no room for the cues to help; no cells "
                 "were run.")  # fmt: skip
    elif main and main["final"]:
        text += (f"Outcome (pre-registered): **{main['reading']}**: aimbot - plain = {_pts(main['difference'])} points "
                 f"{_interval(main['interval95'])}, p = {main['p_permutation']:.3f}, {len(main['seeds'])} paired "
                 "seeds.")  # fmt: skip
        secondary = [
            f"{name} = {_pts(c['difference'])} {_interval(c['interval95'])} ({c['reading']})"
            for name, c in summary["comparisons"].items()
            if name != "aimbot - plain" and c["final"]
        ]
        if secondary:
            text += " Secondary (pre-registered criteria, points): " + "; ".join(secondary) + "."
        if not status["complete"]:
            text += (
                f" The other conditions' cells are still running ({status['cells_done']} of "
                f"{status['cells_total']} cells)."
            )
    else:
        text += f"Run in progress: {status['cells_done']} of {status['cells_total']} cells; interim numbers only."
    return text + ("\n\n![policy experiment](benchmarks/policy/plot.png)\n" if summary["conditions"] else "\n")


def replace_block(path: Path, name: str, content: str) -> None:
    """Replace the text between ``<!-- name:begin -->`` and ``<!-- name:end -->`` in ``path``."""
    text = path.read_text()
    pattern = re.compile(BLOCK.pattern.format(name=name), re.S)
    if not pattern.search(text):
        raise ValueError(f"{path}: no <!-- {name}:begin --> ... <!-- {name}:end --> block")
    path.write_text(pattern.sub(lambda m: m.group(1) + content + m.group(2), text))


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` as JSON atomically (a temporary file renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=1))
    tmp.replace(path)


def write_all(config: Any, paths: Any, readmes: tuple[Path, Path] | None, log: Any) -> dict[str, Any]:
    """Analyse, write results/summary.json, results/report.md, plot.png, loss.png and, for the real run, the blocks
    of ``readmes`` (this folder's README, the top-level one); returns the summary."""
    summary = summarise(config, paths)
    write_json(paths.results / "summary.json", summary)
    text = markdown(summary)
    (paths.results / "report.md").write_text(text)
    if summary["conditions"]:
        plot_success(summary, paths.out / "plot.png")
        plot_loss(load_cells(paths.results), paths.out / "loss.png")
    if readmes is not None:
        replace_block(readmes[0], "policy-results", text)
        replace_block(readmes[1], "policy-evidence", evidence_paragraph(summary))
    status = summary["status"]
    log(f"analysis: {status['cells_done']} of {status['cells_total']} cells")
    return summary
