"""How a command's click options reach it as typed groups: the values of a group's options
gathered into one argument (`with_options_as_one`), and the command's own parameters as one
dataclass (`request_group`)."""
from __future__ import annotations

import dataclasses
import functools


def with_options_as_one(command, options, names, argument, make=dict):
    """`command` with the click `options`, whose values named `names` reach it as one
    keyword `argument`, `make` of the dict of them."""
    @functools.wraps(command)
    def gathering(**kwargs):  # click hands a command its parameters by name
        kwargs[argument] = make({name: kwargs.pop(name) for name in names})
        return command(**kwargs)

    for option in reversed(options):
        gathering = option(gathering)
    return gathering


def request_group(cls):
    """A decorator: the command's own parameters, named as the fields of the dataclass
    `cls`, reach it as one `request`, cls(**them)."""
    names = tuple(field.name for field in dataclasses.fields(cls))

    def decorate(command):
        return with_options_as_one(command, [], names, "request", lambda given: cls(**given))
    return decorate
