# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmarks: ``python -m benchmarks.irradiance`` (results under benchmarks/results/)."""
