"""Link delay and loss models, one draw per exchange and direction, seeded.

A configuration's ``link`` field selects the model (``link/plan/configs.toml``):

* ``none``                — no delay, no loss;
* ``fixed:<s>``           — a fixed one-way delay in each direction (``fixed:0.2`` is A2's 0.4 s
                            roundtrip); ``fixed:<fwd>,<back>`` for an asymmetric link;
* ``profile:<name>``      — a roundtrip profile fitted to the paper's Table 9
                            (``link/emulation/profiles/<name>.toml`` or a ``.toml`` path), emulated
                            as an
                            in-order stream (``link.emulation.stream``): as Zenoh over TCP/TLS, no
                            packet
                            overtakes another, a stall holds the stream;
* ``independent:<name>``  — the same profile's roundtrip drawn independently per exchange (a
                            datagram link: packets overtake each other and the newest wins);
* ``replay:<path>``       — the roundtrip series of an earlier run (its folder or its
                            ``link.parquet``), repeated from the start if the run is longer.

Each model gives per exchange k the one-way delay of demand k (forward, I → II), of feedback
record k (backward) and of the echo of demand k (backward, from the demand's arrival on), in
whole nanoseconds. The node that *receives* a direction applies its delay; both nodes draw the
same series from the same seed, so the run is deterministic.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from link.emulation.stream import StreamParams, draw_streams
from sim.errors import ConfigError
from sim.units import EXCHANGE_DT

NS = 1_000_000_000
MAX_REPLAY_RTT_S = 3600.0
"""A replayed roundtrip longer than an hour is no recording of a link; a far larger one would
not even fit the int64 nanoseconds it is kept in."""


@dataclass(frozen=True)
class LinkDraw:
    """One run's delays per exchange [ns]: ``forward_ns[k]`` (demand k, I → II),
    ``backward_ns[k]`` (feedback record k, II → I) and ``echo_ns[k]`` (the echo of demand k,
    II → I, from the demand's arrival on; the same as ``backward_ns`` unless given);
    ``lost_*[k]`` is True where that direction drops exchange k's packet."""

    forward_ns: np.ndarray
    backward_ns: np.ndarray
    lost_forward: np.ndarray
    lost_backward: np.ndarray
    echo_ns: np.ndarray | None = None

    in_order: bool = False
    """The model is an in-order stream: real time keeps each direction's packets in order too."""

    @property
    def echo_back_ns(self) -> np.ndarray:
        return self.backward_ns if self.echo_ns is None else self.echo_ns

    @property
    def roundtrip_s(self) -> np.ndarray:
        """Each demand's roundtrip as its echo measures it (what Table 9 reports)."""
        n = len(self.forward_ns)
        return (self.forward_ns + self.echo_back_ns[:n]) / NS

    def min_one_way_ns(self) -> int:
        return int(min(self.forward_ns.min(initial=0), self.backward_ns.min(initial=0)))


def _split(rtt_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fwd = rtt_ns // 2
    return fwd, rtt_ns - fwd


@dataclass(frozen=True)
class NoDelay:
    """``none``: zero delay, nothing lost."""

    spec: str = "none"

    def draw(self, n: int, seed: int) -> LinkDraw:
        z = np.zeros(n, dtype=np.int64)
        f = np.zeros(n, dtype=bool)
        return LinkDraw(z, z.copy(), f, f.copy())


@dataclass(frozen=True)
class FixedDelay:
    """``fixed:<s>``: a fixed one-way delay per direction [s]."""

    forward_s: float
    backward_s: float
    spec: str = "fixed"

    def draw(self, n: int, seed: int) -> LinkDraw:
        fwd = np.full(n, round(self.forward_s * NS), dtype=np.int64)
        back = np.full(n, round(self.backward_s * NS), dtype=np.int64)
        f = np.zeros(n, dtype=bool)
        return LinkDraw(fwd, back, f, f.copy())


@dataclass(frozen=True)
class StreamDelay:
    """``profile:<name>``: the in-order stream of ``link.emulation.stream``, packets lost at
    ``loss_rate`` in each direction independently."""

    name: str
    params: StreamParams
    loss_rate: float
    target_mean_s: float
    target_sd_s: float
    target_max_s: float
    spec: str = "profile"

    def draw(self, n: int, seed: int) -> LinkDraw:
        d = draw_streams(self.params, n, seed)
        r_loss = np.random.default_rng(np.random.SeedSequence([seed, 0x1055]))
        lost_f = r_loss.random(n) < self.loss_rate
        lost_b = r_loss.random(n) < self.loss_rate
        return LinkDraw(
            d.forward_ns, d.backward_ns, lost_f, lost_b, echo_ns=d.echo_ns, in_order=True
        )


@dataclass(frozen=True)
class IndependentDelay:
    """``independent:<name>``: each exchange's roundtrip drawn independently: ``min_s`` + a
    gamma body, plus rare uniform spikes in [``spike_min_s``, ``max_s``], clipped to
    [``min_s``, ``max_s``]; packets lost at ``loss_rate`` in each direction independently.
    Packets overtake each other (a datagram link, not Zenoh's in-order stream)."""

    name: str
    min_s: float
    body_mean_s: float
    """Mean of the body (without spikes) [s], ``min_s`` included."""
    body_sd_s: float
    spike_prob: float
    spike_min_s: float
    max_s: float
    loss_rate: float
    target_mean_s: float
    target_sd_s: float
    correlation_time_s: float = 0.0
    """Time constant of the body's slow wander [s]; 0: independent draws per exchange."""
    spec: str = "independent"

    def draw(self, n: int, seed: int) -> LinkDraw:
        # A separate stream per purpose so that adding loss does not change the delays.
        ss = np.random.SeedSequence([seed, 0x11AC])
        r_body, r_spike, r_loss = (np.random.default_rng(s) for s in ss.spawn(3))
        excess = self.body_mean_s - self.min_s
        shape = (excess / self.body_sd_s) ** 2
        scale = self.body_sd_s**2 / excess
        if self.correlation_time_s > 0:
            rtt = self.min_s + _correlated_gamma(
                r_body, n, shape, scale, math.exp(-EXCHANGE_DT / self.correlation_time_s)
            )
        else:
            rtt = self.min_s + r_body.gamma(shape, scale, n)
        spikes = r_spike.random(n) < self.spike_prob
        rtt[spikes] = r_spike.uniform(self.spike_min_s, self.max_s, int(spikes.sum()))
        rtt = np.clip(rtt, self.min_s, self.max_s)
        fwd, back = _split(np.round(rtt * NS).astype(np.int64))
        lost_f = r_loss.random(n) < self.loss_rate
        lost_b = r_loss.random(n) < self.loss_rate
        return LinkDraw(fwd, back, lost_f, lost_b)


@dataclass(frozen=True)
class ReplayDelay:
    """``replay:<path>``: the recorded roundtrip series (and its losses), from the start."""

    source: str
    """Where the series came from (a label: a node never opens it)."""
    rtt_ns: np.ndarray
    lost: np.ndarray
    spec: str = "replay"

    def draw(self, n: int, seed: int) -> LinkDraw:
        idx = np.arange(n) % len(self.rtt_ns)
        fwd, back = _split(self.rtt_ns[idx])
        lost = self.lost[idx]
        return LinkDraw(fwd, back, lost, np.zeros(n, dtype=bool))


DelayModel = NoDelay | FixedDelay | StreamDelay | IndependentDelay | ReplayDelay


def _correlated_gamma(
    rng: np.random.Generator, n: int, shape: float, scale: float, rho: float
) -> np.ndarray:
    """Gamma-distributed draws that wander slowly: a Gaussian AR(1) with lag-one correlation
    ``rho`` mapped through the normal CDF and the gamma quantile (a Gaussian copula), so the
    marginal distribution is exactly the gamma body, whatever ``rho``."""
    from scipy.signal import lfilter
    from scipy.stats import gamma, norm

    e = rng.standard_normal(n)
    z = lfilter([math.sqrt(1.0 - rho * rho)], [1.0, -rho], e, zi=[rho * e[0]])[0]
    z[0] = e[0]
    return np.asarray(gamma.ppf(norm.cdf(z), shape, scale=scale))


def fit_profile(
    *, mean_s: float, sd_s: float, max_s: float, spike_prob: float, spike_min_s: float, min_s: float
) -> tuple[float, float]:
    """Body mean and sd [s] such that the mixture (body, spikes) has ``mean_s`` and ``sd_s``.

    Moment matching: spikes ~ U(spike_min, max) with probability p have mean m_s and variance
    v_s, so the body needs m_b = (m − p·m_s)/(1 − p) and
    E_b[X²] = (sd² + m² − p·(v_s + m_s²))/(1 − p). Clipping at ``max_s`` is ignored (the gamma
    body's tail beyond a few seconds is far below 1e-6).
    """
    p = spike_prob
    m_s = 0.5 * (spike_min_s + max_s)
    v_s = (max_s - spike_min_s) ** 2 / 12.0
    m_b = (mean_s - p * m_s) / (1.0 - p)
    e2_b = (sd_s**2 + mean_s**2 - p * (v_s + m_s**2)) / (1.0 - p)
    var_b = e2_b - m_b**2
    if not (m_b > min_s and var_b > 0):
        raise ValueError("spikes too large for this mean/sd")
    return m_b, math.sqrt(var_b)


_PROFILE_KEYS = {
    "description": str,
    "source": str,
    "mean_s": float,
    "sd_s": float,
    "max_s": float,
    "floor_s": float,
    "loss_rate": float,
}
_STREAM_KEYS = dict.fromkeys(
    (
        "standing_queue_s",
        "queue_mean_s",
        "queue_time_s",
        "stall_rate_per_s",
        "stall_min_s",
        "stall_max_s",
    ),
    float,
)
_INDEPENDENT_KEYS = {"spike_prob": float, "spike_min_s": float}
_INDEPENDENT_OPTIONAL = {"correlation_time_s": 0.0}


def read_profile(ref: str) -> tuple[str, dict[str, Any]]:
    """A shipped profile by name (``campus-ethernet``) or a ``.toml`` path: (source, tables)."""
    if ref.endswith(".toml"):
        path = Path(ref)
        try:
            text = path.read_text()
        except OSError as err:
            raise ConfigError(f"{path}: cannot read delay profile: {err.strerror}") from err
        source = str(path)
    else:
        res = resources.files("link.emulation").joinpath("profiles", f"{ref}.toml")
        if not res.is_file():
            shipped = sorted(
                p.name.removesuffix(".toml")
                for p in resources.files("link.emulation").joinpath("profiles").iterdir()
                if p.name.endswith(".toml")
            )
            raise ConfigError(f"unknown delay profile {ref!r}; shipped: {', '.join(shipped)}")
        text = res.read_text()
        source = f"link/emulation/profiles/{ref}.toml"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: {err}") from err
    return source, data


def _table(
    source: str,
    data: dict[str, Any],
    name: str,
    keys: Mapping[str, type],
    optional: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Table ``[name]`` with exactly ``keys`` (plus ``optional``), numbers finite and ≥ 0."""
    table = data.get(name)
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: missing table [{name}]")
    optional = optional or {}
    for key in sorted(set(table) - set(keys) - set(optional)):
        raise ConfigError(f"{source}: [{name}] unknown key {key!r}")
    table = {**optional, **table}
    vals: dict[str, Any] = {}
    for key, typ in {**keys, **dict.fromkeys(optional, float)}.items():
        if key not in table:
            raise ConfigError(f"{source}: [{name}] missing key {key!r}")
        v = table[key]
        if typ is float:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{source}: [{name}].{key} must be a finite number")
            v = float(v)
            if v < 0:
                raise ConfigError(f"{source}: [{name}].{key} must be ≥ 0")
        elif not isinstance(v, str):
            raise ConfigError(f"{source}: [{name}].{key} must be a string")
        vals[key] = v
    return vals


def _targets(source: str, data: dict[str, Any]) -> dict[str, Any]:
    """``[profile]``: what the profile reproduces (Table 9's columns) and its physical floor."""
    vals = _table(source, data, "profile", _PROFILE_KEYS)
    if vals["loss_rate"] >= 1:
        raise ConfigError(f"{source}: [profile].loss_rate must be < 1")
    if not vals["floor_s"] < vals["mean_s"] < vals["max_s"]:
        raise ConfigError(f"{source}: [profile] needs floor_s < mean_s < max_s")
    if vals["sd_s"] <= 0:
        raise ConfigError(f"{source}: [profile].sd_s must be > 0")
    return vals


def stream_params(source: str, data: dict[str, Any]) -> StreamParams:
    """``[stream]`` with ``[profile]``'s floor: the in-order model's parameters."""
    vals = _table(source, data, "stream", _STREAM_KEYS)
    if vals["queue_time_s"] <= 0:
        raise ConfigError(f"{source}: [stream].queue_time_s must be > 0")
    if not vals["stall_min_s"] <= vals["stall_max_s"]:
        raise ConfigError(f"{source}: [stream] needs stall_min_s ≤ stall_max_s")
    if vals["stall_rate_per_s"] * EXCHANGE_DT >= 1:
        raise ConfigError(f"{source}: [stream].stall_rate_per_s must be < 100 per second")
    return StreamParams(floor_s=_targets(source, data)["floor_s"], **vals)


def split_scale(ref: str) -> tuple[str, float]:
    """``<name>@<factor>`` → (name, factor); no ``@``: factor 1."""
    name, at, factor_text = ref.rpartition("@") if "@" in ref else (ref, "", "")
    factor = 1.0
    if at:
        try:
            factor = float(factor_text)
        except ValueError:
            factor = math.nan
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(f"profile {ref!r}: the scale after @ must be a number > 0")
    return name, factor


def load_profile(ref: str) -> StreamDelay:
    """``profile:<ref>``: the in-order stream model of a profile. ``<name>@<factor>`` scales
    every delay of it (floor, queues, stalls; not their rates or time scale), so the roundtrip's
    mean, SD and max scale by about the factor (a sweep's points; the in-order clipping of the
    queue's fast changes does not scale exactly: ×2 gives a mean ×2.1, an SD ×2.3)."""
    name, factor = split_scale(ref)
    source, data = read_profile(name)
    return stream_model(ref, factor, source, data)


def stream_model(ref: str, factor: float, source: str, data: dict[str, Any]) -> StreamDelay:
    """The in-order model of a profile's tables (a file's, or the values a plan carries)."""
    target = _targets(source, data)
    p = stream_params(source, data)
    if factor != 1.0:
        p = replace(
            p,
            floor_s=p.floor_s * factor,
            standing_queue_s=p.standing_queue_s * factor,
            queue_mean_s=p.queue_mean_s * factor,
            stall_min_s=p.stall_min_s * factor,
            stall_max_s=p.stall_max_s * factor,
        )
    return StreamDelay(
        name=ref,
        params=p,
        loss_rate=target["loss_rate"],
        target_mean_s=target["mean_s"] * factor,
        target_sd_s=target["sd_s"] * factor,
        target_max_s=target["max_s"] * factor,
    )


def load_independent(ref: str) -> IndependentDelay:
    """``independent:<ref>``: the profile's roundtrip drawn independently per exchange."""
    source, data = read_profile(ref)
    return independent_model(ref, source, data)


def independent_model(ref: str, source: str, data: dict[str, Any]) -> IndependentDelay:
    """The independent model of a profile's tables (a file's, or the values a plan carries)."""
    target = _targets(source, data)
    ind = _table(source, data, "independent", _INDEPENDENT_KEYS, _INDEPENDENT_OPTIONAL)
    if ind["spike_prob"] >= 1:
        raise ConfigError(f"{source}: [independent].spike_prob must be < 1")
    if not target["floor_s"] <= ind["spike_min_s"] <= target["max_s"]:
        raise ConfigError(f"{source}: [independent].spike_min_s must lie in [floor_s, max_s]")
    try:
        m_b, s_b = fit_profile(
            mean_s=target["mean_s"],
            sd_s=target["sd_s"],
            max_s=target["max_s"],
            spike_prob=ind["spike_prob"],
            spike_min_s=ind["spike_min_s"],
            min_s=target["floor_s"],
        )
    except ValueError as err:
        raise ConfigError(f"{source}: [independent].spike_prob: {err}") from err
    return IndependentDelay(
        name=ref,
        min_s=target["floor_s"],
        body_mean_s=m_b,
        body_sd_s=s_b,
        spike_prob=ind["spike_prob"],
        spike_min_s=ind["spike_min_s"],
        max_s=target["max_s"],
        loss_rate=target["loss_rate"],
        target_mean_s=target["mean_s"],
        target_sd_s=target["sd_s"],
        correlation_time_s=ind["correlation_time_s"],
    )


def load_replay(ref: str) -> ReplayDelay:
    """The ``rtt_s`` (and ``lost``) columns of a run folder's or a file's ``link.parquet``."""
    import pyarrow.parquet as pq

    path = Path(ref)
    if path.is_dir():
        path = path / "link.parquet"
    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read a link table to replay: {err}") from err
    if "rtt_s" not in table.column_names:
        raise ConfigError(f"{path}: no column 'rtt_s' to replay")
    rtt = np.asarray(table.column("rtt_s").to_numpy(zero_copy_only=False), dtype=np.float64)
    if "lost" in table.column_names:
        lost = np.asarray(table.column("lost").to_numpy(zero_copy_only=False), dtype=bool)
    else:
        lost = np.zeros(len(rtt), dtype=bool)
    lost = lost | ~np.isfinite(rtt)
    if (rtt[~lost] > MAX_REPLAY_RTT_S).any():
        raise ConfigError(f"{path}: column 'rtt_s' has roundtrips over {MAX_REPLAY_RTT_S:g} s")
    rtt_ns = np.where(lost, 0, np.round(np.nan_to_num(rtt) * NS)).astype(np.int64)
    return replay_model(str(path), rtt_ns, lost, "column 'rtt_s'")


def replay_model(source: str, rtt_ns: np.ndarray, lost: np.ndarray, what: str) -> ReplayDelay:
    """A recorded series checked (a file's, or the roundtrips a plan carries)."""
    if len(rtt_ns) == 0 or lost.all():
        raise ConfigError(f"{source}: {what} has no roundtrip to replay")
    if (rtt_ns[~lost] < 0).any():
        raise ConfigError(f"{source}: {what} has negative roundtrips")
    if (rtt_ns[~lost] > MAX_REPLAY_RTT_S * NS).any():
        raise ConfigError(f"{source}: {what} has roundtrips over {MAX_REPLAY_RTT_S:g} s")
    return ReplayDelay(source=source, rtt_ns=rtt_ns, lost=lost)


def parse_link_spec(spec: str, where: str = "link") -> DelayModel:
    """The model named by a configuration's ``link`` field; ``where`` names it in errors."""
    kind, _, arg = spec.partition(":")
    kind = kind.strip()
    if kind == "none" and not arg:
        return NoDelay()
    if kind == "fixed":
        try:
            parts = [float(x) for x in arg.split(",")]
        except ValueError as err:
            raise ConfigError(f"{where} = {spec!r}: fixed needs seconds, e.g. fixed:0.2") from err
        if len(parts) not in (1, 2) or any(not math.isfinite(p) or p < 0 for p in parts):
            raise ConfigError(f"{where} = {spec!r}: fixed:<s> or fixed:<fwd s>,<back s>, ≥ 0")
        fwd, back = (parts[0], parts[0]) if len(parts) == 1 else (parts[0], parts[1])
        return FixedDelay(fwd, back, spec=spec)
    if kind == "profile" and arg:
        return load_profile(arg)
    if kind == "independent" and arg:
        return load_independent(arg)
    if kind == "replay" and arg:
        return load_replay(arg)
    raise ConfigError(
        f"{where} = {spec!r}: expected none, fixed:<s>, profile:<name>, independent:<name> "
        "or replay:<path>"
    )
