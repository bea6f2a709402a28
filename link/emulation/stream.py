"""In-order link emulation: each direction is one FIFO stream whose delay is a queue (pure numpy).

Zenoh between two sites runs over TCP or TLS, an in-order byte stream: a sample never overtakes
an older one, and a packet held up (a retransmission) holds back everything behind it, which
then arrives in a burst (head-of-line blocking). This model reproduces that, per direction:

* a **floor**: propagation and switching, half the profile's ``floor_s`` each way;
* a **standing queue** ``standing_queue_s`` (the buffer of a loaded bottleneck never drains);
* a **fluctuating queue**: the queueing delay of a bottleneck in heavy traffic, a reflected
  Brownian motion with drift (mean ``queue_mean_s``, time scale ``queue_time_s`` = σ²/μ², the
  diffusion limit of a single-server queue near saturation);
* **stalls**: at rate ``stall_rate_per_s`` the stream stops for a time drawn uniformly from
  [``stall_min_s``, ``stall_max_s``] (a retransmission timeout, a route change);
* **FIFO**: a packet arrives no earlier than the one sent before it. So a stall holds every
  packet sent during it, and the queue's delay never falls faster than time goes on.

A packet sent at time t on a stream with raw delay D(t) arrives at max(t + D(t), arrival of the
packet before). Module I's demands (sent at s·10 ms) use the forward stream; Module II's
feedback records (sent at s·10 ms) and its echoes (sent when the demand arrived) use the
backward stream, each kept in order within itself. The roundtrip Module I measures from the
echo is then what Table 9 reports, and the fit (``fit_stream``) targets exactly that.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.units import EXCHANGE_DT

NS = 1_000_000_000
MARGIN_S = 60.0
"""The backward stream is drawn this much longer than the run: echoes leave after their demand
arrived, up to a stall later."""


@dataclass(frozen=True)
class StreamParams:
    """One profile's in-order process (all per direction except ``floor_s``, the roundtrip)."""

    floor_s: float
    standing_queue_s: float
    queue_mean_s: float
    queue_time_s: float
    stall_rate_per_s: float
    stall_min_s: float
    stall_max_s: float

    def raw_delay_s(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """The raw one-way delay D of a packet sent at each of n exchanges (before FIFO)."""
        m, tau = self.queue_mean_s, self.queue_time_s
        queue = np.zeros(n)
        if m > 0:
            # Reflected random walk: Q_k = max(0, Q_{k-1} + X_k), by Lindley's formula
            # Q_k = max(Q_0 + S_k, S_k − min(0, S_1..S_k)), Q_0 from the stationary law.
            mu, sigma = 2 * m / tau, 2 * m / math.sqrt(tau)  # stationary mean σ²/2μ = m
            steps = -mu * EXCHANGE_DT + sigma * math.sqrt(EXCHANGE_DT) * rng.standard_normal(n)
            walk = np.cumsum(steps)
            low = np.minimum(np.minimum.accumulate(walk), 0.0)
            queue = np.maximum(rng.exponential(m) + walk, walk - low)
        delay = 0.5 * self.floor_s + self.standing_queue_s + queue
        stalls = rng.random(n) < self.stall_rate_per_s * EXCHANGE_DT
        delay[stalls] += rng.uniform(self.stall_min_s, self.stall_max_s, int(stalls.sum()))
        return delay


def fifo_arrivals(sent_s: np.ndarray, delay_s: np.ndarray) -> np.ndarray:
    """Arrival times on an in-order stream: never earlier than the packet sent before."""
    return np.maximum.accumulate(sent_s + delay_s)


@dataclass(frozen=True)
class StreamDraw:
    """One run's in-order delays [ns]: demand s (forward), feedback record s (backward) and the
    echo of demand s (backward, sent when the demand arrived)."""

    forward_ns: np.ndarray
    backward_ns: np.ndarray
    echo_ns: np.ndarray


def draw_streams(params: StreamParams, n: int, seed: int) -> StreamDraw:
    ss = np.random.SeedSequence([seed, 0x5743])
    r_fwd, r_back = (np.random.default_rng(s) for s in ss.spawn(2))
    n_back = n + int(MARGIN_S / EXCHANGE_DT)
    d_fwd = params.raw_delay_s(r_fwd, n)
    d_back = params.raw_delay_s(r_back, n_back)
    sent = np.arange(n) * EXCHANGE_DT
    demand_arrival = fifo_arrivals(sent, d_fwd)
    feedback_arrival = fifo_arrivals(sent, d_back[:n])
    # An echo enters the backward stream when its demand arrived, and meets the delay there.
    at = np.minimum((demand_arrival / EXCHANGE_DT).astype(np.int64), n_back - 1)
    echo_arrival = fifo_arrivals(demand_arrival, d_back[at])

    def ns(x: np.ndarray) -> np.ndarray:
        return np.round(x * NS).astype(np.int64)

    # Arrival times are rounded to ns before the send time is subtracted: rounding keeps them
    # in order, and the send times are whole ns (s · 10 ms).
    sent_ns = np.arange(n, dtype=np.int64) * round(EXCHANGE_DT * NS)
    demand_ns = ns(demand_arrival)
    return StreamDraw(
        forward_ns=demand_ns - sent_ns,
        backward_ns=ns(feedback_arrival) - sent_ns,
        # The echo's delay from the demand's arrival on, so that forward + echo is the roundtrip.
        echo_ns=ns(echo_arrival) - demand_ns,
    )


def measured_roundtrip_s(params: StreamParams, n: int, seed: int) -> np.ndarray:
    d = draw_streams(params, n, seed)
    return (d.forward_ns + d.echo_ns) / NS


FIT_SEEDS = tuple(range(100, 108))
"""The seeds the fit averages over (none of them a run's default seed)."""


def fit_stream(
    params: StreamParams, *, mean_s: float, sd_s: float, n: int = 180_001
) -> StreamParams:
    """``params`` with ``queue_mean_s`` and ``standing_queue_s`` solved so that the roundtrip
    measured from the echoes has ``sd_s`` and ``mean_s``, on average over full-cycle draws
    (``FIT_SEEDS``). The other parameters are the profile's physical choices.

    The standing queue shifts every delay of a stream by a constant, so it moves the mean and
    not the spread: first the queue's mean is solved for the sd, then the standing queue for
    the mean. A ``ValueError`` says when the stalls alone spread more, or the floor and queue
    alone delay more, than the targets allow.
    """
    from dataclasses import replace

    from scipy.optimize import brentq

    def stats(p: StreamParams) -> tuple[float, float]:
        rtts = [measured_roundtrip_s(p, n, seed) for seed in FIT_SEEDS]
        return float(np.mean([r.mean() for r in rtts])), float(np.mean([r.std() for r in rtts]))

    base = replace(params, standing_queue_s=0.0)

    def sd_gap(m: float) -> float:
        return stats(replace(base, queue_mean_s=m))[1] - sd_s

    lo, hi = 1e-4, 4.0 * sd_s
    if sd_gap(lo) > 0:
        raise ValueError("the stalls alone spread the roundtrip more than sd_s")
    m = brentq(sd_gap, lo, hi, xtol=1e-5)
    mean = stats(replace(base, queue_mean_s=m))[0]
    standing = (mean_s - mean) / 2
    if standing < 0:
        raise ValueError("floor_s and the queue alone delay more than mean_s")
    return replace(base, queue_mean_s=m, standing_queue_s=standing)
