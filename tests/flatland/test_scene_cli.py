# SPDX-License-Identifier: GPL-3.0-or-later
"""Input validation, endpoint ids, and the `python -m core.flatland` contract."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

from core.flatland import FlatlandError, FlatlandScene

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SRC = [[0, 10], [10, 10]]


@pytest.mark.parametrize("kw, msg", [
    (dict(source=[[0, 0], [0, 0]]), "zero-length source"),
    (dict(source=SRC, polygons=[[[0, 0], [4, 4], [4, 0], [0, 4]]]), "self-intersecting polygon 0"),
    (dict(source=SRC, polylines=[[[0, 0], [math.nan, 1]]]), "NaN"),
    (dict(source=SRC, polylines=[[[0, 0], [4, 4]], [[0, 4], [4, 0]]]), "segments 0 and 1 intersect"),
    (dict(source=SRC, polylines=[[[0, 0], [4, 0]], [[2, 0], [2, 3]]]), "intersect"),   # T-junction
    (dict(source=SRC, polylines=[[[0, 0], [4, 0]], [[2, 0], [6, 0]]]), "intersect"),   # overlap
    (dict(source=SRC, polylines=[[[5, 10], [5, 3]]]), "source"),
    (dict(source=SRC, polylines=[[[5, 12], [5, 3]]]), "source"),
    (dict(source=SRC, polylines=[[[0, 0], [4, 0]]], points=[[2, 0]]), "point 0 lies on segment 0"),
    (dict(source=SRC, polygons=[[[0, 0], [1, 1]]]), "at least 3"),
    (dict(source=SRC, emit="up"), "emit"),
])
def test_validation_errors(kw, msg):
    with pytest.raises(FlatlandError, match=msg.replace("(", r"\(")):
        FlatlandScene(**kw)


def test_valid_touching_and_ids():
    sc = FlatlandScene(source=SRC, polygons=[[[0, 0], [2, 0], [1, 2]]],
                       polylines=[[[2, 0], [5, 0], [6, 1]]], points=[[8, 8], [1, 2]],
                       emit="right")
    # distinct vertices in input order; shared coordinates share an id
    assert sc.endpoints == [(0, 0), (2, 0), (1, 2), (5, 0), (6, 1), (8, 8)]
    assert sc.point_ids == [5, 2]
    assert [(s.a_id, s.b_id) for s in sc.segments] == [(0, 1), (1, 2), (2, 0), (1, 3), (3, 4)]


def cli(tmp_path, data, raw=None):
    p = tmp_path / "scene.json"
    p.write_text(raw if raw is not None else json.dumps(data))
    return subprocess.run([sys.executable, "-m", "core.flatland", str(p)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_cli_output_schema(tmp_path):
    data = {"source": SRC, "emit": "right", "polygons": [[[3, 6], [5, 6], [4, 7]]],
            "polylines": [[[-10, 0], [20, 0]]], "points": [[1, 8]]}
    r = cli(tmp_path, data)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    segs = out["segments"]
    assert [s["id"] for s in segs] == [0, 1, 2, 3]
    assert segs[3]["a"] == [-10, 0] and segs[3]["b"] == [20, 0]
    assert out["point_obstacles"] == [5]
    for s in segs:
        assert isinstance(s["fully_visible"], bool)
        ts = [c["t0"] for c in s["cells"]] + [s["cells"][-1]["t1"]]
        assert ts[0] == 0 and ts[-1] == 1 and ts == sorted(ts)
        assert [p["t"] for p in s["points"]] == ts[1:-1]
        for p in s["points"]:
            assert p["pairs"] and all(len(x) == 2 for x in p["pairs"])
        for c in s["cells"]:
            for s0, s1, d0, d1 in c["backprojection"]:
                assert 0 <= s0 <= s1 <= 1
                assert d0 in ("source0", "source1") or isinstance(d0, int)
    # far left on the floor the point obstacle (id 5) splits the otherwise visible source
    first = segs[3]["cells"][0]["backprojection"]
    assert first[0][0] == 0 and first[0][2:] == ["source0", 5] and first[1][2] == 5


@pytest.mark.parametrize("data, raw, word", [
    ({"source": SRC, "polygons": [[[0, 0], [4, 4], [4, 0], [0, 4]]]}, None, "self-intersecting"),
    (None, '{"source": [[0, 10], [10, 10]], "polylines": [[[0, 0], [NaN, 1]]]}', "NaN"),
    ({"source": [[1, 1], [1, 1]]}, None, "zero-length source"),
    (None, "{not json", "invalid JSON"),
    ({"source": SRC, "polygon": []}, None, "unknown key"),
])
def test_cli_errors_exit_2_one_line(tmp_path, data, raw, word):
    r = cli(tmp_path, data, raw)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and word in lines[0]
