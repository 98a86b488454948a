"""Record the resume fixture ``tests/data/scene_v<SCENE_VERSION>``: one small grasp.

The fixture is what ``test_a_grasp_resimulated_today_is_bit_identical_to_its_file``
re-simulates: it must be recorded under the lock's engine (scripts/setup.sh), so after
an engine or scene-version change run, from the repository root::

    MUJOCO_GL=egl .venv/bin/python tests/data/make_scene_fixture.py

and commit the new folder (older ones stay: they are read, never resumed).
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
from pathlib import Path

from grasplog.recorder.config import SCENE_VERSION, RecordConfig, SceneParams
from grasplog.recorder.session import record_session

#: small on disk: one settled bin, a 64 x 48 palm image
FIXTURE_SCENE = dataclasses.replace(SceneParams(), bin_pool=1, image_width=64, image_height=48)
FIXTURE_SEED = 5


def main() -> int:
    out = Path(__file__).resolve().parent / f"scene_v{SCENE_VERSION}"
    if out.exists():
        shutil.rmtree(out)
    record_session(
        RecordConfig(out=out, grasps=1, seed=FIXTURE_SEED, workers=1, scene=FIXTURE_SCENE)
    )
    shutil.rmtree(out / "grasps" / ".partial", ignore_errors=True)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
