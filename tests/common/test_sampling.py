"""The one seeded subset draw that training and the evaluation share."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from common.sampling import seeded_draw


@given(st.integers(0, 300), st.one_of(st.none(), st.integers(0, 300)), st.integers(0, 2**31))
def test_a_draw_is_a_sorted_seeded_subset_of_at_most_cap(n: int, cap: int | None,
                                                         seed: int) -> None:
    idx = seeded_draw(n, cap, seed)
    assert len(idx) == (n if cap is None else min(n, cap))
    assert np.all(np.diff(idx) > 0) and (len(idx) == 0 or (idx[0] >= 0 and idx[-1] < n))
    assert np.array_equal(idx, seeded_draw(n, cap, seed))  # the same cap and seed, same draw
    if cap is None or cap >= n:
        assert np.array_equal(idx, np.arange(n))  # all kept: in order, nothing drawn
