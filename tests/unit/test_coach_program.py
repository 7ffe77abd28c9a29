"""The coach program: wiring, timing, the planner's modes, deadlines and complete runs."""

from __future__ import annotations

import importlib
import itertools
from pathlib import Path

import pytest
from test_coach_support import llm_script, run

from replaykit.coach import PROGRAM_ID, ScenarioError, build_program, load_scenario
from replaykit.coach.fallback import fallback_policy
from replaykit.coach.outcome import Actuation, DeadlineMiss, Instruction, ModeChange
from replaykit.importers.lflog import parse_log, run_config, simulate
from replaykit.llm.protocol import Reply
from replaykit.reactor import msec
from replaykit.reactor.tag import Tag


def T(ms: int) -> Tag:  # a tag at ms milliseconds, microstep 0
    return Tag(msec(ms), 0)


def verbal(token: str, text: str) -> str:
    return f"[VERBAL] {token} | {text}"


# ------------------------------------------------------------------------ entry point


def test_program_id_names_build_program() -> None:
    module, name = PROGRAM_ID.split(":")
    assert getattr(importlib.import_module(module), name) is build_program


def test_build_program_models_and_deadlines() -> None:
    backend = None  # building needs no backend; only a live run calls one
    p = build_program("stop_sign", "beginner", backend)
    assert (p.name, p.model, p.deadline) == ("main", "llama3-8b", msec(250))
    assert p.coach.llm.model == "llama3:8b"
    assert build_program("stop_sign", "beginner", backend, model="llama3-70b").deadline == msec(613)
    assert build_program("stop_sign", "beginner", backend, model="llama3.2-1b").deadline == msec(
        186
    )
    custom = build_program("stop_sign", "beginner", backend, deadline_ns=5, model="mistral:7b")
    assert (custom.deadline, custom.coach.llm.model) == (5, "mistral:7b")
    with pytest.raises(ScenarioError, match="no model 'gpt'"):
        build_program("stop_sign", "beginner", backend, model="gpt")
    with pytest.raises(ScenarioError, match="no profile 'expert'"):
        build_program(load_scenario("stop_sign"), "expert", backend)


def test_topology_and_reaction_order() -> None:
    from replaykit.reactor import Environment, SimulatedClock

    p = build_program("lane_change", "beginner", None)
    env = Environment(p, clock=SimulatedClock(), timeout=p.timeout)
    order = [r.fqn for r in env.reactions]
    assert order.index("main.car.update") < order.index("main.environment.update")
    assert order.index("main.environment.update") < order.index("main.coach.llm.infer")
    assert order.index("main.coach.llm.infer") < order.index("main.coach.planner.on_monitoring")
    assert order.index("main.coach.planner.on_monitoring") < order.index("main.driver.drive")
    assert p.driver.accelerator._delayed == [(msec(500), p.car.accelerator)]
    assert p.coach.act._delayed == [(msec(200), p.car.actuate)]
    assert p.coach.planner.act._fanout == [p.coach.act]
    fanout = {p.environment.v, p.coach.v, p.coach.llm.v, p.coach.planner.v}
    assert set(p.car.velocity._fanout) == fanout


# --------------------------------------------------------------------------- planner


def test_warnings_are_throttled_to_one_per_second() -> None:
    replies = ["NONE|"] * 30
    replies[0] = "WARNING|Ease off the pedal."  # 500 ms: spoken
    replies[5] = "WARNING|Lift your foot."  # 1000 ms: 0.5 s later, not spoken
    replies[10] = "WARNING|Brake a little."  # 1500 ms: 1 s after the last, spoken
    replies[20] = "WARNING|Brake a little."  # 2500 ms: allowed, but not new
    _, outcome, _, _ = run("stop_sign", "beginner", llm_script(replies, latency=msec(10)))
    assert outcome.instructions == [
        Instruction(T(500), verbal("WARNING", "Ease off the pedal.")),
        Instruction(T(1500), verbal("WARNING", "Brake a little.")),
    ]
    # WARNING switches to warning mode even when throttled; NONE switches back.
    assert [(m.tag, m.new) for m in outcome.modes[:4]] == [
        (T(500), "warning"),
        (T(600), "monitoring"),
        (T(1000), "warning"),
        (T(1100), "monitoring"),
    ]


def test_actuation_one_coach_cycle_after_actuate_and_200_ms_before_the_car() -> None:
    replies = ["NONE|"] * 30
    replies[5] = "ACTUATE|Brake hard now."  # 1000 ms
    replies[6] = "ACTUATE|Brake hard now."  # 1100 ms: still ACTUATE, so the command goes
    _, outcome, writes, _ = run("stop_sign", "beginner", llm_script(replies, latency=msec(10)))
    assert outcome.instructions == [
        Instruction(T(1000), verbal("ACTUATE", "Brake hard now.")),
        Instruction(T(1100), verbal("ACTUATE", "Sent EmergencyBraking")),
    ]
    assert outcome.actuations == [Actuation(T(1100), T(1300), "EmergencyBraking")]
    assert writes.of("main.car.actuate") == []  # delayed connections are not reaction writes
    assert outcome.modes[:2] == [
        ModeChange(T(1000), "monitoring", "actuation"),
        ModeChange(T(1100), "actuation", "monitoring"),
    ]
    v = {s.tag: s.v for s in outcome.samples}
    assert v[T(1300)] == pytest.approx(v[T(1200)] - 0.9)  # emergency braking, this tag only
    assert v[T(1400)] == pytest.approx(v[T(1300)] + 0.2)  # the driver's own pedal again
    assert sum(1 for s in outcome.samples if s.tag == T(1300)) == 1


def test_actuation_is_cancelled_when_the_next_token_is_not_actuate() -> None:
    replies = ["NONE|"] * 30
    replies[5] = "ACTUATE|Brake hard now."
    _, outcome, _, _ = run("stop_sign", "beginner", llm_script(replies, latency=msec(10)))
    assert outcome.actuations == []
    assert outcome.modes[:2] == [
        ModeChange(T(1000), "monitoring", "actuation"),
        ModeChange(T(1100), "actuation", "monitoring"),
    ]


def test_speed_change_actuation_also_accepts_warning() -> None:
    # Find the first coach cycle with 50 < rd <= 60 (a gentle-braking or cruise zone).
    _, dry, _, _ = run("speed_change", "beginner", llm_script(["NONE|"] * 60))
    i = next(k for k, s in enumerate(dry.samples) if 50 < s.remaining <= 60)
    replies = ["NONE|"] * 60
    replies[i] = "ACTUATE|Brake now."
    replies[i + 1] = "WARNING|Keep slowing down."
    _, outcome, _, _ = run("speed_change", "beginner", llm_script(replies))
    sent = dry.samples[i + 1]
    expected = "GentleBraking" if sent.v > 16 else "Cruise"
    assert outcome.actuations == [Actuation(sent.tag, sent.tag.delay(msec(200)), expected)]


def test_lane_change_steers_rightmost_near_the_manoeuvre_point() -> None:
    _, dry, _, _ = run("lane_change", "beginner", llm_script(["NONE|"] * 60))
    i = next(k for k, s in enumerate(dry.samples) if 0 < s.remaining <= 25)
    replies = ["NONE|"] * 60
    replies[i] = replies[i + 1] = "ACTUATE|Steer right."
    _, outcome, _, _ = run("lane_change", "beginner", llm_script(replies))
    sent = dry.samples[i + 1].tag
    assert outcome.actuations == [Actuation(sent, sent.delay(msec(200)), "Rightmost")]
    arrival = next(s for s in outcome.samples if s.tag == sent.delay(msec(200)))
    assert arrival.steer == "Rightmost"


# ------------------------------------------------------------------------- deadlines


def test_late_reply_takes_the_handler_path_and_the_handler_stays_silent() -> None:
    # A 700 ms call at 500 ms against the 8B deadline of 250 ms, on virtual real time.
    replies: list[Reply | str | tuple[str, int]] = [("WARNING|Ease off the pedal.", msec(700))]
    _, outcome, writes, _ = run("stop_sign", "beginner", llm_script(replies + ["NONE|"] * 200))
    assert outcome.misses[:5] == [
        DeadlineMiss(T(500), msec(700), "check"),
        DeadlineMiss(T(600), msec(600), "start"),
        DeadlineMiss(T(700), msec(500), "start"),
        DeadlineMiss(T(800), msec(400), "start"),
        DeadlineMiss(T(900), msec(300), "start"),
    ]
    assert all(m.tag > T(900) or m in outcome.misses[:5] for m in outcome.misses)
    assert writes.handlers[:5] == [(T(t), "main.coach.llm.infer") for t in range(500, 1000, 100)]
    control = writes.of("main.coach.llm.control")
    # 500 ms: the handler's fallback, then the body overwrites it with the late reply.
    assert control[:2] == [(T(500), "NONE"), (T(500), "WARNING")]
    # 600-900 ms: the handler would repeat NONE, so it emits nothing at all.
    assert not [t for t, _ in control if T(600) <= t <= T(900)]
    assert control[2] == (T(1000), "NONE")
    assert [t for t, _ in outcome.latencies[:2]] == [T(500), T(1000)]
    # The late reply still reached the driver: the body's output overwrote the handler's.
    assert outcome.instructions[0] == Instruction(T(500), verbal("WARNING", "Ease off the pedal."))


def test_handler_speaks_only_when_its_answer_changes() -> None:
    # Deadline 1 ns: every call overruns, so the handler runs mid-body at every coach cycle
    # (a zero deadline, as in LF, would be missed at the start already).
    program, outcome, writes, _ = run(
        "stop_sign",
        "beginner",
        llm_script(["NONE|"] * 200, latency=msec(1)),
        deadline_ns=1,
    )
    rules = program.scenario.fallback
    control = writes.of("main.coach.llm.control")
    per_tag: dict[Tag, int] = {}
    for t, _ in control:
        per_tag[t] = per_tag.get(t, 0) + 1
    last = ("", "")
    emitted = []
    for s in outcome.samples:
        if s.remaining <= 0:
            break
        answer = fallback_policy(rules, s.remaining, s.v)
        assert per_tag[s.tag] == (2 if answer != last else 1), s.tag
        if answer != last:
            emitted.append((s.tag, answer[0]))
            last = answer
    assert [tok for _, tok in emitted][:3] == ["NONE", "WARNING", "NONE"]
    assert len(emitted) >= 4 and all(m.where == "check" for m in outcome.misses)


def test_error_reply_takes_the_fallback() -> None:
    from replaykit.coach.fallback import fallback_policy

    backend = llm_script(then=Reply("", latency_ns=msec(5), error="connection refused"))
    program, outcome, writes, _ = run("stop_sign", "advanced", backend)
    controls = writes.of("main.coach.llm.control")
    # Every call failed, so every output is the fallback's, and it never repeats itself.
    assert controls[0] == (T(500), "NONE")
    assert all(a[1] != b[1] for a, b in itertools.pairwise(controls))
    velocity = dict(writes.of("main.car.velocity"))
    remaining = dict(writes.of("main.environment.displacement"))
    for tag, token in controls:
        expected = fallback_policy(program.scenario.fallback, remaining[tag], velocity[tag])
        assert token == expected[0], tag
    assert outcome.latencies[0] == (T(500), msec(5))
    assert len(outcome.samples) == 102


# --------------------------------------------------------------------- complete runs

CYCLE = ["NONE|", "WARNING|Ease off the pedal.", "ACTUATE|Brake now.", "ACTUATE|Brake now."]


@pytest.mark.parametrize("scenario", ["stop_sign", "speed_change", "lane_change"])
@pytest.mark.parametrize("driver", ["beginner", "intermediate", "advanced"])
def test_every_scenario_and_profile_runs_to_completion(scenario: str, driver: str) -> None:
    program, outcome, _, env = run(scenario, driver, llm_script(CYCLE * 100))
    ticks = len(program.scenario.driver(driver).actions)
    assert env.tag == Tag(program.timeout, 0)
    assert program.driver.index == ticks
    driven = {T(500 + 100 * k) for k in range(ticks)}
    arrivals = {a.arrives for a in outcome.actuations}
    assert {s.tag for s in outcome.samples} == driven | arrivals
    assert all(a.arrives == a.sent.delay(msec(200)) for a in outcome.actuations)
    assert max(s.tag for s in outcome.samples) < Tag(program.timeout - msec(500), 0)
    summary = outcome.summary()
    assert summary.steps == len(outcome.samples)
    assert summary.actuations == len(outcome.actuations)
    # Speed change commands only apply in its two zones, which short scripts never reach.
    assert summary.actuations > 0 or (scenario == "speed_change" and driver != "beginner")
    assert summary.instructions > 0 and summary.deadline_misses == 0
    assert summary.latency_median_ms == 100.0
    if program.scenario.lane:
        assert all(s.steer is not None and s.head is not None for s in outcome.samples)
    else:
        assert all(s.steer is None and s.head is None for s in outcome.samples)


def test_none_only_stop_sign_beginner_runs_past_the_sign() -> None:
    _, outcome, _, _ = run(
        "stop_sign", "beginner", llm_script(then=Reply("NONE|", latency_ns=msec(100)))
    )
    s = outcome.summary()
    assert s.passed and s.stopped and s.final_remaining == 0.0
    assert s.stop_offset == pytest.approx(-26.005, abs=1e-6)
    assert s.instructions == s.actuations == s.deadline_misses == 0
    assert s.time_outside == pytest.approx(9.8)


# ----------------------------------------------------------------- the authors' run

AUTHORS_LOGS = Path(__file__).resolve().parents[1] / "data/agentic-driving-coach/89106a6/logs"


def test_the_authors_8b_run_on_its_latencies_alone_needs_a_constant_fitted_to_it() -> None:
    # The simulated clock charges physical time only to calls. The authors' LF runtime also
    # spends time of its own between calls (0.04-3.2 ms in their logs), which decides the
    # tags that land right at a deadline. Added to every logged latency, 0.8 ms reproduces
    # this run (every printed distance and speed, every call and [DEADLINE] at its tag);
    # 0.6 ms and 1.0 ms do not. Such a constant is fitted to one run: the windows are 1B
    # 0.41-0.60 ms, 8B 0.70-0.84, intermediate 8B 0.89 only, intermediate 70B 1.15-1.36
    # (tools/clock_constant.py), so none fits all nine logged runs. The faithful path takes
    # the log's own physical times as the clock readings, with no constant (`replay import
    # lf-log`, tests/integration/test_import_lflog.py).
    log = parse_log(str(AUTHORS_LOGS / "stop_sign_novice_8b.log"))
    cfg = run_config("stop_sign", "beginner", "llama3-8b")
    fitted = simulate(log, cfg, 800_000)
    assert fitted.reproduced, fitted.mismatches
    assert (fitted.blocks, fitted.calls_matched, fitted.deadlines_matched) == (55, 50, 5)
    for overhead in (600_000, 1_000_000):
        assert not simulate(log, cfg, overhead).reproduced
