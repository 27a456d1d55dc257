"""core/envs/arguments.py: a factory's keyword arguments checked against its annotations,
strictly (a boolean is a boolean), with ranges, following forwarded **kwargs."""

from typing import Annotated, Any

import pytest
from pydantic import Field

from regrow.core.envs.arguments import KwargsProblem, check_arguments, forwards_to, parameters


def base(*, speed: Annotated[float, Field(gt=0)] = 1.0, fast: bool = False,
         cell: tuple[int, int] | None = None, **rest: float):
    return None


@forwards_to(base)
def forwarded(**kwargs: Any):
    return base(**kwargs)


class Parent:
    def __init__(self, *, a: int = 1, b: bool = True):
        pass


class Child(Parent):
    def __init__(self, *, c: float = 0.5, **kwargs: Any):
        super().__init__(**kwargs)


def untyped(x=1, **kwargs):
    return None


@pytest.mark.parametrize("kwargs, key, words", [
    ({"fast": "yes"}, "fast", "valid boolean (got 'yes')"),
    ({"fast": 1}, "fast", "valid boolean"),
    ({"speed": "2"}, "speed", "valid number"),
    ({"speed": 0}, "speed", "greater than 0"),
    ({"cell": [1]}, "cell[1]", "Field required"),
    ({"cell": [1, "a"]}, "cell[1]", "valid integer"),
    ({"other": "x"}, "other", "valid number"),     # **rest: float
])
def test_a_bad_argument_is_named_with_what_is_wrong(kwargs, key, words):
    for factory in (base, forwarded):
        with pytest.raises(KwargsProblem) as e:
            check_arguments(factory, kwargs)
        assert e.value.key == key and words in str(e.value)


def test_good_arguments_pass_json_arrays_standing_for_tuples():
    check_arguments(base, {"speed": 2, "fast": True, "cell": [1, 2], "other": -3.5})
    check_arguments(forwarded, {"cell": None})


def test_a_class_is_followed_up_its_bases_and_unknown_names_list_the_known():
    assert sorted(parameters(Child)[0]) == ["a", "b", "c"]
    check_arguments(Child, {"a": 2, "c": 1.0})
    with pytest.raises(KwargsProblem, match="b: Input should be a valid boolean"):
        check_arguments(Child, {"b": "no"})
    with pytest.raises(KwargsProblem, match="not an argument of this task; it takes: a, b, c"):
        check_arguments(Child, {"d": 1})


def test_an_unannotated_factory_takes_what_it_is_given():
    check_arguments(untyped, {"x": "anything", "y": [1, 2]})
