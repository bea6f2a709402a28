"""``execute_run`` for networked configurations (coupling = "network"): two node processes.

Options (``RunRequest.options``):

``endpoint``      a remote node's endpoint (``tcp/host:port`` or ``tls/host:port``); without it
                  both nodes run on this machine and the configuration's link is emulated
``router``        a Zenoh router's endpoint (``xilbench router``): all sessions go through it;
                  with ``remote`` the remote node is expected there too
``remote``        which module sits at the remote site, ``I`` or ``II`` (default ``II``)
``tls_root_ca``   CA certificate to trust for ``tls/`` endpoints (``tls_cert``/``tls_key``
                  for mutual TLS)
``appear_timeout_s``  how long to wait for a node to appear (default 20, remote 120)
``peer_timeout_s``    give up when a peer shows no progress for this long (default 10)
``model``         ``fcev`` (default) or ``toy`` (a trivial stand-in, for link tests)
``can_interface``, ``can_channel``, ``can_bitrate``  B1–B3: the bench's CAN adapter (the
                  ``--can-*`` flags of ``xilbench run``); without them Module II's node starts
                  the embedded software bench (a python-can-remote server on 127.0.0.1 and the
                  bench emulator, both stopped when the node closes the bench)

With a remote node in real time the real network is the link (no emulation); in accelerated
mode the configured link model is applied in simulated time in any case (the network then only
costs speed).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from link.configs import TestConfiguration
from link.controller import Controller, NodePlacement
from link.delay import parse_link_spec
from link.record import link_summary, now_iso, trace_check
from link.session import TlsOptions, check_endpoint
from link.setup import EXCHANGE_NS, RunSetup
from link.summary import health_summary, link_table
from link.wire import Role
from sim.errors import ConfigError, LinkError, RunAbortedError
from store import RunWriter

if TYPE_CHECKING:
    from link.run import RunObserver, RunRequest

OPTIONS = (
    "endpoint",
    "remote",
    "tls_root_ca",
    "tls_cert",
    "tls_key",
    "appear_timeout_s",
    "peer_timeout_s",
    "model",
    "router",
    "can_interface",
    "can_channel",
    "can_bitrate",
)
CAN_OPTIONS = ("can_interface", "can_channel", "can_bitrate")


def _float_option(opts: dict[str, str], key: str, default: float) -> float:
    if key not in opts:
        return default
    try:
        value = float(opts[key])
    except ValueError as err:
        raise ConfigError(f"option {key}={opts[key]!r}: expected seconds") from err
    if not value > 0:
        raise ConfigError(f"option {key}={opts[key]!r}: must be > 0")
    return value


def _can_options(cfg: TestConfiguration, opts: dict[str, str]) -> dict[str, Any]:
    """RunSetup's CAN fields from the options (checked as ``xilbench run`` flags)."""
    from hw.bus import spec_from_options

    given = [k for k in CAN_OPTIONS if k in opts]
    if given and cfg.drivetrain != "bench":
        raise ConfigError(
            f"configuration {cfg.name} has no bench (drivetrain {cfg.drivetrain!r}): "
            f"--{given[0].replace('_', '-')} does not apply"
        )
    bitrate = None
    if "can_bitrate" in opts:
        try:
            bitrate = int(opts["can_bitrate"])
        except ValueError as err:
            raise ConfigError(f"--can-bitrate {opts['can_bitrate']!r}: expected bit/s") from err
    where = f"xilbench run {cfg.name}"
    spec_from_options(opts.get("can_interface"), opts.get("can_channel"), bitrate, where=where)
    return {
        "can_interface": opts.get("can_interface"),
        "can_channel": opts.get("can_channel"),
        "can_bitrate": bitrate,
    }


def placement_from_options(opts: dict[str, str]) -> NodePlacement:
    unknown = sorted(set(opts) - set(OPTIONS))
    if unknown:
        raise ConfigError(f"unknown option {unknown[0]!r}; known: {', '.join(OPTIONS)}")
    tls = None
    if any(k in opts for k in ("tls_root_ca", "tls_cert", "tls_key")):
        tls = TlsOptions(
            root_ca=Path(opts["tls_root_ca"]) if "tls_root_ca" in opts else None,
            certificate=Path(opts["tls_cert"]) if "tls_cert" in opts else None,
            private_key=Path(opts["tls_key"]) if "tls_key" in opts else None,
            mutual="tls_cert" in opts,
        )
        tls.check()
    endpoint = opts.get("endpoint")
    router = opts.get("router")
    if endpoint is not None and router is not None:
        raise ConfigError("options endpoint and router exclude each other")
    for ep in (endpoint, router):
        if ep is not None:
            check_endpoint(ep)
    remote_role = None
    if endpoint is not None or "remote" in opts:
        name = opts.get("remote", "II")
        if name not in ("I", "II"):
            raise ConfigError(f"option remote={name!r}: expected I or II")
        if endpoint is None and router is None:
            raise ConfigError("option remote needs option endpoint or router")
        remote_role = Role[name]
    default_appear = 120.0 if remote_role else 20.0
    return NodePlacement(
        remote_role=remote_role,
        remote_endpoint=endpoint,
        router=router,
        tls=tls,
        appear_timeout_s=_float_option(opts, "appear_timeout_s", default_appear),
    )


def _report_bench(bench: dict[str, Any], observer: RunObserver) -> None:
    """Bench faults, CAN errors and missed frames of the run, told to the operator."""
    if bench.get("faults_seen"):
        observer.on_event("error", f"MiniHiL bench reported faults: {bench.get('fault_text')}")
    for text in bench.get("errors", [])[:3]:
        observer.on_event("error", f"MiniHiL CAN bus: {text}")
    missed = int(bench.get("missed_frames", 0) or 0)
    rejected = int(bench.get("rejected_frames", 0) or 0)
    if missed or rejected:
        observer.on_event(
            "warning", f"MiniHiL bench: {missed} status frames missed, {rejected} rejected"
        )
    status = bench.get("status", {})
    rates = ", ".join(
        f"{name} {info.get('rate_hz', 0):.0f}/{info.get('nominal_hz', 0):.0f} Hz"
        for name, info in status.items()
    )
    observer.on_event("info", f"MiniHiL bench frame rates (measured/nominal): {rates}")


def run_network(
    request: RunRequest,
    cfg: TestConfiguration,
    observer: RunObserver,
    stop: threading.Event,
    *,
    writer: RunWriter,
    meta: dict[str, Any],
    duration_s: float,
) -> Path:
    """Run ``cfg`` with two node processes; returns the committed run folder.

    Like the direct run: an aborted run is committed with its reason and all data received
    up to the fault, then ``RunAbortedError`` carries the folder. A run that never started
    (a node did not appear) leaves no folder and raises ``LinkError``.
    """
    from link.run import SampleBatch

    opts = dict(request.options)
    try:
        placement = placement_from_options(opts)
        model = opts.get("model", "fcev")
        if model not in ("fcev", "toy"):
            raise ConfigError(f"option model={model!r}: expected fcev or toy")
        can = _can_options(cfg, opts)
        parse_link_spec(cfg.link, where=f"configuration {cfg.name}: link")
        peer_timeout = _float_option(opts, "peer_timeout_s", 10.0)
    except ConfigError:
        writer.discard()
        raise
    n = round(duration_s * 1e9 / EXCHANGE_NS) + 1
    remote = placement.remote_role is not None
    run_id = writer.run_id
    setup = RunSetup(
        run_id=run_id,
        mode=request.mode,
        n_exchanges=n,
        link=cfg.link,
        emulate=not (remote and request.mode == "realtime"),
        seed=request.seed,
        model=model,  # type: ignore[arg-type]
        preset=request.preset,
        cycle=request.cycle,
        peer_timeout_s=peer_timeout,
        drivetrain=cfg.drivetrain,
        **can,
        # A local Module II node logs the bench's CAN traffic next to the run's data.
        can_log=str(writer.dir / "can.blf")
        if cfg.drivetrain == "bench" and placement.remote_role != Role.II
        else None,
    )
    observer.on_start(run_id, writer.dir, duration_s)
    observer.on_event("info", f"run {run_id}: {cfg.name} over two nodes, {duration_s:g} s")
    if cfg.location == "two-sites" and not remote:
        observer.on_event(
            "info",
            f"{cfg.name} puts the modules at two sites; no remote node given "
            f"(--option endpoint=...), so both run here with the link emulated ({cfg.link})",
        )

    def on_signals(time_s: np.ndarray, cols: dict[str, np.ndarray]) -> None:
        observer.on_samples(SampleBatch(time_s=time_s, columns=cols))

    ctl = Controller(
        setup,
        placement,
        writer.dir,
        stop=stop,
        on_signals=on_signals,
        on_event=observer.on_event,  # type: ignore[arg-type]
    )
    try:
        result = ctl.run()
    except LinkError:
        observer.on_finish("failed", None)
        writer.discard()
        raise
    status, reason = result.status, result.reason
    bench = result.nodes.get("II", {}).pop("bench", None)
    result.nodes.get("II", {}).pop("aborted", None)
    if bench is not None:
        _report_bench(bench, observer)
    if status != "complete" and stop.is_set() and reason == "stopped by the operator":
        reason = getattr(stop, "reason", reason)
    packets = int(result.nodes.get("I", {}).get("steps", len(result.signals)))
    link = link_table(result.link, packets)
    signals = result.signals
    if not signals.empty:
        # The roundtrip of the demand sent at each exchange, as A1's rtt_s column.
        signals["rtt_s"] = link["rtt_s"].reindex(range(len(signals))).to_numpy()
    writer.write_table("signals", signals)
    writer.write_table("link", link)
    writer.write_table("health", result.health)
    simulated = float(signals["time_s"].iloc[-1]) if len(signals) else 0.0
    bad = result.bad_messages + sum(int(v.get("bad_messages", 0)) for v in result.nodes.values())
    meta.update(
        status=status,
        reason=reason,
        ended_at=now_iso(),
        samples=len(signals),
        simulated_s=simulated,
        wall_time_s=result.wall_s,
        realtime_factor=simulated / result.wall_s if result.wall_s > 0 else None,
        link={
            "model": cfg.link if setup.emulate else "real network",
            **link_summary(link),
            "bad_messages": bad,
        },
        health=health_summary(result.health),
        sites=[
            {
                "module": role,
                "site": "remote"
                if placement.remote_role and placement.remote_role.name == role
                else "local",
                "endpoint": placement.remote_endpoint
                if placement.remote_role and placement.remote_role.name == role
                else None,
                **info,
            }
            for role, info in result.nodes.items()
        ],
    )
    if cfg.drivetrain == "bench":
        meta["bench"] = bench
    if len(signals) and "vehicle_speed_ref_mps" in signals and "vehicle_speed_mps" in signals:
        meta["wltp"] = trace_check(signals.dropna()).as_dict()
    observer.on_event(
        "info" if status == "complete" else "error",
        f"run {status}" + (f": {reason}" if reason else ""),
    )
    observer.on_finish(status, reason)
    writer.write_meta(meta)
    path = writer.commit()
    if status != "complete":
        raise RunAbortedError(f"run {run_id} aborted: {reason}; data kept in {path}", path)
    return path
