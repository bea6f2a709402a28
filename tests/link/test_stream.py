"""The in-order link model (``link.emulation.stream``): FIFO as a property, stalls hold the
stream."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from link.emulation.delay import LinkDraw, StreamDelay
from link.emulation.schedule import Schedule, data_age_s, overtaken
from link.emulation.stream import StreamParams, draw_streams, fifo_arrivals
from sim.units import EXCHANGE_DT, EXCHANGE_NS

params = st.builds(
    StreamParams,
    floor_s=st.floats(0.0, 0.5),
    standing_queue_s=st.floats(0.0, 0.3),
    queue_mean_s=st.floats(0.0, 0.5),
    queue_time_s=st.floats(0.05, 20.0),
    stall_rate_per_s=st.floats(0.0, 5.0),
    stall_min_s=st.floats(0.0, 1.0),
    stall_max_s=st.floats(1.0, 5.0),
)


@settings(max_examples=60, deadline=None)
@given(p=params, seed=st.integers(0, 2**32 - 1), n=st.integers(1, 3000))
def test_every_stream_is_in_order(p: StreamParams, seed: int, n: int) -> None:
    """Whatever the parameters: each packet arrives no earlier than the one sent before it,
    never below the floor, and the echo never before its demand arrived."""
    d = draw_streams(p, n, seed)
    sent = np.arange(n, dtype=np.int64) * EXCHANGE_NS
    for delay in (d.forward_ns, d.backward_ns):
        assert (np.diff(sent + delay) >= 0).all()
        assert (delay >= round(0.5 * p.floor_s * 1e9) - 1).all()
    assert (np.diff(sent + d.forward_ns + d.echo_ns) >= 0).all()
    assert (d.echo_ns >= round(0.5 * p.floor_s * 1e9) - 1).all()
    draw = LinkDraw(d.forward_ns, d.backward_ns, *(np.zeros(n, bool),) * 2, d.echo_ns, True)
    assert not overtaken(draw.forward_ns, draw.lost_forward).any()
    # The record each exchange uses never gets older by more than the exchange's 10 ms.
    need = Schedule.build(d.forward_ns, draw.lost_forward, n).needed
    assert (np.diff(need) >= 0).all()


def test_fifo_arrivals_hold_what_a_stall_holds() -> None:
    sent = np.arange(6) * 0.01
    delay = np.array([0.1, 0.5, 0.1, 0.1, 0.1, 0.1])  # packet 1 stalls for 0.4 s
    arr = fifo_arrivals(sent, delay)
    assert arr.tolist() == pytest.approx([0.1, 0.51, 0.51, 0.51, 0.51, 0.51])


def test_a_stall_arrives_as_a_burst_and_ages_the_data_linearly() -> None:
    """One 2 s stall: the packets sent during it arrive together when it ends; meanwhile the
    record in use gets 10 ms older every exchange (head-of-line blocking)."""
    p = StreamParams(0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    d = draw_streams(p, 1000, 0)
    fwd = d.forward_ns.copy()
    sent = np.arange(1000) * EXCHANGE_NS
    raw = fwd.copy()
    raw[300] += 2_000_000_000
    fwd = np.maximum.accumulate(sent + raw) - sent
    sched = Schedule.build(fwd, np.zeros(1000, bool), 1000)
    age = data_age_s(sched.needed)
    k_stall = 300 + 5  # 50 ms one-way: record 299 is used from exchange 304 on
    assert age[k_stall + 10] == pytest.approx(age[k_stall] + 10 * EXCHANGE_DT)
    assert np.nanmax(age) == pytest.approx(2.05, abs=0.011)
    burst = np.flatnonzero(np.diff(sent + fwd) == 0)
    assert len(burst) == 200  # the 200 packets sent during the 2 s stall arrive at its end


def test_loss_rate_drops_packets_without_changing_the_delays() -> None:
    p = StreamParams(0.1, 0.01, 0.05, 2.0, 0.0, 0.0, 0.0)
    lossless = StreamDelay("x", p, 0.0, 0.3, 0.1, 1.0).draw(50_000, 3)
    lossy = StreamDelay("x", p, 0.1, 0.3, 0.1, 1.0).draw(50_000, 3)
    assert np.array_equal(lossless.forward_ns, lossy.forward_ns)
    assert lossy.lost_forward.mean() == pytest.approx(0.1, abs=0.01)
    assert lossy.in_order and lossless.roundtrip_s.min() >= 0.1


def test_exchange_grid() -> None:
    assert EXCHANGE_NS == round(EXCHANGE_DT * 1e9)
