"""Load an aimbot output with today's LeRobot and run its own editing tools on it; report what they did.

Runs inside the isolated LeRobot 0.7 venv (``make .venv-lerobot-v07``); it imports nothing from aimbot. Usage::

    python lerobot_edit.py ROOT WORK [ROOT WORK ...]

One process edits several datasets (importing LeRobot takes most of the time). For each it writes ``WORK/dump``
(``lerobot_dump.py``'s frames and metadata of ROOT) and ``WORK/edits.json``: every warning LeRobot logged while
loading and editing that dataset, the feature names ``load_stats`` finds, ``delete_episodes`` (episode 0 into
``WORK/deleted``, then loaded, then ``recompute_stats`` on it) and ``modify_tasks`` (on a copy in ``WORK/retasked``).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local dataset: any hub access is a failure
sys.path.insert(0, str(Path(__file__).resolve().parent))

from lerobot_dump import _jsonable, dump  # noqa: E402

NEW_TASK = "put the cube in the bowl"


class Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def main() -> int:
    paths = [Path(arg) for arg in sys.argv[1:]]
    if not paths or len(paths) % 2:
        print("usage: lerobot_edit.py ROOT WORK [ROOT WORK ...]", file=sys.stderr)
        return 2
    import warnings as python_warnings

    python_warnings.simplefilter("ignore", DeprecationWarning)
    for root, work in zip(paths[::2], paths[1::2], strict=True):
        edit(root, work)
    return 0


def edit(root: Path, work: Path) -> None:
    """Load ``root``, run LeRobot's editing tools on it, write ``work/edits.json`` (module docstring)."""
    warnings = Collect()
    logging.getLogger().addHandler(warnings)
    from lerobot.datasets.dataset_tools import delete_episodes, modify_tasks, recompute_stats
    from lerobot.datasets.io_utils import load_stats
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dump(root, work / "dump", None)
    report: dict = {"stats_keys": sorted(load_stats(root) or {})}
    dataset = LeRobotDataset("aimbot/out", root=root)
    deleted = delete_episodes(dataset, [0], output_dir=work / "deleted", repo_id="aimbot/deleted")
    report["deleted"] = {"episodes": deleted.meta.total_episodes, "frames": deleted.meta.total_frames,
                         "info": _jsonable(deleted.meta.info)}  # fmt: skip
    recomputed = recompute_stats(deleted)
    report["recomputed_stats_keys"] = sorted(recomputed.meta.stats or {})
    shutil.copytree(root, work / "retasked")
    modify_tasks(LeRobotDataset("aimbot/retasked", root=work / "retasked"), new_task=NEW_TASK)
    logging.getLogger().removeHandler(warnings)
    report["warnings"] = warnings.messages
    (work / "edits.json").write_text(json.dumps(report))


if __name__ == "__main__":
    sys.exit(main())
