"""Verifier faults are killed by the default tests.

Each verifier mutant of ``verify.mutants.VERIFIER`` is a fault of the proof machinery
itself (a rule of ``verify.core.rules``, the exact re-check, an obligation, the plan
check's interval test, the domain) that once left every default test green.  Applied
in this process, at least one of the say-no tests it names must now fail; without it
the same tests pass.  ``benchmarks/mutants.py`` scores them with ``killed_by``.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
import test_core_obligations
import test_core_rules
from mergeproof.verify import mutants

SAY_NO: dict[str, Callable[[], None]] = {
    name: fn for mod in (test_core_rules, test_core_obligations)
    for name, fn in vars(mod).items() if name.startswith("test_") and callable(fn)}


def failing(names: tuple[str, ...]) -> list[str]:
    """The say-no tests among ``names`` that fail (any exception, as under pytest)."""
    out = []
    for name in names:
        try:
            SAY_NO[name]()
        except Exception:  # noqa: BLE001 - any failure of the test counts
            out.append(name)
    return out


def killed_by(m: mutants.Mutant) -> tuple[list[str], int]:
    """The mutant's say-no tests that fail with it applied, and how often its mutated
    code ran."""
    with mutants.applied(m) as hits:
        return failing(m.tests), hits.count["hit"]


def test_every_verifier_mutant_names_existing_tests() -> None:
    assert len(mutants.VERIFIER) >= 7
    for m in mutants.VERIFIER:
        assert m.tests and set(m.tests) <= set(SAY_NO), (m.name, set(m.tests) - set(SAY_NO))
        assert m.verifier and not m.shapes


@pytest.mark.parametrize("name", [m.name for m in mutants.VERIFIER])
def test_verifier_mutant_is_killed(name: str) -> None:
    m = mutants.BY_NAME[name]
    assert failing(m.tests) == [], "a say-no test fails without the mutant"
    by, hits = killed_by(m)
    assert hits > 0, f"{name}: the mutated code was never reached"
    assert by, f"{name} survives {list(m.tests)}"
    assert failing(m.tests) == [], "the original code was not restored"
