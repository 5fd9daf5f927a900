"""``replay --export``: the exported directory runs in the ``sumo`` binary (exit 0) and
reproduces the libsumo replay it was recorded from, step for step."""

from __future__ import annotations

import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.replay_export import check_export_dir, export, file_stem, planned, record
from mergeproof.scenarios.scenario import load

CORPUS = Path(__file__).resolve().parent.parent / "scenarios" / "corpus"
COLLIDING = CORPUS / "lc-direct-gap-ok.json"  # paper: collision qp1 -> p at 8.3 s
SAFE = CORPUS / "lc-rear-yields-gap-follow-decel.json"  # reference: safe, p and q+1 planned
TOLERANCE_M = 1e-3  # SUMO places a recorded vehicle by coordinates

pytestmark = pytest.mark.sumo


def _sumo() -> str:
    import sumo  # the eclipse-sumo wheel: the real binary, not libsumo

    return str(Path(sumo.SUMO_HOME) / "bin" / "sumo")


def _run_exported(cfg: Path, tmp: Path) -> tuple[subprocess.CompletedProcess[str], Path, Path]:
    fcd, coll = tmp / "out.fcd.xml", tmp / "collisions.xml"
    proc = subprocess.run(
        [_sumo(), "-c", str(cfg), "--fcd-output", str(fcd), "--precision", "6",
         "--collision-output", str(coll)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    return proc, fcd, coll


@pytest.fixture(scope="module")
def replayer():
    with Replayer() as rp:
        yield rp


def test_exported_run_reproduces_the_replay(tmp_path: Path, replayer: Replayer) -> None:
    scn = load(str(COLLIDING))
    rec = record(scn, "paper", replayer)
    assert rec.result["verdict"] == "collision"
    stem = file_stem(scn.name)
    written = export(rec, str(tmp_path / "out"), stem)
    cfg = tmp_path / "out" / f"{stem}.sumocfg"
    assert cfg in written and (tmp_path / "out" / "README.txt") in written
    proc, fcd, coll = _run_exported(cfg, tmp_path)
    assert proc.returncode == 0, proc.stderr
    got: dict[tuple[int, str], tuple[str, float]] = {}
    for ts in ET.parse(fcd).getroot():
        k = round(float(ts.get("time", "nan")) / rec.dt)
        for v in ts:
            got[(k, v.get("id", ""))] = (v.get("lane", ""), float(v.get("pos", "nan")))
    checked = 0
    for k, (_, row) in enumerate(rec.steps):
        for vid, (lane, pos, _) in row.items():
            assert got[(k, vid)][0] == lane, (k, vid)
            assert abs(got[(k, vid)][1] - pos) < TOLERANCE_M, (k, vid, got[(k, vid)], pos)
            checked += 1
    assert checked == sum(len(row) for _, row in rec.steps) > 1000
    # SUMO itself registers the replay's contact, at the same step, between the same pair.
    first = rec.result["collisions"][0]
    hits = [(float(c.get("time", "nan")), c.get("collider"), c.get("victim"))
            for c in ET.parse(coll).getroot()]
    assert (first["time"], first["collider"], first["victim"]) in hits


def test_export_is_deterministic_and_leaves_the_replay_unchanged(tmp_path: Path, replayer: Replayer) -> None:
    scn = load(str(SAFE))
    plain = replayer.run(scn, "reference")
    a, b = record(scn, "reference", replayer), record(scn, "reference", replayer)
    assert a.result == plain  # the observer only watches
    stem = file_stem(scn.name)
    fa, fb = export(a, str(tmp_path / "a"), stem), export(b, str(tmp_path / "b"), stem)
    assert [p.name for p in fa] == [p.name for p in fb]
    for pa, pb in zip(fa, fb, strict=True):
        assert pa.read_bytes() == pb.read_bytes(), pa.name
    proc, _, _ = _run_exported(tmp_path / "a" / f"{stem}.sumocfg", tmp_path)
    assert proc.returncode == 0, proc.stderr


def test_plan_file_holds_the_plans_as_executed(replayer: Replayer) -> None:
    scn = load(str(SAFE))
    rec = record(scn, "reference", replayer)
    assert rec.result["verdict"] == "safe"
    plans = planned(rec)
    geo_steps = rec.logical()
    planned_ids = {vid for _, row in plans for vid in row}
    assert scn.target in planned_ids and len(planned_ids) >= 2
    worst = 0.0
    for k, (_, row) in enumerate(plans):
        for vid, (lane, x, _) in row.items():
            _, lane_done, x_done, _ = next(s for s in geo_steps[vid] if round(s[0] / rec.dt) == k)
            assert lane == lane_done, (k, vid)  # a safe verdict: no lane change failed
            worst = max(worst, abs(x - x_done))
    # The replay measured the same distance as its plan divergence.
    assert worst == pytest.approx(rec.result["plan_divergence_m"], abs=1e-4)


def test_export_refuses_a_file_as_directory_and_clashing_names(tmp_path: Path) -> None:
    scn = load(str(SAFE))
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    with pytest.raises(InputError, match="--export"):
        check_export_dir(str(blocker), [scn])
    other = load(str(COLLIDING))
    assert check_export_dir(str(tmp_path / "d"), [scn, other]) == {
        scn.source: file_stem(scn.name), other.source: file_stem(other.name)}
    twin = tmp_path / "twin.json"
    twin.write_text(Path(SAFE).read_text())
    with pytest.raises(InputError, match="names must differ"):
        check_export_dir(str(tmp_path / "d"), [scn, load(str(twin))])


def test_file_stem_keeps_names_inside_the_directory() -> None:
    assert file_stem("lc-direct.gap_ok-01") == "lc-direct.gap_ok-01"
    assert file_stem("../../etc/passwd") == "_.._etc_passwd"
    assert file_stem("a b/c<d>") == "a_b_c_d_"
    assert file_stem("...") == "scenario"
