"""The LIBERO-HDF5 sink for OpenVLA-OFT, read back the way the public LIBERO RLDS builders read it.

``parse_like_rlds_builder`` re-implements what ``moojink/rlds_dataset_builder``'s LIBERO builders do with a
file (no code copied): the instruction from the file name (``<words>_demo.hdf5``, words after a ``SCENE``
word), ``demo_0, demo_1, ...`` until ``len(data)`` demos were found, the six keys below, images rotated
by 180 degrees and declared 256x256x3 uint8, state = ee_states (6) + gripper_states (2) as float32,
reward 1.0 on the last step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")

from aimbot.datasets.episode import DatasetError, Episode  # noqa: E402
from aimbot.datasets.hdf5 import LiberoHdf5Writer, libero_file_name  # noqa: E402

from .test_hdf5 import make_episode  # noqa: E402

SIZE = 256
BUILDER_SHAPES = {"image": (SIZE, SIZE, 3), "wrist_image": (SIZE, SIZE, 3), "state": (8,), "joint_state": (7,)}


def parse_like_rlds_builder(path: Path) -> list[dict]:
    """Episodes of one file as the LIBERO RLDS builders produce them (see the module docstring)."""
    stem = path.name[: -len("_demo.hdf5")]
    words: list[str] = []
    for word in stem.split("_"):
        if "SCENE" in word:
            words = []
            continue
        words.append(word)
    instruction = " ".join(words)
    episodes = []
    with h5py.File(path, "r") as f:
        wanted, index = len(f["data"]), 0
        while len(episodes) < wanted:
            name = f"demo_{index}"
            index += 1
            if name not in f["data"]:
                continue
            demo = f["data"][name]
            actions = demo["actions"][()]
            state = np.concatenate([demo["obs/ee_states"][()], demo["obs/gripper_states"][()]], axis=-1)
            n = actions.shape[0]
            steps = {
                "image": demo["obs/agentview_rgb"][()][:, ::-1, ::-1],
                "wrist_image": demo["obs/eye_in_hand_rgb"][()][:, ::-1, ::-1],
                "state": state.astype(np.float32),
                "joint_state": demo["obs/joint_states"][()].astype(np.float32),
                "action": actions.astype(np.float32),
                "reward": (np.arange(n) == n - 1).astype(np.float32),
            }
            for key, shape in BUILDER_SHAPES.items():  # tfds checks every step against its declared feature
                assert steps[key].shape[1:] == shape, (key, steps[key].shape)
            assert steps["image"].dtype == np.uint8 and steps["action"].shape[1:] == (7,)
            episodes.append({"index": index - 1, "instruction": instruction, **steps})
    return episodes


def robomimic_episode(index: int, n: int, task: str | None, size: int = SIZE) -> Episode:
    return make_episode(index, n, size=(size, size), task=task)


def test_rlds_builder_reads_one_file_per_task_with_its_instruction(tmp_path: Path) -> None:
    folder = tmp_path / "libero_aimbot"
    writer = LiberoHdf5Writer(folder, data_attrs={"problem_info": {"language_instruction": "x"}})
    tasks = {0: "put the bowl on the plate", 1: "KITCHEN_SCENE3 turn on the stove", 2: "put the bowl on the plate"}
    episodes = {i: robomimic_episode(i, 3 + i, task) for i, task in tasks.items()}
    for episode in episodes.values():
        writer.write_episode(episode)
    writer.finalize({"aimbot": {"style": "default"}})
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5", "put_the_bowl_on_the_plate_demo.hdf5"]
    parsed = {name: parse_like_rlds_builder(folder / name) for name in names}
    assert [e["instruction"] for e in parsed[names[0]]] == ["turn on the stove"]
    bowl = parsed[names[1]]
    assert [e["index"] for e in bowl] == [0, 2] and {e["instruction"] for e in bowl} == {"put the bowl on the plate"}
    for episode in bowl + parsed[names[0]]:
        source = episodes[episode["index"]].columns
        np.testing.assert_array_equal(episode["image"], source["obs/agentview_image"][:, ::-1, ::-1])
        np.testing.assert_array_equal(episode["action"], source["actions"].astype(np.float32))
        np.testing.assert_allclose(episode["state"][:, :3], source["obs/robot0_eef_pos"], rtol=1e-6)
        np.testing.assert_allclose(episode["state"][:, 6:], source["obs/robot0_gripper_qpos"], rtol=1e-6)
    with h5py.File(folder / names[1]) as f:
        assert f["data"].attrs["num_demos"] == 2 and f["data"].attrs["total"] == 3 + 5
        demo = f["data/demo_2"]
        # LIBERO's released dtypes: uint8 rewards / dones, 1 at the last step; robot_states (T, 9).
        assert demo["rewards"].dtype == np.uint8 and demo["dones"].dtype == np.uint8
        assert list(demo["rewards"][()]) == [0, 0, 0, 0, 1] and list(demo["dones"][()]) == [0, 0, 0, 0, 1]
        source = episodes[2].columns
        expected = np.concatenate([source["obs/robot0_gripper_qpos"], source["obs/robot0_eef_pos"],
                                   source["obs/robot0_eef_quat"]], axis=1)  # fmt: skip
        np.testing.assert_array_equal(demo["robot_states"][()], expected)
    assert writer.finished_episodes() == {0, 1, 2}


def test_size_task_and_folder_are_checked(tmp_path: Path) -> None:
    writer = LiberoHdf5Writer(tmp_path / "out")
    with pytest.raises(DatasetError, match=r"obs/agentview_rgb.*is 64x64.*256x256.*--size 256"):
        writer.write_episode(robomimic_episode(0, 2, "lift", size=64))
    with pytest.raises(DatasetError, match="has no task"):
        writer.write_episode(robomimic_episode(0, 2, None))
    with pytest.raises(DatasetError, match="a folder of <task>_demo.hdf5"):
        LiberoHdf5Writer(tmp_path / "out.hdf5")
    LiberoHdf5Writer(tmp_path / "any", image_size=None).write_episode(robomimic_episode(0, 2, "lift", size=64))
    assert libero_file_name("pick up  the/cup") == "pick_up_the-cup_demo.hdf5"


def test_files_are_named_after_the_benchmark_task_where_the_source_records_it(tmp_path: Path) -> None:
    """OpenVLA's regeneration names a file ``f"{task.name}_demo.hdf5"`` (the BDDL file's stem) and its RLDS
    builders read the instruction from that name; problem_info's wording (parsed from the BDDL) may differ."""
    folder = tmp_path / "libero_10"
    attrs = {"bddl_file_name": "chiliocosm/bddl_files/libero_10/KITCHEN_SCENE3_turn_on_the_stove.bddl",
             "problem_info": {"language_instruction": "Turn on the stove."}, "num_demos": 50}  # fmt: skip
    writer = LiberoHdf5Writer(folder, data_attrs=attrs)
    writer.write_episode(robomimic_episode(0, 3, "Turn on the stove."))
    writer.write_episode(robomimic_episode(1, 4, "put the bowl on the plate"))  # another task: its own words
    writer.finalize({})
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["KITCHEN_SCENE3_turn_on_the_stove_demo.hdf5", "put_the_bowl_on_the_plate_demo.hdf5"]
    assert [e["instruction"] for e in parse_like_rlds_builder(folder / names[0])] == ["turn on the stove"]
    for name in names:
        with h5py.File(folder / name) as f:
            assert f["data"].attrs["num_demos"] == 1  # the count in this file, not the source's 50
