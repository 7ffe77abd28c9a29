"""The coach program: wiring, timing, the planner's modes, deadlines and complete runs."""

from __future__ import annotations

import importlib
import itertools

import pytest
from test_coach_support import ScriptedBackend, run

from replaykit.coach import PROGRAM_ID, ScenarioError, build_program, load_scenario
from replaykit.coach.fallback import fallback_policy
from replaykit.coach.outcome import Actuation, DeadlineMiss, Instruction, ModeChange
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
    backend = ScriptedBackend()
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

    p = build_program("lane_change", "beginner", ScriptedBackend())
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
    _, outcome, _, _ = run("stop_sign", "beginner", ScriptedBackend(replies, latency=msec(10)))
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
    _, outcome, writes, _ = run("stop_sign", "beginner", ScriptedBackend(replies, latency=msec(10)))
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
    _, outcome, _, _ = run("stop_sign", "beginner", ScriptedBackend(replies, latency=msec(10)))
    assert outcome.actuations == []
    assert outcome.modes[:2] == [
        ModeChange(T(1000), "monitoring", "actuation"),
        ModeChange(T(1100), "actuation", "monitoring"),
    ]


def test_speed_change_actuation_also_accepts_warning() -> None:
    # Find the first coach cycle with 50 < rd <= 60 (a gentle-braking or cruise zone).
    _, dry, _, _ = run("speed_change", "beginner", ScriptedBackend(["NONE|"] * 60))
    i = next(k for k, s in enumerate(dry.samples) if 50 < s.remaining <= 60)
    replies = ["NONE|"] * 60
    replies[i] = "ACTUATE|Brake now."
    replies[i + 1] = "WARNING|Keep slowing down."
    _, outcome, _, _ = run("speed_change", "beginner", ScriptedBackend(replies))
    sent = dry.samples[i + 1]
    expected = "GentleBraking" if sent.v > 16 else "Cruise"
    assert outcome.actuations == [Actuation(sent.tag, sent.tag.delay(msec(200)), expected)]


def test_lane_change_steers_rightmost_near_the_manoeuvre_point() -> None:
    _, dry, _, _ = run("lane_change", "beginner", ScriptedBackend(["NONE|"] * 60))
    i = next(k for k, s in enumerate(dry.samples) if 0 < s.remaining <= 25)
    replies = ["NONE|"] * 60
    replies[i] = replies[i + 1] = "ACTUATE|Steer right."
    _, outcome, _, _ = run("lane_change", "beginner", ScriptedBackend(replies))
    sent = dry.samples[i + 1].tag
    assert outcome.actuations == [Actuation(sent, sent.delay(msec(200)), "Rightmost")]
    arrival = next(s for s in outcome.samples if s.tag == sent.delay(msec(200)))
    assert arrival.steer == "Rightmost"


# ------------------------------------------------------------------------- deadlines


def test_late_reply_takes_the_handler_path_and_the_handler_stays_silent() -> None:
    # A 700 ms call at 500 ms against the 8B deadline of 250 ms, on virtual real time.
    replies: list[Reply | str | tuple[str, int]] = [("WARNING|Ease off the pedal.", msec(700))]
    _, outcome, writes, _ = run(
        "stop_sign", "beginner", ScriptedBackend(replies + ["NONE|"] * 200), fast=False
    )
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
        ScriptedBackend(["NONE|"] * 200, latency=msec(1)),
        fast=False,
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

    backend = ScriptedBackend(then=Reply("", latency_ns=msec(5), error="connection refused"))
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
    program, outcome, _, env = run(scenario, driver, ScriptedBackend(CYCLE * 100))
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
        "stop_sign", "beginner", ScriptedBackend(then=Reply("NONE|", latency_ns=msec(100)))
    )
    s = outcome.summary()
    assert s.passed and s.stopped and s.final_remaining == 0.0
    assert s.stop_offset == pytest.approx(-26.005, abs=1e-6)
    assert s.instructions == s.actuations == s.deadline_misses == 0
    assert s.time_outside == pytest.approx(9.8)


# ----------------------------------------------------------------- the authors' run

# The authors' logged run of the stop sign with Llama 3 8B and the beginner driver
# (src/logs/stop_sign_novice_8b.log): every LLM call as (logical ms, measured latency ms,
# token, printed distance, printed speed). Messages are left out: they are spoken but
# never change what the car does.
LOG_8B = (
    (500, 2128.4, "W", "98.98", "10.20"),
    (2400, 251.0, "W", "77.09", "12.46"),
    (2700, 240.0, "W", "73.36", "12.45"),
    (2900, 246.9, "W", "70.87", "12.47"),
    (3200, 242.0, "W", "67.13", "12.44"),
    (3400, 250.0, "W", "64.65", "12.42"),
    (3700, 253.2, "W", "60.93", "12.39"),
    (3900, 238.9, "W", "58.45", "12.37"),
    (4200, 248.2, "W", "54.75", "12.34"),
    (4400, 240.6, "W", "52.28", "12.32"),
    (4600, 235.8, "W", "49.82", "12.30"),
    (4900, 242.8, "W", "46.14", "12.27"),
    (5100, 203.6, "W", "43.69", "12.25"),
    (5300, 198.7, "W", "41.24", "12.23"),
    (5500, 206.2, "W", "38.80", "12.21"),
    (5700, 253.5, "W", "36.36", "12.19"),
    (6000, 244.7, "W", "32.71", "12.16"),
    (6200, 200.1, "W", "30.28", "12.14"),
    (6400, 197.9, "W", "27.85", "12.12"),
    (6600, 241.5, "A", "25.43", "12.12"),
    (6900, 243.8, "A", "21.88", "11.22"),
    (7100, 244.8, "A", "19.73", "10.31"),
    (7400, 242.8, "A", "16.82", "9.41"),
    (7600, 249.9, "A", "15.12", "8.50"),
    (7900, 202.7, "W", "12.93", "6.69"),
    (8100, 184.5, "A", "11.59", "6.69"),
    (8300, 251.0, "A", "10.25", "6.69"),
    (8500, 195.5, "A", "9.10", "5.78"),
    (8700, 240.1, "W", "8.12", "4.87"),
    (8900, 191.6, "A", "7.33", "3.96"),
    (9100, 199.5, "A", "6.54", "3.94"),
    (9300, 184.9, "A", "5.93", "3.03"),
    (9500, 193.1, "A", "5.51", "2.12"),
    (9700, 183.5, "A", "5.09", "2.10"),
    (9900, 185.9, "A", "4.85", "1.19"),
    (10100, 189.7, "A", "4.79", "0.28"),
    (10300, 265.3, "A", "4.79", "0.00"),
    (10500, 227.1, "A", "4.79", "0.00"),
    (10800, 234.5, "A", "4.79", "0.00"),
    (11000, 222.2, "A", "4.79", "0.00"),
    (11200, 219.0, "A", "4.79", "0.00"),
    (11400, 222.7, "A", "4.79", "0.00"),
    (11700, 229.0, "A", "4.79", "0.00"),
    (11900, 224.6, "A", "4.79", "0.00"),
    (12100, 227.2, "A", "4.79", "0.00"),
    (12400, 230.0, "A", "4.79", "0.00"),
    (12600, 218.6, "A", "4.79", "0.00"),
    (12800, 231.4, "A", "4.79", "0.00"),
    (13000, 231.0, "A", "4.79", "0.00"),
    (13400, 222.0, "A", "4.79", "0.00"),
)


def test_reproduces_the_authors_8b_stop_sign_run_to_every_printed_digit() -> None:
    tokens = {"N": "NONE|", "W": "WARNING|", "A": "ACTUATE|"}
    # The log's latencies time the LLM call alone; the LF runtime adds its own overhead per
    # reaction (its first tag already starts at physical 500.84 ms), which decides the tags
    # that land right at the deadline. 0.8 ms per call reproduces every call; 0 ms or
    # 1.2 ms shift a call by one tag and the car then stops 0.02 m away from the log.
    replies = [(tokens[tok], round((ms + 0.8) * 1e6)) for _, ms, tok, _, _ in LOG_8B]
    backend = ScriptedBackend(replies, then=Reply("NONE|", latency_ns=msec(200)))
    _, outcome, _, _ = run("stop_sign", "beginner", backend, fast=False)
    assert len(backend.requests) == len(LOG_8B)
    got = [
        (tag.time // msec(1), f"{r.values['rd']:.2f}", f"{r.values['v']:.2f}")
        for (tag, _), r in zip(outcome.latencies, backend.requests)
    ]
    assert got == [(t, rd, v) for t, _, _, rd, v in LOG_8B]
    final = outcome.samples[-1]
    assert (f"{final.remaining:.2f}", final.v) == ("4.79", 0.0)
