"""Delay models: spec syntax, fixed, Table 9 profiles, replay, and errors naming file and key."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from link.delay import FixedDelay, NoDelay, load_profile, parse_link_spec
from sim.errors import ConfigError

# Table 9 of Niu et al. 2018: (mean, sd, max) of the roundtrip [s].
TABLE9 = {
    "campus-ethernet": (0.3524, 0.2630, 4.60),
    "internet-cn-de": (0.5205, 0.2513, 4.42),
    "internet-cn-de-bench": (0.5330, 0.2571, 5.04),
}


def test_none_and_fixed() -> None:
    assert isinstance(parse_link_spec("none"), NoDelay)
    d = parse_link_spec("fixed:0.2").draw(180_001, seed=1)
    assert isinstance(parse_link_spec("fixed:0.2"), FixedDelay)
    assert (d.forward_ns == 200_000_000).all() and (d.backward_ns == 200_000_000).all()
    assert np.all(d.roundtrip_s == 0.4)
    a = parse_link_spec("fixed:0.1,0.3").draw(3, 0)
    assert a.forward_ns.tolist() == [100_000_000] * 3 and a.backward_ns[0] == 300_000_000


@pytest.mark.parametrize("name", sorted(TABLE9))
def test_shipped_profiles_reproduce_table_9(name: str) -> None:
    mean, sd, peak = TABLE9[name]
    rtt = load_profile(name).draw(180_001, seed=3).roundtrip_s
    assert rtt.mean() == pytest.approx(mean, rel=0.03)
    assert rtt.std() == pytest.approx(sd, rel=0.05)
    assert rtt.min() >= 0.0 and rtt.max() <= peak
    assert rtt.max() > 0.6 * peak  # the rare long spikes are there


def test_draws_are_seeded() -> None:
    m = parse_link_spec("profile:internet-cn-de")
    a, b, c = m.draw(1000, 5), m.draw(1000, 5), m.draw(1000, 6)
    assert np.array_equal(a.forward_ns, b.forward_ns)
    assert not np.array_equal(a.forward_ns, c.forward_ns)
    assert np.array_equal(a.forward_ns + a.backward_ns, np.round(a.roundtrip_s * 1e9))


def test_replay_of_a_link_table(tmp_path: Path) -> None:
    rtt = np.array([0.1, 0.25, np.nan, 0.4])
    pd.DataFrame({"seq": range(4), "rtt_s": rtt, "lost": [False, False, True, False]}).to_parquet(
        tmp_path / "link.parquet"
    )
    d = parse_link_spec(f"replay:{tmp_path}").draw(6, seed=0)
    assert d.lost_forward.tolist() == [False, False, True, False, False, False]
    got = d.roundtrip_s
    assert got[[0, 1, 3, 4, 5]].tolist() == pytest.approx([0.1, 0.25, 0.4, 0.1, 0.25])


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[profile]\nmean_s = 0.3\n", "missing key 'description'"),
        ("nonsense = = 1", "bad.toml"),
        ("x = 1\n", r"missing table \[profile\]"),
    ],
)
def test_bad_profile_files_name_file_and_key(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        parse_link_spec(f"profile:{path}")


def test_bad_profile_values(tmp_path: Path) -> None:
    good = (Path(__file__).parents[2] / "link/profiles/campus-ethernet.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(good.replace("loss_rate = 0.0", "loss_rate = 1.5"))
    with pytest.raises(ConfigError, match=r"p.toml: \[profile\].loss_rate"):
        parse_link_spec(f"profile:{path}")
    path.write_text(good.replace("sd_s = 0.2630", 'sd_s = "x"'))
    with pytest.raises(ConfigError, match=r"\[profile\].sd_s"):
        parse_link_spec(f"profile:{path}")


@pytest.mark.parametrize(
    "spec", ["fixed", "fixed:-1", "fixed:a", "profile:nope", "replay:/no/such", "udp", "none:1"]
)
def test_bad_specs(spec: str) -> None:
    with pytest.raises(ConfigError):
        parse_link_spec(spec, where="configs.toml [X].link")


def test_correlated_profile_keeps_the_distribution_and_reorders_less(tmp_path: Path) -> None:
    from link.schedule import newest_usable, usable_from

    good = (Path(__file__).parents[2] / "link/profiles/internet-cn-de.toml").read_text()
    path = tmp_path / "slow.toml"
    path.write_text(good + "correlation_time_s = 2.0\n")
    slow, fast = parse_link_spec(f"profile:{path}"), parse_link_spec("profile:internet-cn-de")
    used = {}
    for name, model in (("slow", slow), ("fast", fast)):
        d = model.draw(180_001, seed=1)
        assert d.roundtrip_s.mean() == pytest.approx(0.5205, rel=0.05)
        assert d.roundtrip_s.std() == pytest.approx(0.2513, rel=0.05)
        need = newest_usable(usable_from(d.forward_ns), d.lost_forward, 180_001)
        used[name] = len(np.unique(need[need >= 0]))
    assert used["slow"] > 2 * used["fast"]
