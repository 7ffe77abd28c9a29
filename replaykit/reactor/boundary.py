"""The boundary through which every nondeterministic observation enters a run.

Reading physical time, calling the outside world and drawing random numbers all go
through one :class:`Boundary`. This module's class is the *direct* boundary: it asks the
clock, performs the call and draws from a seeded generator. The journal layer subclasses it
to record what crosses (live), to answer from a trace (replay), or to ask a model (fuzzing
and what-if), without the scheduler knowing which.
"""

from __future__ import annotations

import random as _random
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from .action import PhysicalAction
    from .scheduler import Environment
    from .tag import Tag


class Boundary:
    """Direct boundary: the real world, unrecorded."""

    #: False when physical actions come from a journal instead of the world (replay).
    accepts_physical: ClassVar[bool] = True

    def __init__(self, seed: int | None = None) -> None:
        # The generator is made at the first draw: seeding one from the OS costs more than
        # building and running a small program, and most runs never draw.
        self._seed = seed
        self._rng: _random.Random | None = None
        self._env: Environment | None = None

    @property
    def env(self) -> Environment:
        """The environment this boundary serves."""
        assert self._env is not None, "boundary used before bind()"
        return self._env

    def bind(self, env: Environment) -> None:
        """Attach to the environment about to run."""
        self._env = env

    def read_clock(self, reason: str) -> int:
        """Physical time now, ns since start. ``reason`` says who asks (e.g. ``deadline``)."""
        env = self._env  # not the property: read per deadline and per call
        assert env is not None, "boundary used before bind()"
        return env.clock.now()

    def call(
        self, name: str, request: Any, perform: Callable[[], tuple[Any, int]]
    ) -> tuple[Any, int]:
        """Perform an external call; ``perform`` returns ``(reply, duration_ns)``.

        Returns the reply and the duration the boundary accounted for (what a journal
        records, a replay serves and an edit may change). On a simulated clock that duration
        advances virtual time, so a slow call makes later tags late exactly as it would in
        real time.
        """
        env = self._env
        assert env is not None, "boundary used before bind()"
        reply, duration = perform()
        env.clock.advance(duration)
        return reply, duration

    def random(self, name: str) -> float:
        """A random float in [0, 1)."""
        rng = self._rng
        if rng is None:
            rng = self._rng = _random.Random(self._seed)
        return rng.random()

    def physical_action(self, action: PhysicalAction, tag: Tag, value: Any) -> Any:
        """A physical action was assigned ``tag``; return the value the program will see.

        A journal records the entry here and may normalise the value (to its recorded form).
        """
        return value

    def finish(self) -> None:
        """The run ended; a replaying boundary checks here that nothing was left unconsumed."""
