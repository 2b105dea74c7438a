"""Helpers shared by the test modules (not fixtures: those are in conftest.py)."""

from __future__ import annotations

import contextlib
import io

import numpy as np


def run_cli(argv) -> tuple[int, str, str]:
    """``gmfloc.cli.main.main(argv)`` in this process with stdout and stderr captured:
    ``(exit status, stdout, stderr)``; arguments are converted with ``str``."""
    from gmfloc.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue()


def random_spd(rng, N, n, scale=1.0):
    """``N`` random SPD ``n × n`` matrices ``scale (A Aᵀ + 0.1 I)``, ``A`` standard normal."""
    A = rng.standard_normal((N, n, n))
    return scale * (A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(n))
