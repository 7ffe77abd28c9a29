"""Canonical encoding: one byte string per value, whatever its Python spelling."""

from __future__ import annotations

import enum
import hashlib
import math

import pytest

from replaykit.journal.canonical import GENESIS, CanonicalError, chain, digest, encode, roundtrip


class Color(enum.Enum):
    RED = 1


def test_keys_sorted_and_no_whitespace() -> None:
    assert encode({"b": 1, "a": [1, 2]}) == b'{"a":[1,2],"b":1}'


def test_floats_shortest_round_trip() -> None:
    assert encode(0.1 + 0.2) == b"0.30000000000000004"
    assert encode(10.2) == b"10.2"
    assert encode(1.0) == b"1.0"
    assert encode(1) == b"1"


def test_non_finite_floats_are_tagged() -> None:
    assert encode(math.nan) == b'{"$float":"nan"}'
    assert encode(-math.inf) == b'{"$float":"-inf"}'


def test_enums_by_name_tuples_as_lists_bytes_as_hex() -> None:
    assert encode(Color.RED) == b'"RED"'
    assert encode((1, "x")) == encode([1, "x"]) == b'[1,"x"]'
    assert encode(b"\x00\xff") == b'{"$bytes":"00ff"}'


def test_unicode_is_kept_not_escaped() -> None:
    assert encode("Stop ✋") == '"Stop ✋"'.encode()


def test_objects_without_canonical_form_are_refused() -> None:
    with pytest.raises(CanonicalError, match="object value has no canonical encoding"):
        encode(object())
    with pytest.raises(CanonicalError, match="dict key 1 is not a string"):
        encode({1: 2})


def test_roundtrip_turns_tuples_into_lists() -> None:
    assert roundtrip({"t": (1, 2)}) == ({"t": [1, 2]}, b'{"t":[1,2]}')


def test_chain_depends_on_tag_order_records_and_channels() -> None:
    x, y = ("/port/a", b"x"), ("/port/a", b"y")
    a = chain(GENESIS, 0, 0, [x, y])
    assert a == chain(GENESIS, 0, 0, [x, y])
    assert a != chain(GENESIS, 0, 0, [y, x])
    assert a != chain(GENESIS, 0, 1, [x, y])
    assert a != chain(GENESIS, 1, 0, [x, y])
    assert a != chain(GENESIS, 0, 0, [("/port/a", b"xy")])
    # The same bytes on another channel are another record.
    assert a != chain(GENESIS, 0, 0, [("/port/b", b"x"), y])
    assert a != chain(GENESIS, 0, 0, [("/port/a", b"x"), ("/port/", b"ay")])
    assert a != chain(a, 0, 0, [x, y])
    assert len(a) == 64
    assert hashlib.sha256(b"replaykit trace v2").hexdigest() == GENESIS


def test_subclasses_of_the_scalars_encode_as_their_base() -> None:
    import collections
    import enum

    class Count(int):
        pass

    class Name(str):
        pass

    class Ratio(float):
        pass

    class Flag(int, enum.Enum):
        ON = 1

    Point = collections.namedtuple("Point", "x y")
    assert encode([Count(3), Name("a"), Ratio(0.5), Ratio(float("inf"))]) == (
        b'[3,"a",0.5,{"$float":"inf"}]'
    )
    assert encode(Flag.ON) == b'"ON"'  # an enum by name, before its int base
    assert encode(Point(1, (2, 3))) == b"[1,[2,3]]"
    assert encode([float("-inf"), float("nan"), 0.5, -0.0]) == (
        b'[{"$float":"-inf"},{"$float":"nan"},0.5,-0.0]'
    )
    assert encode(True) == b"true" and encode(type("B", (int,), {})(0)) == b"0"
    assert digest({"b": 1, "a": [2]}) == hashlib.sha256(b'{"a":[2],"b":1}').hexdigest()


def test_chain_by_hand() -> None:
    # The format doc's formula, computed independently of replaykit's code.
    h = hashlib.sha256(b"prev")
    h.update(b"|7|1|1|")
    h.update((6).to_bytes(8, "little") + b"/port/")
    h.update((2).to_bytes(8, "little") + b"{}")
    assert chain("prev", 7, 1, [("/port/", b"{}")]) == h.hexdigest()


def test_a_digester_starts_from_its_genesis() -> None:
    from replaykit.journal.records import Digester

    d = Digester("g" * 64)
    assert (d.genesis, d.digest, d.tags) == ("g" * 64, "g" * 64, 0)
    assert d.end(0, 0, []) == chain("g" * 64, 0, 0, []) == d.digest and d.tags == 1
    assert Digester().genesis == GENESIS


class _Reading:
    """A plain object, as an LF program's values are."""

    def __init__(self) -> None:
        self.value = (1, b"\x01")
        self.unit = "m"


class _Jsonable:
    def to_json(self) -> dict:
        return {"z": (1,), "a": None}


class _Opaque:
    __slots__ = ()

    def __repr__(self) -> str:
        return "<" + "o" * 80 + ">"


def test_containers_objects_and_their_encodings() -> None:
    import collections

    assert encode(collections.OrderedDict([("b", 1), ("a", (2,))])) == b'{"a":[2],"b":1}'
    assert encode(bytearray(b"\x10\x02")) == b'{"$bytes":"1002"}'
    assert encode(_Jsonable()) == b'{"a":null,"z":[1]}'
    assert encode(_Reading()) == (
        f'{{"$object":"{__name__}._Reading",'.encode()
        + b'"fields":{"unit":"m","value":[1,{"$bytes":"01"}]}}'
    )
    with pytest.raises(CanonicalError) as e:
        encode([_Opaque()])
    assert str(e.value) == f"_Opaque value has no canonical encoding: <{'o' * 59}"
    with pytest.raises(CanonicalError) as e:
        encode({"k": int})  # a class has a __dict__, but it is no value
    assert str(e.value) == "type value has no canonical encoding: <class 'int'>"
    with pytest.raises(CanonicalError) as e:
        encode({"ok": {(1, 2): 3}})
    assert str(e.value) == "dict key (1, 2) is not a string"


def test_a_string_literal_as_the_encoding_writes_it() -> None:
    from replaykit.journal.canonical import string

    assert string('Stop "✋"') == '"Stop \\"✋\\""'
    assert string("") == '""'
    assert roundtrip("✋") == ("✋", '"✋"'.encode())
