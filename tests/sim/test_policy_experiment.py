"""benchmarks/policy: the learned-policy experiment end to end at a tiny budget (real robosuite Stack, real
training, the project's wrappers in closed loop), and its statistics against known values."""

import json
import math

import numpy as np
import pytest
from scipy.stats import binomtest

from policy import stats
from policy.run import SMOKE, main
from policy.stack import CONDITIONS, EXPERT_KEYS, SceneConfig, StackExpert, env_action, make_scene, seed_next_reset


def test_wilson_interval_known_values():
    # Wilson (1927) / Newcombe (1998) example: 81 of 263 -> (0.2553, 0.3662).
    low, high = stats.wilson_interval(81, 263)
    assert low == pytest.approx(0.2553, abs=1e-4) and high == pytest.approx(0.3662, abs=1e-4)
    for successes, n in ((0, 10), (10, 10), (3, 48), (47, 48)):
        expected = binomtest(successes, n).proportion_ci(method="wilson")
        assert stats.wilson_interval(successes, n) == pytest.approx((expected.low, expected.high), abs=1e-9)
    assert stats.wilson_interval(0, 0) == (0.0, 1.0)


def test_two_proportion_test_and_power():
    z, p = stats.two_proportion_z_test(60, 100, 45, 100)
    assert z == pytest.approx(2.1239, abs=1e-3) and p == pytest.approx(0.0337, abs=1e-3)
    assert stats.two_proportion_z_test(0, 5, 0, 5) == (0.0, 1.0)
    # Fleiss' formula, 0.5 -> 0.6 at alpha 0.05, power 0.8: 388 per group (387.3 rounded up).
    assert stats.episodes_for_gain(0.5) == 388
    assert stats.episodes_for_gain(0.2) < stats.episodes_for_gain(0.5)


def test_paired_permutation_p():
    a = np.array([1, 1, 1, 1, 1, 1, 0, 0])
    b = np.zeros(8)
    # Six discordant pairs all one way: exact two-sided p = 2 / 2**6.
    assert stats.paired_permutation_p(a, b) == pytest.approx(2 / 64)
    assert stats.paired_permutation_p(a, a) == 1.0
    rng = np.random.default_rng(0)
    many = rng.integers(0, 2, 200)
    assert 0.0 < stats.paired_permutation_p(many, rng.integers(0, 2, 200)) <= 1.0


def test_expert_stacks_from_seeded_initial_state():
    env = make_scene(SceneConfig())
    try:
        starts = []
        for _ in range(2):
            seed_next_reset(env, 123)
            env.reset()
            starts.append(np.asarray(env._observables["cubeA_pos"].obs).copy())
        np.testing.assert_array_equal(starts[0], starts[1])  # seeded resets: identical initial states
        seed_next_reset(env, 124)
        env.reset()
        assert not np.allclose(np.asarray(env._observables["cubeA_pos"].obs), starts[0])
        seed_next_reset(env, 123)
        env.reset()
        expert = StackExpert()
        for _ in range(90):
            env.step(env_action(expert({k: env._observables[k].obs for k in EXPERT_KEYS})))
            if env._check_success() and expert.phase == "retreat":
                break
        assert env._check_success(), f"expert ended in phase {expert.phase}"
    finally:
        env.close()


@pytest.mark.timeout(900)
def test_smoke_run_end_to_end(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["--smoke", "--out", str(out)]) == 0
    results = json.loads((out / "results.json").read_text())
    config = results["config"]
    per_condition = config["seeds"] * config["episodes"]
    assert config["demos"] == SMOKE.demos and results["demos"]["kept"] == SMOKE.demos
    for condition in CONDITIONS:
        c = results["conditions"][condition]
        assert c["n"] == per_condition and 0 <= c["successes"] <= c["n"]
        low, high = c["wilson95"]
        assert 0 <= low <= c["rate"] <= high <= 1
        assert [s["seed"] for s in c["per_seed"]] == list(range(config["seeds"]))
        assert 0 <= c["successes"] <= c["lifted"] <= c["n"] and 0 <= c["grasped"] <= c["n"]
    # Every cell ran the same initial states, episodes within the horizon.
    seeds_per_cell = {(c["condition"], c["seed"]): [e["seed"] for e in c["episodes"]] for c in results["cells"]}
    assert len(seeds_per_cell) == len(CONDITIONS) * config["seeds"]
    assert len({tuple(v) for v in seeds_per_cell.values()}) == 1
    assert all(1 <= e["steps"] <= config["scene"]["horizon"] for c in results["cells"] for e in c["episodes"])
    assert all(c["train"]["steps"] >= 1 and math.isfinite(c["train"]["final_loss"]) for c in results["cells"])
    cmp = results["comparisons"]["aimbot_vs_plain"]
    assert 0 <= cmp["p_two_proportion_z"] <= 1 and 0 <= cmp["p_paired_permutation"] <= 1
    assert 0 <= cmp["p_lifted_paired_permutation"] <= 1
    assert results["power"]["episodes_per_condition"] > 0
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The demos carry each condition's cues: aimbot and random frames differ from plain and from each other.
    demos = np.load(out / "work" / "demos.npz")
    plain, aimbot, random = (demos[f"images_{c}"] for c in CONDITIONS)
    assert plain.shape == aimbot.shape == random.shape and plain.shape[1:] == (2, 64, 64, 3)
    drawn = (aimbot != plain).any(axis=(2, 3, 4))  # (frames, views)
    assert drawn.mean() > 0.9, "cues missing on most demo frames"
    assert (random != aimbot).any(axis=(1, 2, 3, 4)).mean() > 0.5, "random cues sit where the true ones do"
    # A second invocation resumes: every cell and the demos are read back, none is rerun.
    capsys.readouterr()
    assert main(["--smoke", "--out", str(out)]) == 0
    log = capsys.readouterr().out
    assert log.count("done before") == len(CONDITIONS) * config["seeds"] and "training on" not in log
    assert json.loads((out / "results.json").read_text())["conditions"] == results["conditions"]
