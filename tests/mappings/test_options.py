"""Typed mapping options: one frozen dataclass per method, checked keywords, clear errors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import retarget
from retarget.errors import MappingError
from retarget.mappings import (
    METHODS,
    FingertipOptions,
    GeometricOptions,
    JointOptions,
    SubspaceOptions,
    method_named,
)
from retarget.mappings.options import option_names


def test_every_method_names_its_options_class() -> None:
    assert {m: METHODS[m].options_type for m in METHODS} == {
        "subspace": SubspaceOptions,
        "joint": JointOptions,
        "fingertip": FingertipOptions,
        "geometric": GeometricOptions,
    }
    for m in METHODS.values():
        assert dataclasses.is_dataclass(m.options_type)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(m.options_type(), "x", 1)  # noqa: B010


def test_an_option_of_another_method_is_refused_with_the_valid_ones() -> None:
    with pytest.raises(
        MappingError,
        match=r"the subspace method has no option 'scale'; its options: avoid_collisions, pinch$",
    ):
        retarget.mapping("human", "sdh8", scale=2)
    with pytest.raises(
        MappingError,
        match=r"the joint method has no option 'scale'.*; its options: table, table_registry",
    ):
        retarget.mapping("human", "sdh8", "joint", scale=2)


def test_options_objects_and_keywords_agree() -> None:
    by_object = retarget.mapping(
        "human", "allegro", "fingertip", options=FingertipOptions(scale=1.7)
    )
    by_keyword = retarget.mapping("human", "allegro", "fingertip", scale=1.7)
    assert by_object.options == by_keyword.options and by_object.scale == 1.7  # type: ignore[attr-defined]
    both = retarget.mapping(
        "human", "allegro", "fingertip", options=FingertipOptions(scale=1.7), max_iterations=9
    )
    assert both.options == FingertipOptions(scale=1.7, max_iterations=9)
    q = np.asarray(by_object.master.origin)
    np.testing.assert_allclose(by_object(q), by_keyword(q))


def test_options_of_the_wrong_type_are_refused() -> None:
    with pytest.raises(
        MappingError, match=r"takes options of type FingertipOptions, got JointOptions"
    ):
        retarget.mapping("human", "allegro", "fingertip", options=JointOptions())


@pytest.mark.parametrize(
    ("keywords", "message"),
    [
        ({"max_iterations": 0}, r"option 'max_iterations' must be an integer > 0, got 0"),
        ({"max_iterations": 2.5}, r"option 'max_iterations' must be an integer > 0"),
        ({"tolerance": float("nan")}, r"option 'tolerance' must be a finite number > 0"),
        ({"stall_ratio": 1.5}, r"option 'stall_ratio' must be in \(0, 1\]"),
        ({"rotation_rpy": (0, 0)}, r"option 'rotation_rpy' must be 3 finite angles \[rad\]"),
        ({"fingers": ["thumb"]}, r"option 'fingers' must map master fingers"),
        ({"scale": True}, r"fingertip scale must be a finite number > 0, got True"),
    ],
)
def test_bad_values_name_the_option(keywords: dict[str, object], message: str) -> None:
    with pytest.raises(MappingError, match=message):
        FingertipOptions(**keywords)  # type: ignore[arg-type]


def test_method_lookup_suggests_close_names() -> None:
    with pytest.raises(
        MappingError, match=r"unknown method 'fingertips' \(did you mean 'fingertip'"
    ):
        method_named("fingertips")
    assert "scale" in option_names(FingertipOptions) and option_names(SubspaceOptions) == (
        "avoid_collisions",
        "pinch",
    )
