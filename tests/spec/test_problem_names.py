"""The names of a problem file: the problem's and its loops' names become file and folder names
(checked by :func:`tuner.names.check_name`, located); a parameter name that Unicode normalisation
changes is refused, since Python reads it normalised in an expression and it could never be used
(the issue's audit: a full-width ``ｋ`` was accepted)."""

from __future__ import annotations

import pytest

from tuner.errors import SpecError
from tuner.spec import problem

LOOP = {"plant": "K/(s*(s + 1))", "parameters": {"K": [1, 2]}}


def test_a_full_width_parameter_name_is_refused_naming_its_normal_form():
    loop = {"plant": "ｋ/(s*(s + 1))", "parameters": {"ｋ": [1, 2]}}
    with pytest.raises(SpecError) as caught:
        problem.from_dict({"name": "p", "loops": {"main": loop}}, source="p.toml")
    assert caught.value.source == "p.toml"
    assert caught.value.key == "loops.main.parameters.ｋ"
    assert "Unicode normalisation (NFKC) changes it to 'k'" in str(caught.value)


def test_a_parameter_name_of_other_letters_is_still_accepted():
    loop = {"plant": "κ/(s*(s + 1))", "parameters": {"κ": [1, 2]}}  # Greek kappa: NFKC keeps it
    found = problem.from_dict({"name": "p", "loops": {"main": loop}})
    assert found.loop("main").plant.names == ("κ",)


@pytest.mark.parametrize(
    ("data", "key", "what"),
    [
        ({"name": "../p", "loops": {"main": LOOP}}, "name", "invalid problem name"),
        ({"name": "p", "loops": {"a/b": LOOP}}, "loops.a/b", "invalid loop name"),
        ({"name": "p", "loops": {"ｍain": LOOP}}, "loops.ｍain", "changes it to 'main'"),
    ],
)
def test_names_that_become_paths_are_refused_where_they_are_written(data, key, what):
    with pytest.raises(SpecError, match=what) as caught:
        problem.from_dict(data, source="p.toml")
    assert (caught.value.source, caught.value.key) == ("p.toml", key)
