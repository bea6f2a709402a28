"""The vectorised Politis–White block length is ``arch``'s, and its memory scale reads d²."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.bandwidth import block_length
from analysis.calibration import ar1
from analysis.intervals import deviation_intervals


def test_block_length_equals_arch() -> None:
    from arch.bootstrap import optimal_block_length

    rng = np.random.default_rng(1)
    x = np.concatenate(
        [ar1(rng, 2, 30_001, 0.99) ** 2, ar1(rng, 1, 5000, 0.5), rng.standard_normal((1, 500))],
        axis=None,
    )
    series = [x[:60_002].reshape(2, -1), x[60_002:65_002][None], x[65_002:][None]]
    for y in series:
        ref = optimal_block_length(y.T).to_numpy()
        ours = block_length(y)
        np.testing.assert_allclose(ours.stationary, ref[:, 0], rtol=1e-9)
        np.testing.assert_allclose(ours.circular, ref[:, 1], rtol=1e-9)


def test_memory_scale_of_an_ar1() -> None:
    """Ĝ/Ω̂ ≈ 2φ/(1 − φ²) for an AR(1) (≈ 9.5 at φ = 0.9)."""
    rng = np.random.default_rng(2)
    memory = block_length(ar1(rng, 50, 30_001, 0.9), m_max=3750).memory
    assert float(np.median(memory)) == pytest.approx(1.8 / 0.19, rel=0.15)


@pytest.mark.parametrize("n", [10, 11, 40])
def test_short_and_degenerate_traces_are_defined(n: int) -> None:
    rng = np.random.default_rng(n)
    for d in (rng.standard_normal(n), np.zeros(n), np.full(n, 2.0)):
        iv = deviation_intervals(d, 0.05)
        assert 0.0 <= float(iv.rms_low) <= float(np.sqrt(iv.ms)) <= float(iv.rms_high)
        assert float(iv.ms_df) >= 2.0
    # Nothing varies in d² (identical traces, a constant offset): no memory, all cosines.
    flat = deviation_intervals(np.full(n, 2.0), 0.05)
    assert float(flat.ms_df) == min(16, max(2, int(0.4 * n ** (2 / 3))))


def test_a_diverging_trace_has_a_block_length_without_overflow() -> None:
    """An unstable loop's deviation grows to 1e76 (d² 1e152): the same block lengths as the
    trace scaled down, and no overflow (warnings are errors in this suite)."""
    rng = np.random.default_rng(3)
    d = ar1(rng, 1, 9001, 0.9)[0] * np.exp(np.linspace(0.0, 175.0, 9001))
    huge = block_length(d**2, m_max=1125)
    small = block_length((d / 1e76) ** 2, m_max=1125)
    np.testing.assert_allclose(huge.stationary, small.stationary, rtol=1e-9)
    np.testing.assert_allclose(huge.memory, small.memory, rtol=1e-9)
    # The intervals of a trace do not depend on its unit, up to float range.
    big, one = deviation_intervals(d * 1e4, 0.05), deviation_intervals(d / 1e76, 0.05)
    assert float(big.ms_df) == float(one.ms_df)
    assert float(big.episodes) == pytest.approx(float(one.episodes), rel=1e-12)
    assert float(big.rms_low) / 1e80 == pytest.approx(float(one.rms_low), rel=1e-9)
