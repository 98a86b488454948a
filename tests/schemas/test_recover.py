"""grasplog recover: a valid MCAP file with every record still readable, originals kept."""

from __future__ import annotations

import io
import random
import shutil

import pytest
from grasplog.schemas.ground.errors import RecordingError
from grasplog.schemas.recording.reader import read_grasp, read_usable
from grasplog.schemas.recording.recover import recover_file, salvage_bytes
from helpers import damage, rerun_mcap_check, run_cli
from mcap.reader import make_reader


def _messages(data: bytes) -> list[tuple[str, int, int, bytes]]:
    reader = make_reader(io.BytesIO(data))
    return [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in reader.iter_messages()]


@pytest.fixture(scope="module")
def grasp_bytes(tiny_session) -> bytes:
    return (tiny_session / "grasps" / "grasp_000003.mcap").read_bytes()


@pytest.mark.parametrize("fraction", [0.02, 0.3, 0.55, 0.8, 0.97, 0.995])
def test_truncated_file_keeps_every_complete_message_before_the_cut(
    grasp_bytes, tmp_path, fraction
):
    src = tmp_path / "grasp_000003.mcap"
    cut = int(len(grasp_bytes) * fraction)
    src.write_bytes(grasp_bytes[:cut])
    out = tmp_path / "out" / "grasp_000003.mcap"
    out.parent.mkdir()
    salvage = recover_file(src, out)
    assert src.read_bytes() == grasp_bytes[:cut]  # the original is untouched
    assert rerun_mcap_check(out).returncode == 0
    original = _messages(grasp_bytes)
    kept = _messages(out.read_bytes())
    assert kept == original[: len(kept)]  # a prefix, byte for byte
    # every message whose bytes lie wholly in what the truncated chunk still decompresses
    # is there; past the middle of the file that is most of them
    if fraction > 0.5:
        assert len(kept) > 0.3 * len(original)
    rec = read_grasp(out)  # our reader takes it; complete only when the outcome survived
    assert rec.metadata["grasp_id"] == "3"
    if salvage.intact:
        assert kept == original and rec.complete


@pytest.mark.parametrize("kind", ["flip", "zero", "garble"])
def test_corrupt_chunk_is_recovered_but_left_out_as_unverified(grasp_bytes, tmp_path, kind):
    rng = random.Random(kind)
    src = tmp_path / "grasp_000003.mcap"
    while True:  # damage inside the chunk (not the summary, which needs no recovery)
        bad = damage(grasp_bytes, kind, rng)
        if bad[2000:100_000] != grasp_bytes[2000:100_000] and bad[:1100] == grasp_bytes[:1100]:
            break
    src.write_bytes(bad)
    out = tmp_path / "recovered.mcap"
    salvage = recover_file(src, out)
    assert rerun_mcap_check(out).returncode == 0
    assert salvage.unverified and salvage.dropped
    rec, why = read_usable(out)
    assert rec is None and "no checksum confirms" in why
    assert read_grasp(out).metadata["grasp_id"] == "3"  # still readable, just not used


@pytest.mark.parametrize("kind", ["empty", "foreign"])
def test_nothing_to_recover_is_a_clear_error(grasp_bytes, tmp_path, kind):
    src = tmp_path / "grasp_000003.mcap"
    src.write_bytes(damage(grasp_bytes, kind, random.Random(1)))
    with pytest.raises(RecordingError, match="nothing to recover"):
        salvage_bytes(src.read_bytes())
    out = run_cli("recover", str(src), "--out", str(tmp_path / "x.mcap"))
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert out.stderr.startswith("grasplog: error:") and out.stderr.count("\n") == 1


def test_cli_recovers_a_session_into_a_copy_and_in_place_with_a_backup(tiny_session, tmp_path):
    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    victim = copy / "grasps" / "grasp_000002.mcap"
    original = victim.read_bytes()
    victim.write_bytes(original[: len(original) * 3 // 4])
    out = run_cli("recover", str(copy), "--out", str(tmp_path / "r"))
    assert out.returncode == 0, out.stderr
    assert "grasp_000002.mcap:" in out.stdout and "1 damaged grasp file(s) recovered" in out.stdout
    recovered = tmp_path / "r" / "grasps" / "grasp_000002.mcap"
    assert rerun_mcap_check(recovered).returncode == 0
    assert len(list((tmp_path / "r" / "grasps").glob("grasp_*.mcap"))) == 6
    assert victim.read_bytes() == original[: len(original) * 3 // 4]  # untouched
    again = run_cli("recover", str(copy), "--out", str(tmp_path / "r"))
    assert again.returncode == 1 and "never overwrites" in again.stderr
    assert run_cli("recover", str(victim)).returncode == 1  # neither --out nor --in-place
    inplace = run_cli("recover", str(victim), "--in-place")
    assert inplace.returncode == 0, inplace.stderr
    backup = copy / "grasps" / ".damaged" / "grasp_000002.mcap"
    assert backup.read_bytes() == original[: len(original) * 3 // 4]
    assert recovered.read_bytes() != b"" and rerun_mcap_check(victim).returncode == 0
    info = run_cli("info", str(copy))  # the backup is not counted as a grasp
    assert "grasp_000002.mcap: no outcome message" in info.stdout
    assert "6 grasps" not in info.stdout and "5 complete of 6 planned" in info.stdout


def test_a_file_cut_inside_its_summary_is_counted_named_and_rewritten(tiny_session, tmp_path):
    """Data intact, summary and footer gone: grasplog still reads the grasp, but other MCAP
    tools refuse the file; info counts it and names it apart, recover rewrites it whole."""
    import json
    import struct

    from grasplog.analytics.info import info_dict, session_info
    from grasplog.schemas.recording.summary import summary_intact

    copy = tmp_path / "s"
    shutil.copytree(tiny_session, copy)
    path = copy / "grasps" / "grasp_000001.mcap"
    data = path.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]  # Footer record
    path.write_bytes(data[:summary_start])
    assert not summary_intact(path) and rerun_mcap_check(path).returncode != 0
    before = read_grasp(copy / "grasps" / "grasp_000001.mcap", images=False)

    info = session_info(copy)
    assert info.unindexed == ["grasp_000001.mcap"] and not info.damaged
    assert info.complete == session_info(tiny_session).complete  # still counted
    assert json.loads(json.dumps(info_dict(info)))["unindexed"] == ["grasp_000001.mcap"]
    shown = run_cli("info", str(copy))
    assert shown.returncode == 0
    assert "no summary" in shown.stdout and "grasp_000001.mcap" in shown.stdout

    res = run_cli("recover", str(copy), "--in-place")
    assert res.returncode == 0, res.stderr
    assert summary_intact(path) and rerun_mcap_check(path).returncode == 0
    after = read_grasp(path, images=False)
    assert (after.signature == before.signature).all() and after.n_markers == before.n_markers
    assert session_info(copy).unindexed == []
