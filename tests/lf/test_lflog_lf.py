"""The authors' programs (f91efde) fed the journals imported from their nine logged runs.

``replay import lf-log`` turns each log (agentic-driving-coach 89106a6 ``src/logs/``) into a
trace of the built-in coach that reproduces every logged distance and speed. Fed that
journal (the logged clock readings and replies at their tags, the driver file of the run,
the run's deadline), the unmodified LF programs produce the same velocity and distance at
every tag, so they reproduce the logged values too; all but one run: SpeedChanging.lf at
f91efde brakes hard above 11.5 m/s near the sign, where the program that produced the 8B
speed log (and replaykit's coach, which reproduces it) brakes hard only above 12 m/s.
"""

from __future__ import annotations

import contextlib
import io
import os
import tomllib

import pytest

from replaykit.importers.lflog import import_log
from replaykit.replay.verify import verify

from .coach_support import feed_imported, read, series

BASE = os.path.join(os.path.dirname(__file__), "..", "data", "agentic-driving-coach")
RUNS = tomllib.load(open(os.path.join(BASE, "runs.toml"), "rb"))["run"]  # noqa: SIM115

ACT = {
    "stop_sign": "adc.a.act",
    "speed_change": "adc.Agent.expInp",
    "lane_change": "adc.Agent.extInp",
}


@pytest.mark.parametrize("run", RUNS, ids=[os.path.basename(r["log"]) for r in RUNS])
def test_logged_run(run: dict[str, str], tmp_path: object) -> None:
    imported = os.path.join(str(tmp_path), "coach.mcap")
    with contextlib.redirect_stdout(io.StringIO()):
        comparison, _ = import_log(
            os.path.join(BASE, run["log"]),
            run["scenario"],
            os.path.join(BASE, run["driver"]),
            imported,
            model=run["model"],
        )
        coach = read(imported)
        feed_imported(run["scenario"], coach, os.path.join(str(tmp_path), "lf.mcap"))
    assert comparison.reproduced
    assert verify(os.path.join(str(tmp_path), "lf.mcap")).identical
    lf = read(os.path.join(str(tmp_path), "lf.mcap"))
    name = lf.manifest.config["main"]
    velocity = series(coach, "main.car.velocity")
    lf_velocity = series(lf, f"{name}.c.v")
    distance = series(coach, "main.environment.displacement")
    lf_distance = series(lf, f"{name}.en.s")
    act, lf_act = (
        series(coach, "main.coach.planner.act"),
        series(lf, f"{name}.{ACT[run['scenario']]}"),
    )
    if run["log"].endswith("speed_change_novice_8b.log"):
        first = min(k for k in velocity if velocity[k] != lf_velocity.get(k))
        assert first == (6_000_000_000, 0)
        # The command sent at 5.8 s (v between 11.5 and 12 m/s, 25 m or less to go).
        assert (act[(5_800_000_000, 0)], lf_act[(5_800_000_000, 0)]) == (
            "GentleBraking",
            "EmergencyBraking",
        )
        assert {k: v for k, v in lf_velocity.items() if k < first} == {
            k: v for k, v in velocity.items() if k < first
        }
        return
    assert lf_velocity == velocity
    assert lf_distance == distance
    assert lf_act == act
    assert lf.summary is not None and coach.summary is not None
    assert lf.summary.deadline_misses == coach.summary.deadline_misses
