"""Which work a filter of ``prove`` / ``corners`` / ``check`` selects, decided before any of
it is done: the shapes (``--shapes A-B``, ``--case ID``) and whether ``--case`` and
``--obligation`` can meet at all.  A filter that selects nothing is bad input (exit 2):
an empty run would otherwise read as a clean one.

``reachable`` over-approximates the case ids a shape's decision paths can contain, from
the shape's structure alone (which vehicles exist, their types), following the dispatch
of ``strategies.cases.plan_for`` / ``lane_change`` / ``merge_gap``.  It only has to be a
superset — a shape it keeps but that never takes the case costs time, not truth — and
``tests/test_narrow.py`` checks it against the symbolic exploration of every shape.
"""

from __future__ import annotations

from dataclasses import dataclass

from mergeproof.scenarios.errors import InputError
from mergeproof.strategies.cases import CASE_IDS

from .core.domain import Shape, for_controller, shapes
from .core.obligations import OBLIGATIONS

#: Obligations about the whole proof, not about one case path: ``--case`` never meets them.
GLOBAL = ("coverage", "shield", "merge.proved")
#: Of ``reference`` alone (SPEC §2).
REFERENCE_ONLY = ("gap.accept", "fallback")


def reachable(controller: str, shape: Shape) -> frozenset[str]:
    """Every case id some path of ``controller`` on ``shape`` may take (a superset)."""
    out: set[str] = set()
    if shape.p is None:
        out.add("gap.accept")
    elif shape.R == "CAV" or shape.p == "CAT":
        out.add("cav.ramp_adjust" if shape.R == "CAV" else "catcat.ramp_adjust")
        if shape.pp1:
            out.add("ramp.follow_decel")
    else:
        out.add("lc.direct")
        if shape.qp1:
            out.add("lc.rear_yields")  # S_b can fall short only with a q+1
        if shape.q:
            out.add("lc.front_speeds")
        if shape.q and shape.qp1:
            out.add("adjust.p")
        if shape.pm1:
            out |= {"gap.ok", "gap.lead_accel"}
        else:
            out.add("gap.no_leader")
        if shape.pp1:
            out.add("gap.follow_decel")
        if shape.pm1 and shape.pp1:
            out |= {"gap.both", "ramp.adjust", "ramp.follow_decel"}  # heavy flow needs both
    if controller == "reference":
        out.add("fallback")  # every failed check of reference ends there
    else:
        out -= set(REFERENCE_ONLY)
    return frozenset(out)


def meets(case: str, obligation: str) -> bool:
    """Can an instance of ``obligation`` be about a path through ``case``?  (The paths of
    ``verify.prove.applicable``: ``fallback`` moves R alone, so it has no gap to check;
    ``gap.lane_change`` is about p's lane change, on the paths that start with one.)"""
    if obligation in GLOBAL:
        return False
    if case == "fallback":
        return not obligation.startswith("gap.")
    if obligation == "gap.lane_change":
        # merge_gap's cases follow a lane change; gap.accept is R's own merge, no lane change
        return case.startswith(("lc.", "gap.")) and case != "gap.accept"
    return True


@dataclass(frozen=True)
class Selection:
    """The shapes a run explores; ``partial`` when ``--shapes`` left some out."""

    shapes: tuple[Shape, ...]
    first: int
    last: int
    partial: bool

    def describe(self) -> str:
        """What ``PARTIAL RUN`` says in a report (as ``mergeproof check`` does)."""
        return (f"only shapes {self.first}-{self.last} of {len(shapes())}: "
                + "; ".join(s.key for s in self.shapes))


def shape_range(sel: tuple[int, int] | None) -> tuple[list[Shape], int, int]:
    """The shapes of ``--shapes A-B`` (all without it); a range past the last shape is bad input."""
    every = shapes()
    if sel is None:
        return every, 0, len(every) - 1
    lo, hi = sel
    if hi >= len(every):
        raise InputError("--shapes", f"{lo}-{hi}", f"shapes are numbered 0-{len(every) - 1}")
    return every[lo:hi + 1], lo, hi


def select(controller: str, sel: tuple[int, int] | None = None, case: str | None = None,
           obligation: str | None = None) -> Selection:
    """The shapes ``controller`` meets within ``--shapes`` whose paths may pass through
    ``--case``; ``InputError`` if that is none, or if the case and obligation never meet."""
    if case is not None and case not in CASE_IDS:
        raise InputError("--case", case, f"must be one of {', '.join(CASE_IDS)}")
    if obligation is not None and obligation not in OBLIGATIONS:
        raise InputError("--obligation", obligation, f"must be one of {', '.join(OBLIGATIONS)}")
    if case is not None and obligation is not None and not meets(case, obligation):
        raise InputError("--obligation", obligation, f"is never about a path through --case {case}")
    todo, lo, hi = shape_range(sel)
    mine = for_controller(controller, todo)
    if case is not None:
        mine = [s for s in mine if case in reachable(controller, s)]
    if not mine:
        where = f"--shapes {lo}-{hi}" if sel else "any shape"
        what = f"with a path through {case}" if case else f"that {controller} decides on"
        raise InputError("--case" if case else "--shapes", case or f"{lo}-{hi}",
                         f"selects nothing: {where} has no shape {what} for controller {controller}")
    return Selection(tuple(mine), lo, hi, sel is not None)
