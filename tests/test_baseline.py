"""``check --baseline``: the comparison on small hand-made reports, the loader's refusals,
and the CLI refusing a baseline that is not a report before doing any work."""

from __future__ import annotations

import copy
import json
import os
from pathlib import Path

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.verify.baseline import (
    GONE,
    IMPROVEMENT,
    OTHER,
    REGRESSION,
    VERIFICATION_FORMAT,
    compare,
    load,
    report,
)
from mergeproof.verify.cli import main


def _ob(id_: str, path: list[str], status: str, traffic: str | None = "constant", **kw: str) -> dict:
    e = {"id": id_, "path": path, "status": status, "seconds": 0.1, "counterexample": None, **kw}
    if traffic is not None:
        e["traffic"] = traffic
    return e


def _doc() -> dict:
    return {
        "format": VERIFICATION_FORMAT,
        "proof": {
            "format": "mergeproof.proof/1",
            "obligations": [
                _ob("gap.merge", ["lc.direct", "gap.ok"], "proved"),
                _ob("gap.merge", ["lc.direct", "gap.ok"], "proved", "braking"),
                _ob("speed", ["fallback"], "unknown"),
                _ob("coverage", [], "proved", None),
                _ob("shield", [], "proved", "braking", detail="step.monitor.gap: CAV behind CAV"),
                _ob("shield", [], "proved", "braking", detail="step.brake.gap: CAV behind CAV"),
            ],
            "lemmas": [{"id": "pair.piece", "detail": "one window", "status": "proved", "seconds": 0.0}],
        },
        "verdict": {"ok": False, "shortfalls": ["reference proof: 0 counterexample, 1 unknown"]},
        "replays": {"corpus": {
            "reference": [{"scenario": "adjust-p", "verdict": "safe"},
                          {"scenario": "fallback", "verdict": "safe"}],
            "paper": [{"scenario": "adjust-p", "verdict": "collision"}],
        }},
    }


def _set(doc: dict, id_: str, status: str, traffic: str | None = "constant",
         detail: str | None = None) -> None:
    for e in doc["proof"]["obligations"]:
        if e["id"] == id_ and e.get("traffic") == traffic and (detail is None or e.get("detail") == detail):
            e["status"] = status
            return
    raise AssertionError(f"no {id_} ({traffic})")


def test_the_same_report_has_no_changes() -> None:
    assert compare(_doc(), _doc()) == []
    assert report([], "old.json") == ["baseline old.json: 0 changes: 0 regressions, 0 improvements, 0 other; "
                                      "the gate holds"]


def test_a_proved_obligation_that_is_no_longer_proved_fails_matched_by_traffic() -> None:
    new = _doc()
    _set(new, "gap.merge", "unknown", "braking")
    (c,) = compare(_doc(), new)
    assert (c.kind, c.what, c.old, c.new, c.fails) == (REGRESSION, "obligation", "proved", "unknown", True)
    assert c.line() == "REGRESSION obligation gap.merge on lc.direct > gap.ok (braking): proved -> unknown"


def test_an_improvement_is_printed_but_does_not_fail() -> None:
    new = _doc()
    _set(new, "speed", "proved")
    (c,) = compare(_doc(), new)
    assert (c.kind, c.fails) == (IMPROVEMENT, False)
    lines = report([c], "old.json")
    assert lines == ["IMPROVED obligation speed on fallback (constant): unknown -> proved",
                     "baseline old.json: 1 changes: 0 regressions, 1 improvements, 0 other; the gate holds"]


def test_unknown_to_counterexample_is_a_change_not_a_regression() -> None:
    new = _doc()
    _set(new, "speed", "counterexample")
    (c,) = compare(_doc(), new)
    assert (c.kind, c.fails) == (OTHER, False)


def test_shield_parts_are_told_apart_by_their_detail() -> None:
    new = _doc()
    _set(new, "shield", "counterexample", "braking", detail="step.brake.gap: CAV behind CAV")
    (c,) = compare(_doc(), new)
    assert c.fails and "step.brake.gap" in c.subject and "step.monitor" not in c.subject


def test_a_proved_obligation_that_is_gone_fails_and_a_new_one_does_not() -> None:
    new = _doc()
    new["proof"]["obligations"] = [e for e in new["proof"]["obligations"] if e["id"] != "coverage"]
    new["proof"]["obligations"].append(_ob("lane.end", ["fallback"], "unknown"))
    changes = compare(_doc(), new)
    assert [(c.subject, c.old, c.new, c.fails) for c in changes] == [
        ("coverage on -", "proved", GONE, True),
        ("lane.end on fallback (constant)", GONE, "unknown", False),
    ]


def test_a_lemma_no_longer_proved_fails() -> None:
    new = _doc()
    new["proof"]["lemmas"][0]["status"] = "unknown"
    (c,) = compare(_doc(), new)
    assert (c.what, c.fails) == ("lemma", True)


def test_any_corpus_verdict_change_fails_even_towards_safe() -> None:
    new = _doc()
    new["replays"]["corpus"]["paper"][0]["verdict"] = "safe"
    (c,) = compare(_doc(), new)
    assert c.line() == "REGRESSION corpus adjust-p with paper: collision -> safe" and c.fails


def test_corpus_replays_match_by_name_and_controller_not_position() -> None:
    new = _doc()
    new["replays"]["corpus"]["reference"].reverse()
    new["replays"]["corpus"]["none"] = [{"scenario": "adjust-p", "verdict": "safe"}]
    (c,) = compare(_doc(), new)  # the reversal is no change; the new controller's replay is new
    assert (c.subject, c.old, c.fails) == ("adjust-p with none", GONE, False)
    gone = _doc()
    del gone["replays"]["corpus"]["reference"][1]
    (c,) = compare(_doc(), gone)
    assert (c.subject, c.new, c.fails) == ("fallback with reference", GONE, True)


def test_changes_come_in_a_stable_order() -> None:
    new = _doc()
    _set(new, "speed", "proved")
    _set(new, "gap.merge", "unknown")
    new["replays"]["corpus"]["reference"][0]["verdict"] = "collision"
    kinds = [(c.what, c.subject) for c in compare(_doc(), new)]
    assert kinds == sorted(kinds, key=lambda k: ("obligation", "lemma", "corpus").index(k[0]))
    assert compare(_doc(), new) == compare(copy.deepcopy(_doc()), copy.deepcopy(new))


def _write(tmp_path: Path, content: bytes | str) -> str:
    p = tmp_path / "old.json"
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(p)


def test_load_reads_a_good_report(tmp_path: Path) -> None:
    assert load(_write(tmp_path, json.dumps(_doc()))) == _doc()


@pytest.mark.parametrize(
    ("content", "field", "rule"),
    [
        (b"\xff\xfe{}", "<file>", "UTF-8"),
        ("{not json", "<json>", "must be JSON"),
        ("[1, 2]", "<json>", "must be an object"),
        ('{"format": "mergeproof.proof/1"}', "format", VERIFICATION_FORMAT),
        ('{"format": "mergeproof.verification/1", "proof": {"obligations": {}}}', "proof.obligations",
         "must be a list"),
        ("1" * 5000, "<json>", "must be JSON"),
        ('{"x": NaN}', "<json>", "must be JSON"),
        ("[" * 100_000 + "]" * 100_000, "<json>", "must be JSON"),
    ],
)
def test_load_refuses_what_is_not_a_report(tmp_path: Path, content: bytes | str, field: str,
                                           rule: str) -> None:
    with pytest.raises(InputError) as err:
        load(_write(tmp_path, content))
    assert err.value.field == field and rule in err.value.rule
    assert "\n" not in str(err.value)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda d: d["proof"]["obligations"][2].update(status="maybe"), "proof.obligations[2].status"),
        (lambda d: d["proof"]["obligations"][0].update(path="lc.direct"), "proof.obligations[0].path"),
        (lambda d: d["proof"]["obligations"][1].pop("id"), "proof.obligations[1].id"),
        (lambda d: d["proof"]["lemmas"][0].update(status=None), "proof.lemmas[0].status"),
        (lambda d: d.pop("replays"), "replays.corpus"),
        (lambda d: d["verdict"].update(shortfalls="none"), "verdict.shortfalls"),
        (lambda d: d.update(controller=3), "controller"),
        (lambda d: d["replays"]["corpus"]["paper"][0].update(verdict="fine"),
         "replays.corpus.paper[0].verdict"),
    ],
)
def test_load_names_the_field_that_breaks_the_format(tmp_path: Path, edit, field: str) -> None:  # noqa: ANN001
    doc = _doc()
    edit(doc)
    with pytest.raises(InputError) as err:
        load(_write(tmp_path, json.dumps(doc)))
    assert err.value.field == field


def test_load_refuses_the_baseline_of_another_controller(tmp_path: Path) -> None:
    f = _write(tmp_path, json.dumps({**_doc(), "controller": "examples.gap_merger:CONTROLLER"}))
    assert load(f, "examples.gap_merger:CONTROLLER")["controller"] == "examples.gap_merger:CONTROLLER"
    with pytest.raises(InputError) as err:
        load(f)  # checking reference
    assert err.value.field == "controller" and "'reference'" in err.value.rule
    with pytest.raises(InputError):
        load(_write(tmp_path, json.dumps(_doc())), "examples.gap_merger:CONTROLLER")  # no key: reference's


def test_load_refuses_a_missing_file_a_directory_and_a_fifo(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for p in (tmp_path / "none.json", tmp_path, fifo):  # a FIFO must not block the read
        with pytest.raises(InputError) as err:
            load(str(p))
        assert err.value.field == "<file>" and "regular file" in err.value.rule


def test_check_refuses_a_bad_baseline_before_any_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # nothing may be written here: no reports/, no cache
    bad = tmp_path / "old.json"
    bad.write_text('{"format": "mergeproof.replay/1"}')
    assert main(["check", "--baseline", str(bad)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert err.startswith(f"mergeproof: error: {bad}: format: must be 'mergeproof.verification/1'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.json"]
