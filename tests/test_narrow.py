"""What a filter of prove / corners / check selects: ``reachable`` is a superset of what the
symbolic exploration finds on each shape (else ``--case`` would skip work it must do), and
filters that select nothing are bad input."""

from __future__ import annotations

import pytest
from mergeproof.scenarios.errors import InputError
from mergeproof.strategies.cases import CASE_IDS
from mergeproof.strategies.params import DEFAULT
from mergeproof.verify.core.domain import Domain, for_controller, shapes
from mergeproof.verify.core.engine import explore_shape, fresh_context
from mergeproof.verify.core.obligations import OBLIGATIONS
from mergeproof.verify.narrow import GLOBAL, meets, reachable, select

# One cheap shape of each family of plan_for's dispatch (R a CAV, CAT behind CAT, the lane
# change with q and q+1, a gap of gap.accept); the slow test takes all of them.
SAMPLE = (0, 6, 12, 63)


def explored_cases(controller: str, index: int) -> set[str]:
    fresh_context()
    _, paths = explore_shape(controller, shapes()[index], Domain(), DEFAULT)
    return {c for pr in paths if pr.error is None for c in pr.value.path}


@pytest.mark.parametrize("index", SAMPLE)
def test_reachable_covers_the_explored_paths(index: int) -> None:
    for controller in ("reference", "paper"):
        if shapes()[index] not in for_controller(controller):
            continue
        found = explored_cases(controller, index)
        assert found and found <= reachable(controller, shapes()[index]), (controller, index, found)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["reference", "paper"])
def test_reachable_covers_every_shape(controller: str) -> None:
    for index, shape in enumerate(shapes()):
        if shape in for_controller(controller):
            found = explored_cases(controller, index)
            missed = found - reachable(controller, shape)
            assert not missed, (index, shape.key, missed)


def test_reachable_names_only_case_ids_and_every_case_somewhere() -> None:
    every = set().union(*(reachable("reference", s) for s in shapes()))
    assert every == set(CASE_IDS)
    assert not {"fallback", "gap.accept"} & set().union(*(reachable("paper", s) for s in shapes()))


def test_case_narrows_the_shapes() -> None:
    sel = select("reference", case="lc.front_speeds")
    assert 0 < len(sel.shapes) < len(shapes()) and not sel.partial
    assert all(s.q for s in sel.shapes)  # S_f falls short only with a q ahead
    assert len(select("reference", case="fallback").shapes) == len(shapes())
    assert len(select("paper").shapes) == len(for_controller("paper"))


def test_shapes_range_is_partial_and_named() -> None:
    sel = select("reference", (3, 5))
    assert sel.shapes == tuple(shapes()[3:6]) and sel.partial
    assert sel.describe().startswith(f"only shapes 3-5 of {len(shapes())}: ")


@pytest.mark.parametrize(
    ("controller", "sel", "case", "obligation", "option"),
    [
        ("reference", (0, 99), None, None, "--shapes"),  # past the last shape
        ("reference", (200, 300), None, None, "--shapes"),
        ("paper", (63, 98), None, None, "--shapes"),  # only gaps of gap.accept: reference's
        ("paper", None, "fallback", None, "--case"),
        ("reference", (0, 5), "lc.direct", None, "--case"),  # R a CAV: no lane change
        ("reference", None, "fallback", "gap.merge", "--obligation"),
        ("reference", None, "gap.accept", "gap.lane_change", "--obligation"),
        ("reference", None, "lc.direct", "coverage", "--obligation"),
    ],
)
def test_a_filter_that_selects_nothing_is_bad_input(controller: str, sel: tuple[int, int] | None,
                                                      case: str | None, obligation: str | None,
                                                      option: str) -> None:
    with pytest.raises(InputError) as info:
        select(controller, sel, case, obligation)
    assert info.value.file == option and "\n" not in str(info.value)


def test_meets_every_path_obligation_of_a_lane_change() -> None:
    for ob in OBLIGATIONS:
        assert meets("gap.ok", ob) is (ob not in GLOBAL)
