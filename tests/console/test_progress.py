"""Progress over many runs (``console.progress``): one line per run off a terminal, a bar
redrawn in place on one; and the study's rule for repeats that cannot differ."""

from __future__ import annotations

import io

import pytest

from console.progress import RunsProgress, left_text
from console.study import identical_repeats
from link.plan.configs import load_configurations
from sim.errors import ConfigError


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_one_line_per_run_off_a_terminal() -> None:
    out, clock = io.StringIO(), Clock()
    bar = RunsProgress(4, "sweep", stream=out, tty=False, clock=clock)
    clock.t += 10
    bar.done("A2-sweep-100ms none seed 0")
    bar.say("a warning")
    clock.t += 10
    bar.done("A2-sweep-200ms none seed 0")
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines == [
        "sweep: [1/4] A2-sweep-100ms none seed 0; about 30 s left",
        "sweep: a warning",
        "sweep: [2/4] A2-sweep-200ms none seed 0; about 20 s left",
    ]
    assert "\r" not in out.getvalue() and "\033" not in out.getvalue()


def test_a_bar_in_place_on_a_terminal() -> None:
    out, clock = io.StringIO(), Clock()
    bar = RunsProgress(2, "study", stream=out, tty=True, clock=clock)
    clock.t += 3
    bar.done("A1 (all tests): complete")
    bar.say("adding A1")
    bar.done("A2 (all tests): complete")
    bar.close()
    text = out.getvalue()
    assert text.count("\n") == 2  # the said line, and the end of the bar
    assert "\r\033[K" in text and "[############            ] 1/2 runs, about 3 s left" in text
    assert text.rstrip().endswith("2/2 runs, about 0 s left  A2 (all tests): complete")


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(None, "time left: ?"), (4.4, "about 4 s left"), (75, "about 1 min 15 s left")],
)
def test_time_left(seconds: float | None, text: str) -> None:
    assert left_text(seconds) == text


def test_repeats_that_cannot_differ(tmp_path) -> None:  # type: ignore[no-untyped-def]
    known = load_configurations(None)
    assert identical_repeats(known["A1"]) is not None  # direct, on the models
    assert "fixed:0.2" in str(identical_repeats(known["A2"]))
    for name in ("A3", "A4"):  # a profile: the seed draws the delays
        assert identical_repeats(known[name]) is None, name
    for name in ("B1", "B2", "B3"):  # the bench's measurement noise is seeded
        assert identical_repeats(known[name]) is None, name
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[I1]\nlocation = "same"\ndelay = "x"\nenvironment = "x"\ncoupling = "network"\n'
        'link = "independent:internet-cn-de"\ndrivetrain = "model"\ncriterion = "A1"\n'
        '[F1]\nlocation = "same"\ndelay = "x"\nenvironment = "x"\ncoupling = "network"\n'
        'link = "fixed:0.1,0.3"\ndrivetrain = "model"\ncriterion = "A1"\n'
    )
    mine = load_configurations(cfg)
    assert identical_repeats(mine["I1"]) is None
    assert identical_repeats(mine["F1"]) is not None


def test_a_study_rule_on_a_broken_link_is_one_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import replace

    a2 = load_configurations(None)["A2"]
    with pytest.raises(ConfigError) as err:
        identical_repeats(replace(a2, link="fixed:" + "9" * 5000))
    assert "\n" not in str(err.value)
