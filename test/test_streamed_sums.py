"""identify's streamed path (issue 16): a record given in blocks of any size gives the
decimated samples and the segment sums of the whole record, to rounding.

The zero-phase decimation of a block sees MARGIN decimated samples of the record on either
side; the order-8 Chebyshev filter's response has decayed far below rounding by then, so
block and whole agree to rounding (bound 1e-12 of the signal's scale; they agree exactly
here). The sums are
made of raw samples less the first and centred at the end; each entry is a sum of at most
N products, so it agrees with the centred-first sums to N eps of the largest entry.
"""

from __future__ import annotations

import numpy as np

from vib_twin.analysis import identification as idf
from vib_twin.analysis.streamed_sums import MARGIN, BlockDecimator, StreamedSums

EPS = float(np.finfo(float).eps)


def _blocks(n: int, rng: np.random.Generator) -> list[slice]:
    """Blocks of uneven sizes, some shorter than the margin, some far longer."""
    edges = np.sort(rng.choice(np.arange(1, n), 12, replace=False))
    bounds = [0, *edges.tolist(), n]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def test_block_decimation_is_the_whole_records() -> None:
    rng = np.random.default_rng(4)
    q, n = 6, 40 * MARGIN * 6 + 5  # not a multiple of q
    x = np.cumsum(rng.standard_normal((n, 3)), axis=0) * 1e-2 + rng.standard_normal((n, 3))
    whole = idf.decimate(x, q)
    dec = BlockDecimator(q, 3)
    parts = [dec.add(x[s]) for s in _blocks(n, rng)] + [dec.add(np.empty((0, 3)), last=True)]
    got = np.vstack(parts)
    assert got.shape == whole.shape == (-(-n // q), 3)
    assert np.max(np.abs(got - whole)) <= 1e-12 * np.max(np.abs(whole))


def test_streamed_sums_are_the_in_memory_ones() -> None:
    rng = np.random.default_rng(5)
    n, ny, nu, i = 3000, 4, 2, 9
    u = rng.standard_normal((n, nu)) + 3.0  # offsets: centred at the end
    y = np.cumsum(rng.standard_normal((n, ny)), axis=0) * 0.1 + np.array([9.81, 0, 0, 1e-3])
    y[:, 1:] += u[:, :1] * 0.5
    want = idf._segment_sums(idf._unit_rms(y), idf._unit_rms(u), i, idf.SEGMENTS)
    # a fifth channel that never changes (a noise-free axis the motion does not reach)
    sums = StreamedSums(n, ny + 1, nu, i)
    y5 = np.hstack([y, np.full((n, 1), 9.81)])
    for s in _blocks(n, rng):
        sums.add(y5[s], u[s])
    keep = ~sums.constant()
    assert keep.tolist() == [True] * ny + [False]
    got, rms = sums.result(keep)
    np.testing.assert_allclose(rms, y.std(axis=0), rtol=1e3 * EPS)
    for a, b in ((got.fp, want.fp), (got.fu, want.fu), (got.uu, want.uu), (got.pu, want.pu)):
        assert a is not None and b is not None
        # each entry a sum of at most n products: rounding within n eps of the largest
        assert np.max(np.abs(a - b)) <= n * EPS * np.max(np.abs(b))
