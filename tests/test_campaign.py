"""Campaigns (``scenarios.campaign``, ``verify.campaign``): the same bytes for any number of
workers, in-process, in worker processes and on a Dask cluster; worker errors as one line."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mergeproof.scenarios.campaign import Campaign, campaign, split
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.reproduce import truck_share
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.cli import main
from mergeproof.verify.core.domain import Domain, shapes

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "scenarios" / "corpus"
FILES = [str(p) for p in sorted(CORPUS.glob("*.json"))[:6]]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def test_split_keeps_order_and_every_item() -> None:
    items = list(range(11))
    for parts in (1, 2, 3, 4, 11, 20):
        chunks = split(items, parts)
        assert [x for c in chunks for x in c] == items
        assert len(chunks) == min(parts, len(items))
        assert max(map(len, chunks)) - min(map(len, chunks)) <= 1
    assert split([], 3) == []


def test_a_pool_maps_in_input_order() -> None:
    items = [str(k) for k in range(30)]
    assert list(Campaign().map(int, items)) == list(range(30))
    with campaign(2) as pool:
        assert pool.slots == 2 and pool.executor is not None
        assert list(pool.map(int, items)) == list(range(30))


def test_an_input_error_in_a_worker_reaches_the_caller_as_itself() -> None:
    with campaign(2) as pool, pytest.raises(InputError) as err:
        list(pool.map(truck_share, ["0.1", "not a number"]))
    assert err.value.file == "--truck-share" and "\n" not in str(err.value)


def test_a_dead_worker_is_one_input_error_naming_the_unit() -> None:
    with campaign(2) as pool, pytest.raises(InputError) as err:
        list(pool.map(os._exit, [3], lambda x: f"unit {x}"))
    assert err.value.file == "unit 3" and "died" in str(err.value)


def _replay_json(capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str]:
    rc = main(["replay", *FILES, "--json", *extra])
    return rc, capsys.readouterr().out


@pytest.mark.sumo
def test_replay_bytes_do_not_depend_on_the_workers(capsys: pytest.CaptureFixture[str]) -> None:
    rc1, one = _replay_json(capsys, "--workers", "1")
    rc2, two = _replay_json(capsys, "--workers", "2")
    assert rc1 == rc2 and one == two
    assert one.count('"format": "mergeproof.replay/1"') == len(FILES)


@pytest.mark.sumo
def test_a_bad_file_with_workers_is_one_line_exit_2(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "mergeproof.scenario/1", "name": "x"}', encoding="utf-8")
    assert main(["replay", *FILES, str(bad), "--workers", "2", "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and len(cap.err.strip().splitlines()) == 1 and "bad.json" in cap.err


@pytest.mark.sumo
def test_an_interrupt_ends_a_run_with_workers_at_once(tmp_path: Path) -> None:
    # Minutes of work: 30 copies under distinct paths (the same path twice is one replay,
    # and 26 replays can end before the signal lands).
    files = []
    for k in range(30):
        (tmp_path / str(k)).mkdir()
        for p in sorted(CORPUS.rglob("*.json")):
            dst = tmp_path / str(k) / f"{p.parent.name}-{p.name}"
            dst.write_bytes(p.read_bytes())
            files.append(str(dst))
    proc = subprocess.Popen([sys.executable, "-m", "mergeproof", "replay", *files, "--workers", "2"],
                            cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    first = proc.stderr.readline()  # the first progress line: the workers are replaying
    assert first.startswith("replay "), first
    proc.send_signal(signal.SIGINT)
    t0 = time.perf_counter()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err, err
    assert time.perf_counter() - t0 < 30


def test_corners_are_the_same_for_any_workers() -> None:
    from mergeproof.verify.corners import corners

    def key(found: list[dict]) -> list[tuple]:
        return [(f["obligation"], f["path"], f["traffic"], sorted(f["values"].items())) for f in found]

    one = corners("paper", 1, 0, Domain(), shape_list=shapes()[0:2], workers=1)
    with campaign(2) as pool:
        two = corners("paper", 1, 0, Domain(), shape_list=shapes()[0:2], pool=pool)
    assert one and key(one) == key(two)


def test_fuzz_is_the_same_for_any_workers() -> None:
    from mergeproof.verify.fuzz import PARTS, search

    one = search("paper", PARTS, 0, Domain(), DEFAULT, None, rounds=1)
    with campaign(2) as pool:
        two = search("paper", PARTS, 0, Domain(), DEFAULT, pool, rounds=1)
    assert one and [(f["obligation"], f["path"], f["values"], f["scenario"]) for f in one] == [
        (f["obligation"], f["path"], f["values"], f["scenario"]) for f in two]


@pytest.mark.slow
@pytest.mark.sumo
def test_a_dask_cluster_gives_the_same_bytes(capsys: pytest.CaptureFixture[str]) -> None:
    from distributed import LocalCluster

    rc1, one = _replay_json(capsys)
    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        rc2, two = _replay_json(capsys, "--scheduler", cluster.scheduler_address)
        from mergeproof.scenarios.campaign import dask_campaign
        from mergeproof.verify.corners import corners

        with dask_campaign(cluster.scheduler_address) as pool:
            assert pool.slots == 2
            on_dask = corners("paper", 1, 0, Domain(), shape_list=shapes()[0:2], pool=pool)
    assert rc1 == rc2 and one == two
    here = corners("paper", 1, 0, Domain(), shape_list=shapes()[0:2], workers=1)
    assert [f["values"] for f in here] == [f["values"] for f in on_dask]


@pytest.mark.slow
def test_no_scheduler_at_the_address_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", FILES[0], "--scheduler", "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--scheduler" in err


@pytest.mark.sumo
def test_reproduce_runs_are_the_same_for_any_workers() -> None:
    from mergeproof.scenarios.experiment import RunSpec
    from mergeproof.scenarios.reproduce import execute

    todo = [RunSpec(1000, 300, strategy, seed, 10.0, 40.0) for strategy in ("none", "preemptive")
            for seed in (0, 1)]

    def measured(results: list[dict]) -> str:
        # the *_s keys measure the machine, not the run; NaN (no ramp vehicle done) as text
        return json.dumps([{k: v for k, v in r.items() if not k.endswith("_s")} for r in results],
                          sort_keys=True)

    one = execute(todo, 1, progress=False)
    two = execute(todo, 2, progress=False)
    assert [r["spec"]["seed"] for r in one] == [0, 1, 0, 1]
    assert measured(one) == measured(two)
