"""The controller interface: resolution by id and by import path, and what ``plan`` does
with a controller's flags (no SUMO, no z3)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import loads
from mergeproof.strategies.arith import FLOAT
from mergeproof.strategies.controllers import (
    CONTROLLERS,
    PAPER,
    REFERENCE,
    ControllerError,
    decide,
    plan,
    resolve,
)
from mergeproof.strategies.interface import Controller
from mergeproof.strategies.params import DEFAULT as P
from mergeproof.strategies.state import MergeState, Vehicle, gap
from mergeproof.verify.cli import main
from mergeproof.verify.core.domain import for_controller, shapes

GM = "examples.gap_merger:CONTROLLER"
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _checkout_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """``examples`` is importable from the checkout's root, as from ``python -m``."""
    monkeypatch.syspath_prepend(str(ROOT))


def test_builtins_by_id() -> None:
    assert [resolve(c) for c in CONTROLLERS] == [PAPER, REFERENCE]
    assert REFERENCE.gaps and REFERENCE.checked and REFERENCE.exits and REFERENCE.shield
    assert not (PAPER.gaps or PAPER.checked or PAPER.exits or PAPER.shield)


def test_import_path_is_named_by_its_spec() -> None:
    ctl = resolve(GM)
    assert isinstance(ctl, Controller) and ctl.name == GM
    assert ctl.gaps and not ctl.cooperates and not ctl.checked
    assert resolve(GM) == ctl  # a pure function of the string


@pytest.mark.parametrize(("spec", "rule"), [
    ("nosuch", "neither a built-in id"),
    ("examples.nosuch:X", "cannot import module 'examples.nosuch'"),
    ("examples.gap_merger:NOPE", "has no attribute 'NOPE'"),
    ("examples.gap_merger:decide", "is a function, not a"),
    ("examples.gap_merger:", "neither a built-in id"),
])
def test_bad_specs(spec: str, rule: str) -> None:
    with pytest.raises(ControllerError, match=rule):
        resolve(spec)


@pytest.mark.parametrize("spec", ["examples.nosuch:X", "examples.gap_merger:decide", "paper:"])
def test_cli_bad_controller_is_one_line_exit_2(spec: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["prove", "--controller", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mergeproof: error: --controller: ")
    assert repr(spec) in err


def test_replay_takes_none_and_paths(capsys: pytest.CaptureFixture[str]) -> None:
    # Validation of the controller comes before any file is read: a missing file is the error.
    assert main(["replay", "/nonexistent.json", "--controller", GM]) == 2
    assert "--controller" not in capsys.readouterr().err
    assert main(["fuzz", "--controller", "none"]) == 2  # none is replay's only


def test_shapes_follow_the_flags() -> None:
    gm = for_controller(GM)
    assert gm and all(s.p is None for s in gm)
    assert all(s.p is not None for s in for_controller("paper"))
    assert len(for_controller("reference")) == len(shapes())


def _state(follow_x: float, follow_v: float, v_R: float = 20.0) -> MergeState:
    R = Vehicle("R", "CAV", "ramp", -100.0, v_R)
    return MergeState(R, (Vehicle("l", "CAV", "outer", 120.0, 25.0), Vehicle("f", "CAV", "outer", follow_x,
                                                                             follow_v)), ())


def test_plan_runs_a_gap_only_controller_and_stamps_its_name() -> None:
    pl = plan(_state(-200.0, 20.0), GM, P, FLOAT)
    assert pl.path == ("take_gap",) and pl.controller == GM and pl.feasible
    assert pl.vehicle("R").to_lane == "outer"
    # R below v_min (Eq (15)): no gap is taken, the built-in fallback is
    pl = plan(_state(-200.0, 20.0, 10.0), GM, P, FLOAT)
    assert pl.path == ("fallback",) and pl.controller == GM


def test_decide_refuses_what_the_flags_exclude() -> None:
    R = Vehicle("R", "CAV", "ramp", -100.0, 20.0)
    with pytest.raises(ValueError, match="does not decide gaps"):
        decide(FLOAT, P, gap(R, None, None), "paper")
    st = MergeState(R, (Vehicle("p", "CAV", "outer", -80.0, 20.0),), ())
    from mergeproof.strategies.state import neighbourhood

    with pytest.raises(ValueError, match="does not cooperate"):
        decide(FLOAT, P, neighbourhood(st, st.outer[0]), GM)


def _scenario(expect: dict) -> str:
    return json.dumps({"format": "mergeproof.scenario/1", "name": "x", "vehicles": [
        {"id": "R", "type": "CAV", "lane": "ramp", "x": -100.0, "v": 20.0}], "expect": expect})


def test_expect_may_name_an_import_path() -> None:
    assert loads(_scenario({GM: "collision", "reference": "safe"})).expect[GM] == "collision"
    with pytest.raises(InputError, match="unknown key"):
        loads(_scenario({"gap merger": "safe"}))
