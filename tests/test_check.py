"""``mergeproof check``'s judgement of reference's replays against no-control traffic."""

from __future__ import annotations

from mergeproof.verify.check import also_without_control


def _replay(pairs: list[tuple[str, str]], collisions: list | None = None) -> dict:
    return {"gap_violations": [{"leader": a, "follower": b, "gap": 0.6} for a, b in pairs],
            "collisions": collisions or []}


def test_a_gap_violation_none_also_has_is_not_references() -> None:
    assert also_without_control(_replay([("p", "pp1")]), _replay([("p", "pp1"), ("o1", "o2")]))


def test_a_gap_violation_of_its_own_or_a_contact_is() -> None:
    hit = [{"collider": "pp1", "victim": "p"}]
    assert not also_without_control(_replay([("p", "R")]), _replay([("p", "pp1")]))
    assert not also_without_control(_replay([("p", "pp1")], hit), _replay([("p", "pp1")]))
    assert not also_without_control(_replay([("p", "pp1")]), None)
    # a contact between the same two vehicles without control is not reference's either
    assert also_without_control(_replay([("p", "pp1")], hit), _replay([("p", "pp1")], hit))
    assert not also_without_control(_replay([], hit), _replay([], [{"collider": "pp2", "victim": "pp1"}]))
