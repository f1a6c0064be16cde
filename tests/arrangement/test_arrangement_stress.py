# SPDX-License-Identifier: GPL-3.0-or-later
"""Random stress cases for core/arrangement.py (see arrangement_oracles.random_case),
every one checked by all the oracles."""

import pytest

from core.arrangement import split_mesh

from arrangement_oracles import check_subdivision, random_case


def _run(seeds):
    for seed in seeds:
        m, curves, closed = random_case(seed)
        sub, st = split_mesh(m, 0, curves)
        try:
            check_subdivision(m, 0, curves, sub, st.tol, closed=closed)
        except AssertionError as e:
            raise AssertionError(f"seed {seed}: {e}") from e


def test_random_cases_quick():
    _run(range(20))


@pytest.mark.slow
@pytest.mark.parametrize("chunk", range(4))
def test_random_cases_many(chunk):
    _run(range(1000 + 60 * chunk, 1060 + 60 * chunk))
