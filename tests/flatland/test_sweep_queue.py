# SPDX-License-Identifier: GPL-3.0-or-later
"""The sweep's two event queues (core/flatland/sweep.py, §2.1): the swap list computed in
advance (numpy, certified parameters, exact ties) and the paper's kinetic heap. Small
scenes take the heap by default, so here the batch queue is forced on every scene: it must
match the exact oracle (as tests/flatland/test_random_oracle.py does for the default
path) and give the same deposits, events and swaps as the heap."""
from __future__ import annotations

import random

import pytest

from core import flatland
from core.flatland.sweep import Sweep

from .gen import random_float_scene, random_grid_scene
from .test_random_oracle import check_against_oracle, scene_for


@pytest.fixture
def batch_queue():
    saved = (Sweep.batch_min_rays, Sweep.edge_codes_min, Sweep.force_kinetic)
    Sweep.batch_min_rays, Sweep.edge_codes_min, Sweep.force_kinetic = 0, 0, False
    yield
    Sweep.batch_min_rays, Sweep.edge_codes_min, Sweep.force_kinetic = saved


def _signature(sc):
    m = flatland.compute(sc, seeding="direct")
    return (m.events, m.swaps,
            [([(p.t_exact, tuple(p.pairs)) for p in s.points], s.fully_visible,
              [tuple(c.tokens) for c in s.cells]) for s in m.segments])


@pytest.mark.slow
def test_batch_queue_matches_oracle(batch_queue):
    for seed in range(300):
        check_against_oracle(scene_for(seed), random.Random(seed))


def test_batch_queue_equals_kinetic_heap(batch_queue):
    rng = random.Random(7)
    n = 0
    for k in range(3000):
        if n >= 300:
            break
        sc = (random_float_scene(rng, rng.randint(3, 12)) if k % 3 == 0 else
              random_grid_scene(rng, n_objs=rng.randint(2, 8), grid=rng.choice([4, 6, 8, 12])))
        if sc is None:
            continue
        batch = _signature(sc)
        Sweep.force_kinetic = True
        heap = _signature(sc)
        Sweep.force_kinetic = False
        assert batch == heap, k
        n += 1
    assert n >= 300
