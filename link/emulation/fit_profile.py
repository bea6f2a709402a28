"""``python -m link.emulation.fit_profile NAME|FILE``: fit a profile's in-order stream to its
targets.

Solves ``[stream].standing_queue_s`` and ``queue_mean_s`` so that the roundtrip measured from
the echoes has ``[profile].mean_s`` and ``sd_s`` on average over full-cycle draws (the other
``[stream]`` numbers are the profile's physical choices), then prints the two values for the
file and what they give per seed: mean, sd, max and min against the targets.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from link.emulation.delay_spec import load_profile
from link.emulation.stream import FIT_SEEDS, fit_stream, measured_roundtrip_s


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m link.emulation.fit_profile", description=__doc__)
    p.add_argument("profile", help="a shipped profile's name or a .toml path")
    p.add_argument("--packets", type=int, default=180_001, help="packets per draw (full cycle)")
    p.add_argument("--check", action="store_true", help="only print what the file's values give")
    args = p.parse_args(argv)
    model = load_profile(args.profile)
    params = model.params
    if not args.check:
        params = fit_stream(
            params, mean_s=model.target_mean_s, sd_s=model.target_sd_s, n=args.packets
        )
        print(f"standing_queue_s = {params.standing_queue_s:.4f}")
        print(f"queue_mean_s = {params.queue_mean_s:.4f}")
        params = replace(
            params,
            standing_queue_s=round(params.standing_queue_s, 4),
            queue_mean_s=round(params.queue_mean_s, 4),
        )
    target = (model.target_mean_s, model.target_sd_s, model.target_max_s)
    print(f"{'seed':>6} {'mean':>8} {'sd':>8} {'max':>8} {'min':>8}")
    print(f"{'target':>6} {target[0]:8.4f} {target[1]:8.4f} {target[2]:8.3f}")
    rows = []
    for seed in (*FIT_SEEDS, 0, 1, 2):
        r = measured_roundtrip_s(params, args.packets, seed)
        rows.append((r.mean(), r.std(ddof=1), r.max()))
        print(f"{seed:>6} {r.mean():8.4f} {r.std(ddof=1):8.4f} {r.max():8.3f} {r.min():8.3f}")
    med = np.median(np.array(rows), axis=0)
    print(f"{'median':>6} {med[0]:8.4f} {med[1]:8.4f} {med[2]:8.3f}")
    print(
        "ratio  "
        + " ".join(f"{m / t:8.3f}" for m, t in zip(med, target, strict=True))
        + "  (median / target)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
