"""The plant: action codes, the car's acceleration table and the two update equations.

Pure functions, so the Car and Environment reactors stay thin and the arithmetic can be
tested on its own. The float operations are written in the same order as the original
programs (``v + a * dt``, then ``remaining - v * dt``), which is what makes the printed
digits of the authors' logs reproducible.
"""

from __future__ import annotations

#: Driver action codes (REFERENCE.md section 2) and the names that travel on the ports.
ACCELERATOR = {1: "Coasting", 2: "Cruise", 3: "NormalAcceleration", 4: "StrongAcceleration"}
BRAKE = {5: "GentleBraking", 6: "EmergencyBraking"}
HEAD = {7: "Left", 8: "Right", 9: "Center"}
STEER = {10: "Leftmost", 11: "Left", 12: "Rightmost", 13: "Right", 14: "Center"}

#: Net acceleration in m/s², in the order the car checks it: first match wins, brake
#: before accelerator, so a brake value, once set, masks every later accelerator value.
BRAKE_ACCELERATION = (("GentleBraking", -3.0), ("EmergencyBraking", -9.0))
ACCELERATOR_ACCELERATION = (
    ("Coasting", -0.1),
    ("Cruise", 0.1),
    ("NormalAcceleration", 2.0),
    ("StrongAcceleration", 4.0),
)

#: Every command the coach may send to the car's ``actuate`` input.
COMMANDS = (*BRAKE.values(), *ACCELERATOR.values(), *STEER.values())

#: What a lane-change coach assumes before the car has reported head or steer.
DEFAULT_HEAD = "Center"
DEFAULT_STEER = "Center"


def acceleration(accelerator: str | None, brake: str | None) -> float:
    """The car's net acceleration for the latest pedal values (0 if neither matches)."""
    for name, a in BRAKE_ACCELERATION:
        if brake == name:
            return a
    for name, a in ACCELERATOR_ACCELERATION:
        if accelerator == name:
            return a
    return 0.0


def apply_command(
    command: str | None, accelerator: str | None, brake: str | None, steer: str | None
) -> tuple[str | None, str | None, str | None]:
    """Let an actuation command replace the pedal (or steer) value it is a command for."""
    if command in BRAKE.values():
        brake = command
    elif command in ACCELERATOR.values():
        accelerator = command
    elif command in STEER.values():
        steer = command
    return accelerator, brake, steer


def next_velocity(v: float, a: float, dt: float) -> float:
    """Paper eq. 2, floored at standstill: ``max(0, v + a·dt)``."""
    nv = v + a * dt
    return 0.0 if nv < 0.0 else nv


class Road:
    """Distance left to the sign (or manoeuvre point), latched at 0 once passed.

    The programs subtract the *new* velocity (eq. 3 as implemented, not as printed in the
    paper, which uses the old one).
    """

    __slots__ = ("passed", "remaining")

    def __init__(self, distance: float) -> None:
        self.remaining = distance
        self.passed = False

    def advance(self, v: float, dt: float) -> float:
        """Move at ``v`` for ``dt``; return the distance left (0 from passing on)."""
        if self.passed:
            return 0.0
        self.remaining -= v * dt
        if self.remaining <= 0.0:
            self.remaining = 0.0
            self.passed = True
        return self.remaining
