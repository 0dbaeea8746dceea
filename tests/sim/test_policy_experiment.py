"""benchmarks/policy: the learned-policy experiment end to end at a tiny budget (real robosuite Stack-place, real
training, the project's wrappers in closed loop, the probe, the analysis), and its parts against known values."""

import dataclasses
import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

# tests/ is on sys.path (tests/conftest.py), so without PyTorch `import torch` would find tests/torch as a namespace
# package and break SciPy's torch detection for the rest of the session (LIBERO's venv has no torch): skip before.
_TORCH = importlib.util.find_spec("torch")
if _TORCH is None or _TORCH.origin is None:
    pytest.skip("needs PyTorch (extra torch), not installed in this venv", allow_module_level=True)

import torch  # noqa: E402
from scipy.stats import binomtest  # noqa: E402

from policy import stats  # noqa: E402
from policy.bc import ChunkPolicy, EnsembleActor, chunk_labels  # noqa: E402
from policy.run import CONFIG_PATH, load_config, main  # noqa: E402
from policy.stack import CONDITIONS, SceneConfig, make_scene, run_to_handoff, sim_positions  # noqa: E402


def test_wilson_interval_known_values():
    # Wilson (1927) / Newcombe (1998) example: 81 of 263 -> (0.2553, 0.3662).
    low, high = stats.wilson_interval(81, 263)
    assert low == pytest.approx(0.2553, abs=1e-4) and high == pytest.approx(0.3662, abs=1e-4)
    for successes, n in ((0, 10), (10, 10), (3, 48), (47, 48)):
        expected = binomtest(successes, n).proportion_ci(method="wilson")
        assert stats.wilson_interval(successes, n) == pytest.approx((expected.low, expected.high), abs=1e-9)
    assert stats.wilson_interval(0, 0) == (0.0, 1.0)


def test_seed_permutation_p_exact():
    # Six seeds all gaining the same: only the all-plus and all-minus flips are as extreme: p = 2 / 2**6.
    assert stats.seed_permutation_p(np.full(6, 0.1)) == pytest.approx(2 / 64)
    assert stats.seed_permutation_p(np.zeros(5)) == 1.0
    # Against a direct enumeration with unequal differences.
    d = np.array([0.3, -0.1, 0.2, 0.05, 0.0, 0.15])
    flips = [np.array([(k >> i) & 1 for i in range(6)]) * 2 - 1 for k in range(64)]
    expected = np.mean([abs((f * d).sum()) >= abs(d.sum()) - 1e-12 for f in flips])
    assert stats.seed_permutation_p(d) == pytest.approx(expected)
    # Sampled (2**20 > rounds) for many seeds: a p of the right size, never 0.
    p = stats.seed_permutation_p(np.full(20, 0.1), rounds=2000)
    assert 0 < p < 0.01


def test_seed_state_bootstrap_matches_a_direct_resample():
    rng = np.random.default_rng(3)
    a, b = (rng.random((4, 6)) < 0.6).astype(float), (rng.random((4, 6)) < 0.4).astype(float)
    low, high = stats.seed_state_bootstrap(a, b, rounds=300, seed=7)
    draws = np.random.default_rng(7)
    seeds, states = draws.integers(0, 4, (300, 4)), draws.integers(0, 6, (300, 6))
    direct = [(a - b)[np.ix_(s, t)].mean() for s, t in zip(seeds, states, strict=True)]
    assert (low, high) == pytest.approx(tuple(np.percentile(direct, [2.5, 97.5])))
    assert stats.seed_state_bootstrap(np.ones((3, 5)), np.zeros((3, 5)), rounds=50) == (1.0, 1.0)


def test_verdict_readings():
    ones, zeros = np.ones((10, 40)), np.zeros((10, 40))
    assert stats.verdict(ones, zeros, 500, 2048).outcome == "cues help"
    rng = np.random.default_rng(0)
    same = (rng.random((10, 40)) < 0.5).astype(float)
    assert stats.verdict(same, same, 500, 2048).outcome == "no effect of 10 points or more"
    few = stats.verdict(ones[:2, :3], zeros[:2, :3], 500, 2048)  # all gain, but 2 seeds: p = 0.5
    assert few.outcome == "inconclusive" and few.p == pytest.approx(0.5)


def test_estimate_spread_recovers_known_spreads():
    truth = stats.Spread(base_rate=0.5, state_sd=1.2, seed_sd=0.6)
    rng = np.random.default_rng(1)
    outcomes, _ = stats.simulate_outcomes(truth, stats.effect_intercepts(truth, 0.0), 300, 400, rng)
    estimate = stats.estimate_spread(outcomes)
    assert estimate.base_rate == pytest.approx(0.5, abs=0.08)
    # First-order logit conversion: the right size, not exact.
    assert estimate.state_sd == pytest.approx(1.2, rel=0.3) and estimate.seed_sd == pytest.approx(0.6, rel=0.3)


def test_power_curve_grows_with_the_effect():
    spread = stats.Spread(0.5, 0.5, 0.2)
    rows = stats.power_curve(spread, [0.0, 0.3], seeds=10, states=40, simulations=30, bootstrap_rounds=200)
    assert rows[0]["p_cues_help"] <= 0.15 < 0.9 <= rows[1]["p_cues_help"]
    assert stats.effect_at_power(rows) == pytest.approx(0.3 * (0.8 - rows[0]["p_cues_help"]) /
                                                        (rows[1]["p_cues_help"] - rows[0]["p_cues_help"]))  # fmt: skip
    assert stats.effect_at_power([{"effect": 0.1, "p_cues_help": 0.2}]) is None


def test_episode_bootstrap():
    errors = np.array([1.0, 1.0, 4.0, 4.0, 9.0])
    episodes = np.array([0, 0, 1, 1, 2])
    rmse, low, high = stats.episode_bootstrap(errors, episodes, rounds=500)
    assert rmse == pytest.approx(math.sqrt(errors.mean()))
    assert 1.0 <= low <= rmse <= high <= 3.0
    diff, low, high = stats.paired_episode_bootstrap(errors, errors, episodes, rounds=100)
    assert (diff, low, high) == (0.0, 0.0, 0.0)


def test_chunk_labels_pad_within_each_episode():
    actions = np.arange(5 * 4, dtype=np.float32).reshape(5, 4)
    episode = np.array([0, 0, 0, 1, 1])
    labels, valid = chunk_labels(actions, episode, 3)
    np.testing.assert_array_equal(valid, [[1, 1, 1], [1, 1, 0], [1, 0, 0], [1, 1, 0], [1, 0, 0]])
    # Past its episode's end a frame's chunk repeats the episode's last action, never the next episode's.
    np.testing.assert_array_equal(labels[1, :, 0], [4, 8, 8])
    np.testing.assert_array_equal(labels[2, :, 0], [8, 8, 8])
    np.testing.assert_array_equal(labels[3, :, 0], [12, 16, 16])


def test_ensemble_actor_averages_what_each_call_predicted_for_now():
    policy = ChunkPolicy(16, 3)
    outputs = iter(torch.tensor(np.random.default_rng(0).normal(size=(3, 1, 3, 4)), dtype=torch.float32))
    policy.forward = lambda images: next(outputs)  # type: ignore[method-assign]
    actor = EnsembleActor(policy, ensemble_decay=0.5)
    actor.reset()
    images = np.zeros((2, 16, 16, 3), dtype=np.uint8)
    chunks = []
    for _ in range(3):
        action = actor(images)
        chunks.append(actor.predictions[-1])
    # Step 2: rows 2, 1, 0 of the chunks of calls 0, 1, 2, weights exp(-0.5 i), i = 0 the oldest.
    rows = np.stack([chunks[0][2], chunks[1][1], chunks[2][0]])
    weights = np.exp(-0.5 * np.arange(3)) / np.exp(-0.5 * np.arange(3)).sum()
    np.testing.assert_allclose(action[:3], weights @ rows[:, :3])
    assert action[3] == (1.0 if weights @ (1 / (1 + np.exp(-rows[:, 3]))) > 0.5 else -1.0)


def test_load_config_rejects_unknown_keys(tmp_path):
    full, smoke = load_config(CONFIG_PATH, False), load_config(CONFIG_PATH, True)
    assert full.evaluation.seeds >= 10 and full.evaluation.states >= 40 and smoke.evaluation.seeds == 1
    assert full.scene == SceneConfig() and smoke.scene.horizon < full.scene.horizon
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG_PATH.read_text().replace("ema_decay", "ema_decai"))
    with pytest.raises(ValueError, match="ema_decai"):
        load_config(bad, False)


def test_report_of_a_run_stopped_at_the_gate(tmp_path):
    from policy import report
    from policy.run import Paths

    paths = Paths.at(tmp_path)
    attempt = {"settings": {"train": {"steps": 3000}, "demos_used": 200}, "successes": 20, "n": 20, "rate": 1.0,
               "wilson95": [0.84, 1.0], "inside_gate": False, "cell": {"cell_seconds": 1.0}}  # fmt: skip
    report.write_json(paths.results / "calibration.json", {"attempts": [attempt, attempt], "gate": [0.3, 0.7],
                      "enforced": True, "passed": False, "frozen": None})  # fmt: skip
    summary = report.summarise(load_config(CONFIG_PATH, True), paths)
    text = report.markdown(summary)
    assert "Run stopped at the calibration gate" in text and "Run in progress" not in text
    assert "none of the three outcomes" in text and "gate: **FAILED" in text
    assert "Stopped at the pre-registered calibration gate" in report.evidence_paragraph(summary)


def test_report_states_the_primary_reading_once_its_pairs_are_all_in(tmp_path):
    """aimbot - plain is final when both conditions have every seed, before the other conditions' cells: its
    reading is stated; a comparison still short of seeds stays interim."""
    import shutil

    from policy import report
    from policy.run import Paths

    committed = Path(report.__file__).parent / "results"
    paths = Paths.at(tmp_path)
    (paths.results / "cells").mkdir(parents=True)
    for name in ("states.json", "demos.json", "cells/plain_seed0.json", "cells/aimbot_seed0.json",
                 "cells/random_seed0.json"):  # fmt: skip
        shutil.copy(committed / name, paths.results / name)
    config = load_config(CONFIG_PATH, True)  # one seed per condition
    config = dataclasses.replace(config, evaluation=dataclasses.replace(config.evaluation, seeds=1))
    summary = report.summarise(config, paths)
    assert summary["status"]["complete"] is False and summary["comparisons"]["aimbot - plain"]["final"] is True
    text = report.markdown(summary)
    main = summary["comparisons"]["aimbot - plain"]
    assert f"**Reading (pre-registered criteria): {main['reading']}.**" in text
    assert "the primary comparison is complete, the secondary conditions' cells are still running" in text
    evidence = report.evidence_paragraph(summary)
    assert f"Outcome (pre-registered): **{main['reading']}**" in evidence
    secondary = summary["comparisons"]["aimbot - random"]
    assert secondary["final"] and f"aimbot - random = {report._pts(secondary['difference'])}" in evidence
    assert "fixed_only" not in evidence  # none of its cells here: no reading of it
    assert "**Wall time** so far:" in text  # not complete
    # With a second seed required, the same cells are interim and no reading is stated.
    two = dataclasses.replace(config, evaluation=dataclasses.replace(config.evaluation, seeds=2))
    interim = report.summarise(two, paths)
    assert interim["comparisons"]["aimbot - plain"]["final"] is False
    assert "**Reading:** none yet (run in progress)." in report.markdown(interim)
    assert "(interim: " in report.markdown(interim) and "Run in progress" in report.evidence_paragraph(interim)


def _attempt(successes: int, demos: int, steps: int = 3000) -> dict:
    return {"settings": {"train": {"steps": steps}, "demos_used": demos}, "successes": successes, "n": 20,
            "rate": successes / 20, "inside_gate": 0.3 <= successes / 20 <= 0.7}  # fmt: skip


def test_calibration_resumed_above_the_gate_walks_the_demonstration_ladder_to_the_first_rung_inside(
    tmp_path, monkeypatch
):
    from policy import report, run
    from policy.run import Log, Paths, Runner, calibrate

    paths = Paths.at(tmp_path)
    config = load_config(CONFIG_PATH, False)
    assert config.calibration.demos_ladder == (100, 70, 50, 35, 25, 18, 12)
    # The v2 record: 20/20 with 200 demos, 19/20 on the ladder's first rung (100); the ladder goes on at 70.
    report.write_json(paths.results / "calibration.json", {"attempts": [_attempt(20, 200), _attempt(19, 100)]})
    successes_by_demos = {70: 17, 50: 12}  # 85%: above; 60%: inside
    trained: list[int] = []

    def fake_cell(condition, seed, config, paths, settings, states):
        assert condition == "plain" and seed == config.calibration.seed and settings.train.steps == 3000
        trained.append(settings.demos_used)
        return {"successes": successes_by_demos[settings.demos_used], "n": 20}

    monkeypatch.setattr(run, "run_cell", fake_cell)
    log = Log(paths.cache / "progress.log")
    settings = calibrate(config, paths, Runner(1, log), [], log)
    assert trained == [70, 50] and settings is not None and settings.demos_used == 50
    record = json.loads((paths.results / "calibration.json").read_text())
    assert record["passed"] is True and record["frozen"]["demos_used"] == 50
    assert [a["inside_gate"] for a in record["attempts"]] == [False, False, False, True]
    assert record["adjustment"].startswith("plain 20/20 above the gate: the first N demonstrations")
    # Resumed once more: nothing is retrained, the same settings come back.
    assert calibrate(config, paths, Runner(1, log), [], log) == settings and trained == [70, 50]


@pytest.mark.parametrize(
    ("attempts", "reason"),
    [
        ([_attempt(20, 200), _attempt(19, 100), _attempt(4, 70)], "a rung fell below the gate"),
        ([_attempt(20, 200)] + [_attempt(19, n) for n in (100, 70, 50, 35, 25, 18, 12)], "the ladder is exhausted"),
        ([_attempt(2, 200), _attempt(5, 200, steps=6000)], "below the gate: one retry only"),
    ],
)
def test_calibration_fails_without_training_when_the_rule_is_exhausted(tmp_path, attempts, reason):
    from policy import report
    from policy.run import Log, Paths, Runner, calibrate

    paths = Paths.at(tmp_path)
    config = load_config(CONFIG_PATH, False)
    report.write_json(paths.results / "calibration.json", {"attempts": attempts})
    log = Log(paths.cache / "progress.log")
    assert calibrate(config, paths, Runner(1, log), [], log) is None, reason  # nothing run: run_cell needs a cache
    record = json.loads((paths.results / "calibration.json").read_text())
    assert record["passed"] is False and record["frozen"] is None and len(record["attempts"]) == len(attempts)


def test_calibration_below_the_gate_retries_once_with_more_steps(tmp_path):
    from policy.run import next_calibration

    config = load_config(CONFIG_PATH, False)
    record: dict = {}
    settings = next_calibration(config, [_attempt(2, 200)], record)
    assert settings is not None and settings.train.steps == 6000 and settings.demos_used == 200
    assert record["adjustment"] == "plain 2/20 below the gate: 6000 gradient steps"


def test_handoff_is_deterministic_and_holds_cube_a():
    env = make_scene(SceneConfig())
    try:
        first = run_to_handoff(env, 123)
        other = run_to_handoff(env, 124)
        again = run_to_handoff(env, 123)
        assert first.ok and again.ok and first.expert.phase == "carry"
        assert first.state_hash == again.state_hash != other.state_hash
        positions = sim_positions(env)
        assert positions["cube_a"][2] > positions["cube_b"][2] + 0.05  # carried above cube B's top
        assert set(first.obs) == {"agentview_image", "robot0_eye_in_hand_image"}
    finally:
        env.close()


@pytest.mark.timeout(900)
def test_smoke_run_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--smoke", "--out", str(out)]) == 0
    results = out / "results"
    summary = json.loads((results / "summary.json").read_text())
    config = load_config(CONFIG_PATH, True)
    assert summary["status"] == {"cells_done": len(CONDITIONS), "cells_total": len(CONDITIONS), "complete": True}
    identity = summary["identity"]
    assert identity["same_training_actions_in_every_cell"] and identity["same_handoff_state_hash_per_state"]
    assert identity["same_state_seeds_in_every_cell"]
    assert identity["training_actions_sha256"] == [identity["demos_actions_sha256"]]
    for condition in CONDITIONS:
        cell = json.loads((results / "cells" / f"{condition}_seed0.json").read_text())
        assert cell["n"] == config.evaluation.states and 0 <= cell["successes"] <= cell["n"]
        assert all(1 <= e["steps"] <= config.scene.horizon for e in cell["episodes"])
        assert len(cell["train"]["loss_curve"]) >= 1 and math.isfinite(cell["train"]["final_loss"])
        probe = json.loads((results / "probe" / f"{condition}.json").read_text())
        assert math.isfinite(probe["train_loss"]) and math.isfinite(probe["held_out_loss"])
        assert {"carry", "approach"} <= set(probe["held_out"]["phase"])
    assert set(summary["comparisons"]) == {"aimbot - plain", "random - plain", "aimbot - random",
                                           "fixed_only - plain", "wrist_only - plain"}  # fmt: skip
    assert set(summary["probe"]["versus_plain"]) == {f"{c} - plain" for c in CONDITIONS if c != "plain"}
    assert set(summary["probe"]["sanity_carry_frames"]) == {"fixed_only - aimbot", "wrist_only - plain"}
    calibration = json.loads((results / "calibration.json").read_text())
    assert calibration["enforced"] is False and len(calibration["attempts"]) == 1
    report = (results / "report.md").read_text()
    assert "Run complete: 5 of 5 cells" in report and "Reading (pre-registered criteria)" in report
    for plot in ("plot.png", "loss.png"):
        assert (out / plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The demos carry each condition's cues, on its views only.
    demos = json.loads((results / "demos.json").read_text())
    shares = demos["share_of_frames_with_cues_per_view"]
    assert shares["plain"] == [0.0, 0.0] and min(shares["aimbot"]) > 0.9
    assert shares["fixed_only"][1] == 0.0 and shares["wrist_only"][0] == 0.0
    assert all(demos["ablation_views_equal_aimbot"].values())
    # A second invocation resumes: nothing is recorded or trained again, the results stay.
    capsys.readouterr()
    assert main(["--smoke", "--out", str(out)]) == 0
    log = capsys.readouterr().out
    assert "training on" not in log and "recording" not in log and "calibration attempt" not in log
    assert json.loads((results / "summary.json").read_text())["conditions"] == summary["conditions"]
