"""The Foxglove layout in ``schemas/`` names only topics, fields and frames that exist."""

from __future__ import annotations

import json
import re
from pathlib import Path

from grasplog.schemas import topics
from mcap.reader import make_reader

LAYOUT = Path(__file__).resolve().parents[2] / "schemas" / "foxglove_layout.json"


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_layout_panels_read_recorded_topics(tiny_session):
    layout = json.loads(LAYOUT.read_text())
    config = layout["configById"]
    assert sorted(_panels(layout["layout"])) == sorted(config)
    kinds = {key.split("!")[0] for key in config}
    assert kinds == {"Plot", "Image", "3D", "RawMessages"}
    named = set()
    for panel in config.values():
        text = json.dumps(panel)
        named |= set(re.findall(r'"(/[a-z_/]+)', text))
        named |= {p["value"].split(".")[0] for p in panel.get("paths", [])}
    assert named and named <= set(topics.BY_NAME), named - set(topics.BY_NAME)
    # the plot's message paths resolve on a recorded message: five joints with a position
    paths = [p["value"] for p in config["Plot!encoders"]["paths"]]
    assert paths == [f"/hand/encoders.joints[{i}].position" for i in range(5)]
    path = sorted((tiny_session / "grasps").glob("*.mcap"))[0]
    with open(path, "rb") as f:
        _, _, raw = next(make_reader(f).iter_messages(topics=[topics.ENCODERS.name]))
    msg = topics.ENCODERS.message_type.FromString(raw.data)
    assert len(msg.joints) == 5 and all(isinstance(j.position, float) for j in msg.joints)
    frames = {k.removeprefix("frame:") for k in config["3D!world"]["transforms"]}
    assert frames == {
        topics.WORLD_FRAME,
        topics.WRIST_FRAME,
        topics.PALM_FRAME,
        topics.CAMERA_FRAME,
    }
