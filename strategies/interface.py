"""The controller interface: what a merging controller implements to be replayed, fuzzed,
run in the experiment and — written over the arithmetic interface — proved.

A controller is a ``Controller`` value.  Its one required part is ``decide``::

    def decide(ar: Arith, P: Params, nb: Neighbourhood) -> Plan | None

the decision for one neighbourhood ``nb`` (``strategies.state.Neighbourhood``): R, the
cooperative vehicle p with its neighbours, or — ``nb.p`` None — a gap of the outer lane
between ``nb.pm1`` (the gap's leader) and ``nb.pp1`` (its follower).  It returns the
``Plan`` (``strategies.plan``: every planned vehicle's trajectory and lane change, the
case path it took as ``path``, ``merge_time`` / ``merge_x`` / ``v_merge``, per-lane
``order``), or None when it finds no feasible plan with this neighbourhood; raising
``strategies.cases.Infeasible`` means the same.  A formula that is undefined here
raises ``strategies.arith.Undefined`` (the helpers ``ar.div`` / ``ar.sqrt`` / ``ar.pick``
do), which makes a plan with ``feasible`` False.  Plans carry the controller's name:
whatever ``Plan.controller`` the code sets, ``controllers.decide`` stamps the name it
was resolved under.

Written against ``ar`` by the rules of ``strategies.arith`` (numbers through ``ar``,
branches only on ``ar.decide``), the same code runs over floats in SUMO, over exact
rationals in the re-check and over z3 terms in ``prove`` and ``corners``; code that
branches on Python comparisons of numbers runs in ``replay``, ``fuzz`` and the
experiment only.

``fallback(ar, P, R)`` is what R does when no neighbourhood gives a plan (default: the
built-in ``controllers.fallback``: R comes to rest where it can still merge from rest).

The flags say what the surrounding machinery may assume (``controllers.plan``, what SUMO
runs over a whole state, and the proofs):

* ``cooperates`` — ``decide`` plans with a cooperative vehicle p (neighbourhood shapes
  0–62 of ``verify.core.domain``); ``plan`` asks it for the §3.2.1 candidates.
* ``gaps`` — ``decide`` also answers for a gap of the outer lane (``nb.p`` None, shapes
  63–98): ``plan`` tries the gaps front to back after the candidates.
* ``checked`` — ``plan`` tries every candidate (up to a caller's ``budget``) and adopts a
  plan only if it keeps the check spacing to every other vehicle of the whole state
  (``safety.traffic_conditions``, the pair lemma's premise) and passes the caller's
  ``admit``; unchecked, ``plan`` asks the first candidate only and takes its plan as is.
* ``exits`` — every ``ar.decide`` labelled ``"ref.…"`` is a check whose failing side
  gives up at once (raises ``Infeasible``, so the decision is ``fallback``, whatever led
  there): the proofs then explore the fallback plan once instead of every failing side.
  Unsound if that is not so; off by default, and then both sides of every decide are
  explored.
* ``shield`` — a replay runs the controller under the runtime shield of the braking model
  (``scenarios.replay_shield``, DEVIATIONS Ref-12); without it plans are followed blind.

``paper`` and ``reference`` are the two built-in values (``controllers.PAPER``,
``controllers.REFERENCE``); ``controllers.resolve`` gives them by id and any other value
by import path ``package.module:attr`` (``from_import_path`` here).
"""

from __future__ import annotations

import importlib
import re
from collections.abc import Callable
from dataclasses import dataclass, replace

from .arith import Arith
from .params import Params
from .plan import Plan
from .state import Neighbourhood, Vehicle

#: ``decide(ar, P, nb)``: the plan for one neighbourhood, or None (module docstring).
Decide = Callable[[Arith, Params, Neighbourhood], Plan | None]
#: ``fallback(ar, P, R)``: R's plan when nothing else is adoptable.
Fallback = Callable[[Arith, Params, Vehicle], Plan]


_NAME = r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*"
#: ``package.module:attr`` — how a controller outside mergeproof is named.
IMPORT_PATH = re.compile(f"{_NAME}:{_NAME}")


class ControllerError(ValueError):
    """A controller spec that names no controller: ``str()`` is ``'<spec>': <rule>``."""

    def __init__(self, spec: str, rule: str) -> None:
        super().__init__(f"{spec!r}: {rule}")
        self.spec = spec
        self.rule = rule


@dataclass(frozen=True)
class Controller:
    """A merging controller (module docstring: what each part means)."""

    name: str
    decide: Decide
    fallback: Fallback | None = None
    cooperates: bool = True
    gaps: bool = False
    checked: bool = False
    exits: bool = False
    shield: bool = False


def from_import_path(spec: str) -> Controller:
    """The ``Controller`` at ``package.module:attr``, named ``spec``.

    Pure in ``spec`` (importlib's module cache aside).  Raises ``ControllerError`` for a
    spec without ``:``, a module that cannot be imported, a missing attribute, or an
    object that is not a ``Controller``."""
    if not IMPORT_PATH.fullmatch(spec):
        raise ControllerError(spec, "neither a built-in id nor package.module:attr")
    module, _, attr = spec.partition(":")
    try:
        mod = importlib.import_module(module)
    except Exception as exc:  # noqa: BLE001 - any failure to import is the spec's fault, one line
        raise ControllerError(spec, f"cannot import module {module!r}: {type(exc).__name__}: {exc}") from None
    obj = mod
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ControllerError(spec, f"module {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not isinstance(obj, Controller):
        raise ControllerError(spec, f"is a {type(obj).__name__}, not a "
                                    "mergeproof.strategies.interface.Controller")
    return obj if obj.name == spec else replace(obj, name=spec)


__all__ = ["IMPORT_PATH", "Controller", "ControllerError", "Decide", "Fallback", "from_import_path"]
