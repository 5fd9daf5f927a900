"""``mergeproof prove`` narrowed: ``--case`` explores only the shapes whose paths may pass
through the case and discharges only those paths, ``--obligation`` only that obligation,
``--shapes`` a range (a partial run that says so and falls short)."""

from __future__ import annotations

import json

import pytest
from mergeproof.verify.cli import main
from mergeproof.verify.core.domain import shapes
from mergeproof.verify.prove import prove

R_CAV, CAT_CAT = 0, 6  # R a CAV (cav.ramp_adjust); R and p both CATs (catcat.ramp_adjust)


def test_case_explores_only_shapes_that_reach_it_and_reports_only_its_paths() -> None:
    report, results = prove("reference", case="catcat.ramp_adjust", obligation="lane.end", workers=1,
                            shape_list=[shapes()[R_CAV], shapes()[CAT_CAT]])
    assert [r.shape for r in results] == [shapes()[CAT_CAT]]  # the R-CAV shape is never explored
    assert results[0].findings and all("catcat.ramp_adjust" in f.path for f in results[0].findings)
    assert {f.obligation for f in results[0].findings} == {"lane.end"}
    assert report["obligations"] and all(e["id"] == "lane.end" and "catcat.ramp_adjust" in e["path"]
                                         for e in report["obligations"])
    assert "lemmas" not in report  # about every path at once, not about one case


def test_without_case_every_path_is_discharged() -> None:
    _, results = prove("reference", obligation="lane.end", workers=1, shape_list=[shapes()[CAT_CAT]])
    assert {f.path for f in results[0].findings} >= {("fallback",), ("catcat.ramp_adjust",)}


def test_prove_shapes_is_a_partial_run_that_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["prove", "--shapes", f"{CAT_CAT}-{CAT_CAT}", "--obligation", "lane.end"]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"PARTIAL RUN: only shapes {CAT_CAT}-{CAT_CAT} of {len(shapes())}: ")
    assert "counterexample 0  unknown 0" in out  # all proved, and still short: it proved less
    assert main(["prove", "--shapes", f"{CAT_CAT}", "--obligation", "lane.end", "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["domain"]["PARTIAL RUN"].startswith(f"only shapes {CAT_CAT}-{CAT_CAT} ")
    assert doc["summary"]["proved"] == len(doc["obligations"]) > 0
