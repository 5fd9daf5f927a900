"""``replay --plot``: a valid PNG of the time–position–speed diagram, the same bytes for
the same input, with the merge, the gap violations and the collisions where they were."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import pytest
from mergeproof.scenarios.replay import Replayer
from mergeproof.scenarios.replay_export import Recording, record
from mergeproof.scenarios.replay_plot import marks, plot, plot_paths, render
from mergeproof.scenarios.scenario import load

CORPUS = Path(__file__).resolve().parent.parent / "scenarios" / "corpus"
COLLIDING = CORPUS / "lc-direct-gap-ok.json"  # paper: p and q+1 collide in the inner lane at 8.3 s
MIN_BYTES = 20_000  # three panels of lines and a colour bar; an empty figure is far smaller

pytestmark = pytest.mark.sumo


@pytest.fixture(scope="module")
def colliding() -> Recording:
    with Replayer() as rp:
        return record(load(str(COLLIDING)), "paper", rp)


def _chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """The chunks of a PNG, each CRC checked."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    out, i = [], 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kind, body = data[i + 4:i + 8], data[i + 8:i + 8 + n]
        (crc,) = struct.unpack(">I", data[i + 8 + n:i + 12 + n])
        assert zlib.crc32(kind + body) == crc, kind
        out.append((kind, body))
        i += 12 + n
    return out


def test_plot_writes_a_valid_png_of_the_figure(tmp_path: Path, colliding: Recording) -> None:
    out = plot(colliding, str(tmp_path / "sub" / "run.png"))
    data = out.read_bytes()
    chunks = _chunks(data)
    assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND"
    width, height = struct.unpack(">II", chunks[0][1][:8])
    assert (width, height) == (1100, 900)
    assert len(data) > MIN_BYTES
    pixels = zlib.decompress(b"".join(body for kind, body in chunks if kind == b"IDAT"))
    assert len(set(pixels)) > 50  # drawn lines in many colours, not a blank canvas
    # No software or time stamp: nothing in the file depends on where or when it was drawn.
    texts = b"".join(body for kind, body in chunks if kind in (b"tEXt", b"iTXt", b"zTXt", b"tIME"))
    assert b"matplotlib" not in texts.lower() and b"tIME" not in [k for k, _ in chunks]


def test_same_input_same_bytes(colliding: Recording) -> None:
    with Replayer() as rp:
        again = record(load(str(COLLIDING)), "paper", rp)
    assert render(colliding) == render(again)


def test_marks_are_where_the_replay_found_them(colliding: Recording) -> None:
    got = marks(colliding)
    res = colliding.result
    kinds = [m.kind for m in got]
    assert kinds.count("merge") == 1 and kinds.count("collision") == len(res["collisions"]) == 1
    assert kinds.count("gap_violation") == len(res["gap_violations"])
    merge = next(m for m in got if m.kind == "merge")
    assert (merge.lane, merge.t, merge.x) == ("outer", res["merge_time"], res["merge_x"])
    contact = next(m for m in got if m.kind == "collision")
    assert (contact.lane, contact.t) == ("inner", 8.3)  # SUMO's lane of the contact
    # At the contact the victim's front lies within the collider's length ahead of it.
    ahead = {v: x for v, (lane, x) in
             ((v, colliding.logical()[v][round(8.3 / colliding.dt)][1:3]) for v in ("p", "qp1"))}
    assert contact.x == pytest.approx(ahead["p"]) and 0 < ahead["p"] - ahead["qp1"] < 5.0 + 1e-9


def test_plot_paths_name_each_scenario() -> None:
    assert plot_paths("out/run.png", ["a"]) == ["out/run.png"]
    assert plot_paths("out/run.png", ["a", "b c"]) == ["out/run-a.png", "out/run-b_c.png"]
    assert plot_paths("out/run", ["a", "b"]) == ["out/run-a.png", "out/run-b.png"]
