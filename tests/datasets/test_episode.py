"""Episode container and atomic file replacement."""

import numpy as np
import pytest

from aimbot.datasets.episode import DatasetError, Episode, is_temporary, replaced_atomically


def test_length_and_matching_columns_pass():
    ep = Episode(3, {"a": np.zeros((5, 2)), "b": np.zeros((5, 4, 4))})
    assert ep.length == 5
    ep.check_lengths()
    assert Episode(0, {}).length == 0


def test_mismatched_column_is_named_with_episode():
    ep = Episode(7, {"a": np.zeros(5), "b": np.zeros(5), "obs/short": np.zeros(3)})
    with pytest.raises(DatasetError, match=r"episode 7, key 'obs/short': has 3 frames but the other columns have 5"):
        ep.check_lengths("src.hdf5")


def test_replaced_atomically_moves_on_success(tmp_path):
    target = tmp_path / "sub" / "episode_000001.parquet"
    with replaced_atomically(target) as tmp:
        assert tmp.suffix == ".parquet" and tmp.parent == target.parent and is_temporary(tmp)
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert [p.name for p in target.parent.iterdir()] == [target.name]


def test_replaced_atomically_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "x.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), replaced_atomically(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]
