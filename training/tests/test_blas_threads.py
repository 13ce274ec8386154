"""The trainer's thread count reaches OpenBLAS (training/equidiff/blas_threads.py)."""

import pytest
import torch  # noqa: F401  (maps the OpenBLAS that torch calls)

from equidiff.blas_threads import set_blas_threads


def test_every_mapped_openblas_reports_the_count_it_was_given():
    for n in (1, 2):
        counts = set_blas_threads(n)
        if not counts:
            pytest.skip("this torch maps no OpenBLAS (Debian's python3-torch does)")
        assert set(counts.values()) == {n}, counts
