"""The plant: acceleration table, velocity and distance updates (REFERENCE.md section 2)."""

from __future__ import annotations

import itertools

import pytest
from test_coach_support import llm_script, run

from replaykit.coach.plant import Road, acceleration, apply_command, next_velocity
from replaykit.reactor import msec
from replaykit.reactor.tag import Tag


@pytest.mark.parametrize(
    ("accelerator", "brake", "a"),
    [
        (None, "GentleBraking", -3.0),
        (None, "EmergencyBraking", -9.0),
        ("Coasting", None, -0.1),
        ("Cruise", None, 0.1),
        ("NormalAcceleration", None, 2.0),
        ("StrongAcceleration", None, 4.0),
        (None, None, 0.0),
        ("Sideways", "Maybe", 0.0),
        # First match wins: a brake value masks any accelerator value.
        ("StrongAcceleration", "GentleBraking", -3.0),
        ("Cruise", "EmergencyBraking", -9.0),
    ],
)
def test_acceleration_table(accelerator: str | None, brake: str | None, a: float) -> None:
    assert acceleration(accelerator, brake) == a


def test_commands_replace_the_matching_input() -> None:
    assert apply_command("EmergencyBraking", "Cruise", None, "Center") == (
        "Cruise",
        "EmergencyBraking",
        "Center",
    )
    assert apply_command("Cruise", "Coasting", "GentleBraking", None) == (
        "Cruise",
        "GentleBraking",
        None,
    )
    assert apply_command("Rightmost", "Cruise", None, "Center") == ("Cruise", None, "Rightmost")
    assert apply_command("Nonsense", "Cruise", None, "Center") == ("Cruise", None, "Center")


def test_velocity_is_floored_at_zero() -> None:
    assert next_velocity(10.0, 2.0, 0.1) == 10.2
    assert next_velocity(0.5, -9.0, 0.1) == 0.0
    assert next_velocity(0.0, -0.1, 0.1) == 0.0


def test_road_uses_the_given_velocity_clamps_and_latches() -> None:
    road = Road(1.0)
    assert road.advance(5.0, 0.1) == 0.5
    assert road.advance(6.0, 0.1) == 0.0 and road.passed
    assert road.advance(0.0, 0.1) == 0.0  # latched even when standing still


def test_first_car_reaction_of_the_stop_sign_beginner_run() -> None:
    # REFERENCE.md section 2 check: at 500 ms, v = 10.2 m/s and 98.98 m left.
    _, outcome, writes, _ = run("stop_sign", "beginner", llm_script(latency=msec(100)))
    first = outcome.samples[0]
    assert first.tag == Tag(msec(500), 0)
    assert first.v == pytest.approx(10.2, abs=1e-12)
    assert first.remaining == pytest.approx(98.98, abs=1e-12)
    assert f"{first.v:.2f} {first.remaining:.2f}" == "10.20 98.98"
    velocity = writes.of("main.car.velocity")
    assert velocity[0][0] == Tag(msec(500), 0)
    # Nothing reaches the car before the 500 ms driver delay.
    assert all(t.time >= msec(500) for t, _ in velocity)


def test_pedal_values_persist_so_a_brake_masks_later_accelerator_values() -> None:
    # Speed intermediate: 1x8 5x6 6x6 5x3 then accelerator actions, which never count again.
    _, outcome, _, _ = run("speed_change", "intermediate", llm_script(["NONE|"] * 40))
    v = [s.v for s in outcome.samples]
    assert len(v) == 30
    assert v[22] - v[23] == pytest.approx(0.3)  # the tick of "2" (cruise) still brakes gently
    assert all(b < a for a, b in itertools.pairwise(v[8:]))
