"""``mergeproof check --baseline OLD.json``: what changed against a previous run.

``load`` reads and validates a previous ``reports/verification.json`` (one ``InputError``
naming the file, the field and the rule for anything else); ``compare`` is pure: two
reports in, the changes out.  A change *fails* the gate when an obligation (or a lemma)
that was ``proved`` in the baseline is no longer ``proved`` (or is gone), or when a
corpus replay's verdict differs (or the replay is gone).  Everything else that differs
(unknown -> proved, a new obligation, counterexample -> unknown, a new corpus file) is
printed (``IMPROVED`` when it is ``proved`` now, else ``CHANGED``) but does not fail:
the gate is about losing what was shown, and the run's own verdict already judges what
is not proved now.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mergeproof.scenarios.errors import InputError
from mergeproof.scenarios.scenario import VERDICTS

from .prove import RANK

#: The format ``mergeproof check`` writes and ``--baseline`` reads.
VERIFICATION_FORMAT = "mergeproof.verification/1"
STATUSES = tuple(RANK)
PROVED = "proved"
GONE = "absent"  # the status or verdict of something one report has and the other has not

REGRESSION, IMPROVEMENT, OTHER = "REGRESSION", "IMPROVED", "CHANGED"


@dataclass(frozen=True)
class Change:
    """One difference between the baseline and this run."""

    kind: str  # REGRESSION (fails the gate), IMPROVEMENT or OTHER
    what: str  # "obligation", "lemma" or "corpus"
    subject: str  # which one, for a person
    old: str  # status / verdict in the baseline, or GONE
    new: str  # status / verdict now, or GONE

    @property
    def fails(self) -> bool:
        return self.kind == REGRESSION

    def line(self) -> str:
        return f"{self.kind} {self.what} {self.subject}: {self.old} -> {self.new}"


# --- reading a baseline -------------------------------------------------------------------------


def _need(cond: bool, file: str, field: str, rule: str) -> None:
    if not cond:
        raise InputError(file, field, rule)


def _text(doc: dict, key: str, file: str, where: str) -> str:
    _need(isinstance(doc.get(key), str), file, f"{where}.{key}", "must be a string")
    return doc[key]


def _check_entries(entries: Any, file: str, where: str, path_key: bool) -> None:
    _need(isinstance(entries, list), file, where, "must be a list")
    for i, e in enumerate(entries):
        at = f"{where}[{i}]"
        _need(isinstance(e, dict), file, at, "must be an object")
        _text(e, "id", file, at)
        status = _text(e, "status", file, at)
        _need(status in STATUSES, file, f"{at}.status", f"must be one of {', '.join(STATUSES)}")
        if path_key:
            p = e.get("path")
            _need(isinstance(p, list) and all(isinstance(c, str) for c in p), file, f"{at}.path",
                  "must be a list of case ids")
        for k in ("traffic", "detail"):
            _need(e.get(k) is None or isinstance(e[k], str), file, f"{at}.{k}", "must be a string")


def _reject_constant(text: str) -> float:
    raise ValueError(f"{text} is not a JSON number")


def validate(doc: Any, file: str) -> dict:
    """``doc`` if it is a verification report this module can compare, else ``InputError``."""
    _need(isinstance(doc, dict), file, "<json>", f"must be an object (a {VERIFICATION_FORMAT} report)")
    _need(doc.get("format") == VERIFICATION_FORMAT, file, "format",
          f"must be {VERIFICATION_FORMAT!r} (reports/verification.json of mergeproof check)")
    proof = doc.get("proof")
    _need(isinstance(proof, dict), file, "proof", "must be an object (mergeproof.proof/1)")
    _check_entries(proof.get("obligations"), file, "proof.obligations", True)
    if proof.get("lemmas") is not None:
        _check_entries(proof["lemmas"], file, "proof.lemmas", False)
    verdict = doc.get("verdict")
    _need(isinstance(verdict, dict) and isinstance(verdict.get("shortfalls"), list)
          and all(isinstance(x, str) for x in verdict["shortfalls"]), file, "verdict.shortfalls",
          "must be a list of strings")
    _need(isinstance(doc.get("controller", "reference"), str), file, "controller", "must be a string")
    replays = doc.get("replays")
    _need(isinstance(replays, dict) and isinstance(replays.get("corpus"), dict), file, "replays.corpus",
          "must be an object: controller -> list of mergeproof.replay/1 results")
    for ctl, rs in replays["corpus"].items():
        at = f"replays.corpus.{ctl}"
        _need(isinstance(rs, list), file, at, "must be a list")
        for i, r in enumerate(rs):
            _need(isinstance(r, dict), file, f"{at}[{i}]", "must be an object")
            _text(r, "scenario", file, f"{at}[{i}]")
            verdict = _text(r, "verdict", file, f"{at}[{i}]")
            _need(verdict in VERDICTS, file, f"{at}[{i}].verdict", f"must be one of {', '.join(VERDICTS)}")
    return doc


def load(path: str, controller: str = "reference") -> dict:
    """Read and validate a baseline of ``controller`` before any work is done (a bad one
    costs no run).  A report from before the key ``controller`` is one of reference."""
    p = Path(path)
    # A FIFO or a device would block or never end: only a regular file is read.
    _need(p.is_file(), path, "<file>",
          "must be an existing regular file (a previous reports/verification.json)")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise InputError(path, "<file>", f"cannot be read ({e.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(path, "<file>", f"must be UTF-8 text (byte {e.start} is not)") from None
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise InputError(path, "<json>", f"must be JSON ({e.msg} at line {e.lineno} column {e.colno})"
                         ) from None
    except (ValueError, RecursionError) as e:  # thousands of digits, NaN, nesting beyond the parser
        raise InputError(path, "<json>", f"must be JSON a report can hold ({str(e)[:80]})") from None
    doc = validate(doc, path)
    _need(doc.get("controller", "reference") == controller, path, "controller",
          f"must be {controller!r}, the controller checked now")
    return doc


# --- comparing ----------------------------------------------------------------------------------


def _subject(e: dict, path_key: bool) -> str:
    out = e["id"]
    if path_key:
        out += f" on {' > '.join(e['path']) or '-'}"
    if e.get("detail"):
        out += f" [{e['detail']}]"
    if e.get("traffic"):
        out += f" ({e['traffic']})"
    return out


def _statuses(entries: list[dict], path_key: bool) -> dict[str, str]:
    """Status by subject; entries sharing a subject count as one, proved only if all are."""
    out: dict[str, str] = {}
    for e in entries:
        k = _subject(e, path_key)
        old = out.get(k)
        out[k] = e["status"] if old is None or RANK[e["status"]] > RANK[old] else old
    return out


def _verdicts(doc: dict) -> dict[str, str]:
    return {f"{r['scenario']} with {ctl}": r["verdict"]
            for ctl, rs in doc["replays"]["corpus"].items() for r in rs}


def _status_changes(what: str, old: dict[str, str], new: dict[str, str]) -> list[Change]:
    out = []
    for k in sorted(old.keys() | new.keys()):
        a, b = old.get(k, GONE), new.get(k, GONE)
        if a == b:
            continue
        kind = REGRESSION if a == PROVED else IMPROVEMENT if b == PROVED else OTHER
        out.append(Change(kind, what, k, a, b))
    return out


def compare(old: dict, new: dict) -> list[Change]:
    """Every difference that matters to the gate, in a stable order (obligations, lemmas,
    corpus; each by subject).  Obligations are matched by id, path, traffic model (and the
    detail, which tells the shield's parts apart); corpus replays by scenario name and
    controller."""
    out = _status_changes("obligation", _statuses(old["proof"]["obligations"], True),
                          _statuses(new["proof"]["obligations"], True))
    out += _status_changes("lemma", _statuses(old["proof"].get("lemmas") or [], False),
                           _statuses(new["proof"].get("lemmas") or [], False))
    a, b = _verdicts(old), _verdicts(new)
    for k in sorted(a.keys() | b.keys()):
        va, vb = a.get(k, GONE), b.get(k, GONE)
        if va != vb:
            out.append(Change(OTHER if va == GONE else REGRESSION, "corpus", k, va, vb))
    return out


def summary(changes: list[Change], file: str) -> str:
    """The count line printed after the changes."""
    bad = sum(c.fails for c in changes)
    better = sum(c.kind == IMPROVEMENT for c in changes)
    rest = len(changes) - bad - better
    verdict = "FAILS" if bad else "holds"
    return (f"baseline {file}: {len(changes)} changes: {bad} regressions, {better} improvements, "
            f"{rest} other; the gate {verdict}")


def report(changes: list[Change], file: str) -> list[str]:
    """One line per change, then the count."""
    return [c.line() for c in changes] + [summary(changes, file)]


__all__ = ["GONE", "IMPROVEMENT", "OTHER", "REGRESSION", "STATUSES", "VERIFICATION_FORMAT", "Change",
           "compare", "load", "report", "summary", "validate"]
