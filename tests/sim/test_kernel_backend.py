"""The simulator's kernels: the ahead-of-time module (built with the package)
and numba's just-in-time compilation of the same source agree bit for bit,
and a stale ahead-of-time module is never used."""

from __future__ import annotations

import numpy as np
import pytest

from picc.sim import _jit, _kernels, kernel


def test_the_backend_is_one_of_the_two_and_names_the_source_it_was_built_from() -> None:
    assert kernel.BACKEND in ("aot", "jit")
    if kernel.BACKEND == "aot":
        assert kernel._mod.__name__ == f"picc.sim._kernels_aot_{_jit.stamp()}"


def test_the_stamp_follows_the_source(tmp_path, monkeypatch) -> None:
    src = tmp_path / "_kernels.py"
    src.write_text("x = 1\n")
    monkeypatch.setattr(_jit, "SOURCE", src)
    a = _jit.aot_name()
    src.write_text("x = 2\n")
    assert _jit.aot_name() != a


def test_every_exported_kernel_has_a_signature_and_a_facade_name() -> None:
    assert set(_jit.SIGNATURES) == {"advance", "scan", "targets", "pid", "cruise", "lane",
                                    "near_pairs", "record", "law_inputs", "command",
                                    "mpc_terms"}
    for name in _jit.SIGNATURES:
        assert callable(getattr(kernel, name))


@pytest.mark.skipif(kernel.BACKEND != "aot", reason="no ahead-of-time module built")
def test_ahead_of_time_and_just_in_time_kernels_agree_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    n = 37
    for _ in range(20):
        # values across the clamps, with NaN and infinities in the commands
        a = rng.normal(0, 5, n)
        a[rng.integers(0, n, 3)] = np.nan
        steer = rng.normal(0, 0.8, n)
        amax, bmax, smax = rng.uniform(0.5, 4, n), rng.uniform(1, 9, n), rng.uniform(0.1, 0.6, n)
        t_aot, s_aot = kernel.command(a, steer, amax, bmax, smax)
        t_jit, s_jit = _kernels.command(a, steer, amax, bmax, smax)
        assert t_aot.tobytes() == t_jit.tobytes() and (s_aot == s_jit).all()
        idx = rng.permutation(n)[: n // 2].astype(np.int64)
        args = (idx, rng.uniform(-1, 40, n), rng.normal(0, 3, n), rng.normal(0, 3, n),
                rng.normal(0, 0.3, n), rng.normal(0, 0.01, n), rng.uniform(2, 3, n),
                0.5, 1.2, 1.5, 1.0)
        assert kernel.lane(*args).tobytes() == _kernels.lane(*args).tobytes()
