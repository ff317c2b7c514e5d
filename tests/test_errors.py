"""The type check behind every config dataclass: what fits an annotation, and the words
of the message when a value does not."""

from dataclasses import dataclass

import numpy as np
import pytest
from omegaconf import OmegaConf

from armesh.errors import field_type_problem, type_problem


@pytest.mark.parametrize("value,hint", [
    (3, int), (np.int64(3), int), (3, float), (2.5, float), (np.float32(2.5), float),
    (True, bool), ("x", str), (None, int | None), (None, float | None),
    ([1, 2], tuple), (OmegaConf.create([1, 2]), list), (OmegaConf.create({"a": 1}), dict),
    ("anything", object),
])
def test_values_that_fit(value, hint):
    assert type_problem("key", value, hint) is None


@pytest.mark.parametrize("value,hint,message", [
    ("16k", int, "key='16k'; expected an integer"),
    (True, int, "key=True; expected an integer"),  # a bool is no count
    (1.5, int, "key=1.5; expected an integer"),
    (False, float, "key=False; expected a number"),
    ("abc", float | None, "key='abc'; expected a number or null"),
    ("yes", bool, "key='yes'; expected true or false"),
    ("abc", tuple, "key='abc'; expected a list"),  # a string is no list
    (3, str, "key=3; expected a string"),
    ([1], dict, "key=[1]; expected a mapping"),
])
def test_values_that_do_not_fit_are_named(value, hint, message):
    assert type_problem("key", value, hint) == message


def test_the_first_mistyped_field_of_a_dataclass_is_named_with_its_prefix():
    @dataclass
    class Settings:
        size: int = 1
        rate: float | None = None
        name: str = "a"

    assert field_type_problem(Settings()) is None
    assert field_type_problem(Settings(rate="fast", name=3), "run.") == (
        "run.rate='fast'; expected a number or null")
