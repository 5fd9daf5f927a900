"""The regression corpus replayed in SUMO with every controller (one Replayer for all)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mergeproof.scenarios.replay import Replayer, replay_files, replay_scenario
from mergeproof.scenarios.scenario import load

pytestmark = pytest.mark.sumo

CORPUS = Path(__file__).resolve().parents[1] / "scenarios" / "corpus"
FILES = sorted(CORPUS.glob("*.json"))
CORNERS = sorted((CORPUS / "corners").glob("*.json"))
CONTROLLERS = ("reference", "paper", "none")


@pytest.fixture(scope="module")
def results() -> dict[tuple[str, str], dict[str, Any]]:
    out = {}
    with Replayer() as rp:
        for path in FILES:
            scn = load(path)
            for c in CONTROLLERS:
                out[path.stem, c] = replay_scenario(scn, c, rp)
        assert rp.starts <= 1  # one SUMO process for the whole corpus (one already running is reused)
    return out


def test_corpus_is_not_empty() -> None:
    assert len(FILES) >= 14


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_expected_verdict(results, path: Path, controller: str) -> None:
    scn = load(path)
    assert set(scn.expect) == set(CONTROLLERS)
    res = results[path.stem, controller]
    assert res["scenario"] == scn.name and res["controller"] == controller
    assert res["verdict"] == scn.expect[controller], res


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_reference_is_safe(results, path: Path) -> None:
    res = results[path.stem, "reference"]
    assert res["verdict"] == "safe" and res["merged"]
    assert res["collisions"] == [] and res["gap_violations"] == []
    assert res["plan_divergence_m"] <= 0.05
    # None: no two vehicles ever shared a SUMO lane (gap-accept.json: R merges onto the
    # lane after the merge area, p stays behind it on the one before)
    assert res["min_gap"]["value"] is None or res["min_gap"]["value"] >= 1.24
    # the replay takes the path the corpus file is about (fallback: then a real plan)
    scn = load(path)
    first = scn.description.split("reference path: ")[1].split(";")[0]
    if first == '["fallback"]':
        assert res["path"][0] == "fallback" and len(res["path"]) > 1
    else:
        assert first == "[" + ", ".join(f'"{c}"' for c in res["path"]) + "]"


def test_cli_replay_corpus_exits_0(capsys) -> None:
    from mergeproof.verify.cli import main

    assert main(["replay", str(CORPUS), "--controller", "reference"]) == 0
    out = capsys.readouterr().out
    assert out.count("  safe  ") == len(FILES) + len(CORNERS)  # the CLI walks sub-folders too


@pytest.mark.parametrize("controller", ["reference", "paper"])
def test_paper_counterexamples_in_the_corpus(controller: str) -> None:
    """paper's counterexamples stay unsafe with paper and safe with reference."""
    assert len(CORNERS) >= 5
    out = replay_files([str(p) for p in CORNERS], controller)
    for r in out:
        assert r["verdict"] == r["expect"], (r["source"], r["verdict"])
        assert (r["verdict"] == "safe") is (controller == "reference")
