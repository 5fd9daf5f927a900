"""The admissible states every proof is about — stated once (trusted core).

Pure: conditions over an ``Arith`` (z3 constraints through ``verify.core.symbolic.SymArith``,
truth values over ``ExactArith``), so the proofs, the exact re-check and the replay's
``in_domain`` of every decision (SPEC §5) read the same definition.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from fractions import Fraction as F

from .arith import MARGIN, Arith, Bool, ExactArith, MarginArith, Num, Undecided
from .params import DEFAULT, Params
from .safety import recoverable
from .state import MergeState, Neighbourhood, Vehicle, gaps, neighbourhood


@dataclass(frozen=True)
class Domain:
    """Ranges of the state at the decision instant (SI units; SPEC §1 coordinates).

    SPEC §3 "every decision that runs": R anywhere on the ramp or the acceleration lane
    (its whole body from the ramp's start ``Params.ramp_start`` on, as a scenario file
    must place it: x_R − L_R ≥ −400 m, so ``R_x`` starts at −395 m, the shortest type's),
    from where it can still stop before L_b at its decel, at any speed in [0, v_max], at
    rest included; mainline vehicles anywhere on the mainline (SPEC §1: −1000 to 700 m) at
    any speed in [0, v_max], at rest included; every initial same-lane gap ≥ S_safe and
    recoverable by braking at Table 1 decel.  ``post_merge`` is how long after t_merge
    ``gap.continuous`` looks: as long as the plan holds its vehicles.
    """

    R_x: tuple[F, F] = (DEFAULT.ramp_start + min(t.length for t in DEFAULT.types.values()), DEFAULT.L_b)
    R_v: tuple[F, F] = (F(0), DEFAULT.v_max)
    # The whole mainline (SPEC §1), each body on it: x − L ≥ main_start (``conditions``).
    main_x: tuple[F, F] = (DEFAULT.main_start + min(t.length for t in DEFAULT.types.values()),
                           DEFAULT.main_end)
    main_v: tuple[F, F] = (F(0), DEFAULT.v_max)
    post_merge: F = DEFAULT.plan_hold  # as long as the plan holds its vehicles

    def describe(self, P: Params = DEFAULT) -> dict:
        d = {k: [float(a) for a in v] if isinstance(v, tuple) else float(v) for k, v in asdict(self).items()}
        d["initial_gaps"] = (f">= S_safe = {float(P.S_safe)} m in every lane (bumper to bumper), and a "
                             "follower closing in can keep S_safe braking at its decel (Table 1): "
                             "gap - S_safe >= (v_f - v_l)^2 / (2 decel_f)")
        rx, rv, mx, mv = ([float(a) for a in r] for r in (self.R_x, self.R_v, self.main_x, self.main_v))
        d["ranges"] = (f"R: x in [{rx[0]}, {rx[1]}] m, its body on the ramp (x_R - L_R >= ramp_start = "
                       f"{float(P.ramp_start)} m) up to L_b, v in [{rv[0]}, {rv[1]:.3f}] m/s, at rest "
                       f"included; mainline: x in [{mx[0]}, {mx[1]}] m, v in [{mv[0]}, {mv[1]:.3f}] m/s, "
                       "its body on the mainline, at rest included. Where no case has a plan (R at rest "
                       "upstream of the acceleration lane, a p at rest asked to change lanes: DEVIATIONS "
                       "Ref-15) reference falls back")
        d["R_stops"] = "R can stop before L_b at its decel: x_R + v_R^2 / (2 decel_R) <= L_b"
        d["inner_lane"] = "CAV only"
        d["vehicles"] = ("R; p with p-1, p+1 (outer) and q, q+1 (inner) each present or absent; every type; "
                         "any number of further vehicles in each lane, checked by the pair lemma")
        d["heavy_flow"] = f"p-1 to p+1 within {float(P.heavy_span)} m (Params.heavy_span)"
        d["time"] = f"continuous, t in [0, t_merge + {float(self.post_merge)} s]"
        d["unplanned_traffic"] = ("constant model: vehicles a plan leaves out keep lane and speed; braking "
                                  "model (SPEC §7): they may brake or accelerate anywhere within their "
                                  "type's limits, and each gap.* obligation states the follower's Room_rho "
                                  "(the proved runtime shield of DEVIATIONS Ref-12 then keeps S_safe)")
        return d


def apart(ar: Arith, P: Params, lead: Vehicle, follow: Vehicle) -> list[Bool]:
    """S_safe, and a follower closing in can still keep it by braking at its decel
    (g − S ≥ Δv² / 2b_f): a state on a collision course no controller can undo — e.g.
    p+1 1.3 m behind p and 8 m/s faster — is not admissible."""
    g, dv = lead.x - ar.num(P.types[lead.vtype].length) - follow.x, follow.v - lead.v
    return [ar.ge(g, ar.num(P.S_safe)), recoverable(ar, P, g, dv, ar.num(P.types[follow.vtype].decel))]


def conditions(ar: Arith, nb: Neighbourhood, dom: Domain, P: Params = DEFAULT) -> list[Bool]:
    """The domain as conditions on one cooperative vehicle's neighbourhood: R's own
    (``ramp_conditions``) and the mainline vehicles' (``main_conditions``)."""
    return ramp_conditions(ar, nb.R, dom, P) + main_conditions(ar, nb, dom, P)


def rng(ar: Arith, e: Num, lo: F, hi: F) -> list[Bool]:
    return [ar.ge(e, ar.num(lo)), ar.le(e, ar.num(hi))]


def ramp_conditions(ar: Arith, R: Vehicle, dom: Domain, P: Params = DEFAULT) -> list[Bool]:
    """What the domain asks of R alone."""
    cs = rng(ar, R.x, *dom.R_x) + rng(ar, R.v, *dom.R_v)
    cs.append(ar.ge(R.x - ar.num(P.types[R.vtype].length), ar.num(P.ramp_start)))  # R's body on the ramp
    # R can still stop before the end of the acceleration lane at its decel (issue 9 §4).
    b2 = 2 * P.types[R.vtype].decel
    cs.append(ar.le(R.x * ar.num(b2) + R.v * R.v, ar.num(b2 * P.L_b)))
    return cs


def main_conditions(ar: Arith, nb: Neighbourhood, dom: Domain, P: Params = DEFAULT,
                    asked: set[tuple[str, ...]] | None = None) -> list[Bool]:
    """What the domain asks of a neighbourhood's mainline vehicles (none involves R).
    ``asked``: the vehicles (by id) and lane pairs (leader id, follower id) whose
    conditions were asked already in this conjunction (a whole state's neighbourhoods
    share their vehicles and pairs): not asked again; the ones asked now are added."""
    def fresh(*key: str) -> bool:
        if asked is None:
            return True
        if key in asked:
            return False
        asked.add(key)
        return True

    def pair(lead: Vehicle, follow: Vehicle) -> list[Bool]:
        return apart(ar, P, lead, follow) if fresh(lead.id, follow.id) else []

    p, pm1, pp1, q, qp1 = nb.p, nb.pm1, nb.pp1, nb.q, nb.qp1
    cs: list[Bool] = []
    for v in (p, pm1, pp1, q, qp1):  # p None: a gap of gap.accept, pm1 ahead of pp1
        if v is not None and fresh(v.id):
            cs += rng(ar, v.x, *dom.main_x) + rng(ar, v.v, *dom.main_v)
            # its body on the mainline, as a scenario file must place it (SPEC §4)
            cs.append(ar.ge(v.x - ar.num(P.types[v.vtype].length), ar.num(P.main_start)))
    if p is None:
        if pm1 is not None and pp1 is not None:
            cs += pair(pm1, pp1)
        return cs
    if pm1 is not None:
        cs += pair(pm1, p)
    if pp1 is not None:
        cs += pair(p, pp1)
    if q is not None:
        cs.append(ar.ge(q.x, p.x))  # q: the nearest inner vehicle at or ahead of p (Fig. 2)
    if qp1 is not None:
        cs.append(ar.lt(qp1.x, p.x))
    if q is not None and qp1 is not None:
        cs += pair(q, qp1)
    return cs


def state_conditions(ar: Arith, state: MergeState, P: Params = DEFAULT) -> list[Bool]:
    """What a whole state must satisfy beyond its neighbourhoods: every vehicle at a
    speed in [0, v_max], CAVs only on the inner lane, and every pair of lane neighbours
    apart (S_safe and recoverable), in every lane."""
    zero, v_max = ar.num(0), ar.num(P.v_max)
    cs: list[Bool] = []
    for v in (state.R, *state.outer, *state.inner):
        cs += [ar.le(zero, v.v), ar.le(v.v, v_max)]
    for lane in (state.outer, state.inner):
        row = sorted(lane, key=lambda v: float(v.x))
        for follow, lead in zip(row, row[1:], strict=False):
            cs += apart(ar, P, lead, follow)
    return cs


def in_domain(state: MergeState, P: Params = DEFAULT, dom: Domain | None = None) -> bool:
    """Is this whole state one the proofs are about?  Exactly, on the rationals of its
    floats: the whole-state conditions, and every neighbourhood ``plan`` may try (the
    §3.2.1 candidates' and the gaps') inside the proofs' domain.  None of the mainline's
    conditions involves R, so this is ``ramp_in_domain`` and ``mainline_in_domain``
    (a caller deciding several ramp vehicles on one mainline asks the latter once)."""
    return ramp_in_domain(state.R, P, dom) and mainline_in_domain(state, P, dom)


def exact(ar: ExactArith, v: Vehicle) -> Vehicle:
    """``v`` at the rationals of its numbers."""
    return Vehicle(v.id, v.vtype, v.lane, ar.num(F(v.x)), ar.num(F(v.v)))


def floats(v: Vehicle) -> Vehicle | None:
    """``v`` over floats for ``MARGIN``, or None if beyond the range its bound is for."""
    x, s = float(v.x), float(v.v)
    if abs(x) > MarginArith.MAX_X or abs(s) > MarginArith.MAX_V:
        return None
    return Vehicle(v.id, v.vtype, v.lane, MARGIN.leaf(x), MARGIN.leaf(s))


def ramp_in_domain(R: Vehicle, P: Params = DEFAULT, dom: Domain | None = None) -> bool:
    """R's part of ``in_domain``: its ranges, its speed in [0, v_max]."""
    def inside(ar: Arith, Rx: Vehicle) -> bool:
        return all(ramp_conditions(ar, Rx, dom or Domain(), P)) and \
            ar.le(ar.num(0), Rx.v) and ar.le(Rx.v, ar.num(P.v_max))

    return decided(inside, (R,))


def mainline_in_domain(state: MergeState, P: Params = DEFAULT, dom: Domain | None = None) -> bool:
    """The mainline's part of ``in_domain`` (``state.R`` is not read)."""
    dom = dom or Domain()

    def inside(ar: Arith, *vs: Vehicle) -> bool:
        outer, inner = vs[:len(state.outer)], vs[len(state.outer):]
        st = MergeState(Vehicle("", "CAV", "ramp", ar.num(0), ar.num(0)), outer, inner, state.fixed)
        if not all(state_conditions(ar, st, P)):
            return False
        # Every outer vehicle is a candidate (``candidates`` only orders them), and a gap's
        # two tries (``match``) have the same vehicles: each neighbourhood once.
        tried = [neighbourhood(st, p) for p in st.outer if p.id not in st.fixed]
        tried += [nb for nb in gaps(st) if not nb.match]
        asked: set[tuple[str, ...]] = set()  # each vehicle and pair once, in however many it is
        return all(all(main_conditions(ar, nb, dom, P, asked)) for nb in tried)

    return decided(inside, (*state.outer, *state.inner))


def decided(inside: Callable[..., bool], vs: tuple[Vehicle, ...]) -> bool:
    """``inside(ar, *vs)`` exactly, on the rationals of the vehicles' floats: over
    ``MARGIN`` first (decisive unless a condition is within a micrometre of its
    boundary), over ``ExactArith`` where it is not; a condition exact arithmetic cannot
    decide either (or an undefined one) is outside."""
    fs = [floats(v) for v in vs]
    if all(f is not None for f in fs):
        try:
            return inside(MARGIN, *fs)
        except ArithmeticError:  # Undecided, or Undefined: exact arithmetic says
            pass
    ar = ExactArith()
    try:
        return inside(ar, *(exact(ar, v) for v in vs))
    except (Undecided, ArithmeticError):
        return False
