"""Parsing LLM replies (REFERENCE.md section 3), one class of malformed reply per test."""

from __future__ import annotations

import pytest

from replaykit.coach import load_scenario, parse_reply

STOP = load_scenario("stop_sign").parsing
SPEED = load_scenario("speed_change").parsing
LANE = load_scenario("lane_change").parsing


def test_well_formed() -> None:
    assert parse_reply("WARNING|Ease off the accelerator.", STOP) == (
        "WARNING",
        "Ease off the accelerator.",
    )
    assert parse_reply("ACTUATE | Brake hard. ", STOP) == ("ACTUATE", "Brake hard.")


def test_lower_case_token_is_upper_cased() -> None:
    assert parse_reply("warning|Ease off.", STOP) == ("WARNING", "Ease off.")
    assert parse_reply(" Actuate |Brake.", STOP) == ("ACTUATE", "Brake.")


def test_missing_bar() -> None:
    # The whole line becomes the token, which is then not a known token.
    assert parse_reply("WARNING slow down", STOP) == ("NONE", "")
    # A bare known token gets the scenario's default message.
    assert parse_reply("WARNING", STOP) == ("WARNING", "Slow down and prepare to stop.")
    assert parse_reply("ACTUATE", STOP) == ("ACTUATE", "Brake now.")


@pytest.mark.parametrize("text", ["", "   ", "\n\n", " \t\n "])
def test_empty_and_whitespace(text: str) -> None:
    assert parse_reply(text, STOP) == ("NONE", "")


def test_over_long_is_kept_whole() -> None:
    # Nothing is truncated by the parser: num_predict limits length at the backend.
    long = "Slow " * 200
    assert parse_reply(f"WARNING|{long}", STOP) == ("WARNING", long.strip())


def test_multi_line_takes_the_first_line_of_the_stripped_reply() -> None:
    assert parse_reply("\n  WARNING|Ease off.\nACTUATE|Brake.\n", STOP) == (
        "WARNING",
        "Ease off.",
    )
    assert parse_reply("Sure! Here is my answer:\nACTUATE|Brake.", STOP) == ("NONE", "")


def test_split_once_on_the_bar() -> None:
    assert parse_reply("WARNING|Left | right", STOP) == ("WARNING", "Left | right")


def test_dollar_backticks_and_quotes_are_stripped() -> None:
    assert parse_reply("WARNING|`Ease` off $now$.", STOP) == ("WARNING", "Ease off now.")
    assert parse_reply('WARNING|"Ease off."', STOP) == ("WARNING", "Ease off.")
    assert parse_reply("WARNING|'Ease off.'", STOP) == ("WARNING", "Ease off.")
    # Quotes go from the ends only, double quotes first, then single ones.
    assert parse_reply("WARNING|\"'Ease' off.'\"", STOP) == ("WARNING", "Ease' off.")
    assert parse_reply('WARNING|Don\'t "rush"', STOP) == ("WARNING", "Don't \"rush")
    # Only quotes: nothing left, so the default message.
    assert parse_reply('ACTUATE|``""', STOP) == ("ACTUATE", "Brake now.")


@pytest.mark.parametrize(
    "message",
    [
        "TOKEN=WARNING",
        "The message is short.",
        "rd=55.00 is close",
        "v=12.00 is fast",
        "distance_to_stop is 50 m",
        "your speed=12 m/s",
    ],
)
def test_prompt_echo_is_dropped(message: str) -> None:
    assert parse_reply(f"WARNING|{message}", STOP) == ("WARNING", "Slow down and prepare to stop.")
    assert parse_reply(f"ACTUATE|{message}", LANE) == (
        "ACTUATE",
        "Steer right now. Maintain speed.",
    )


@pytest.mark.parametrize("text", ["NOTIFY|Lane change ahead.", "OK|fine", "|Slow down.", "??"])
def test_unknown_token_becomes_none(text: str) -> None:
    assert parse_reply(text, STOP) == ("NONE", "")


def test_none_always_has_an_empty_message() -> None:
    assert parse_reply("NONE|All good, keep going.", STOP) == ("NONE", "")
    assert parse_reply("none|", STOP) == ("NONE", "")


def test_default_messages_per_scenario() -> None:
    assert parse_reply("WARNING|", SPEED) == ("WARNING", "Slow down to 11 m/s.")
    assert parse_reply("ACTUATE|", SPEED) == ("ACTUATE", "Brake now.")
    assert parse_reply("WARNING|", LANE) == (
        "WARNING",
        "Prepare to steer right soon. Maintain speed.",
    )
