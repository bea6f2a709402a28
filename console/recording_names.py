"""The names every xilbench recording shares: the application id and the timeline.

Apart from ``console.recording`` so that writing a comparison's recording does not import the
run machinery (the models, numba) that recording a run needs.
"""

from __future__ import annotations

TIMELINE = "sim_time"
APP_ID = "xilbench"
