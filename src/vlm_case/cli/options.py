"""The options several commands share, each defined once with its help: which controller,
solver, context backend and safeguard a run uses instead of the configuration's; and options
read from a settings dataclass, so that a setting's name and default are written once."""

from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from dataclasses import dataclass
from typing import Any, TypeVar

from vlm_case.context.backends.registry import BACKENDS
from vlm_case.control.config import SOLVERS
from vlm_case.control.registry import CONTROLLERS


@dataclass(frozen=True, slots=True)
class Choice:
    """An option that picks one of ``choices``; None unless given, so that the
    configuration's value applies."""

    flag: str
    choices: tuple[str, ...]
    help: str

    def add(self, parser: argparse.ArgumentParser) -> None:
        """Add the option to ``parser``."""
        parser.add_argument(self.flag, default=None, choices=self.choices, help=self.help)


CONTROLLER = Choice(
    "--controller",
    tuple(sorted(CONTROLLERS)),
    "the controller (default: the configuration's controller.name, pure-pursuit)",
)
SOLVER = Choice(
    "--solver",
    SOLVERS,
    "the MPC's solver (default: the configuration's controller.mpc.solver, rti)",
)
CONTEXT = Choice(
    "--context",
    tuple(sorted(BACKENDS)),
    "the context backend (default: the configuration's context.backend, classifier)",
)
SAFEGUARD = Choice(
    "--safeguard", ("on", "off"), "the safeguard on the answers (default: the configuration's, on)"
)


T = TypeVar("T")


def _option_type(annotation: Any) -> Any:
    """The argparse type of a field (the non-None member of ``X | None``)."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        (inner,) = (arg for arg in typing.get_args(annotation) if arg is not type(None))
        return inner
    return annotation


def add_settings_options(
    parser: argparse.ArgumentParser,
    settings: type[Any],
    *,
    flags: dict[str, str] | None = None,
    helps: dict[str, str] | None = None,
) -> None:
    """An option per field of the frozen settings dataclass ``settings``: ``--field-name``
    (or ``flags[field]``), the field's type and default (a bool field is a switch that turns
    it on); read back with :func:`settings_from_args`."""
    flags, helps = flags or {}, helps or {}
    hints = typing.get_type_hints(settings)
    for field in dataclasses.fields(settings):
        flag = flags.get(field.name, "--" + field.name.replace("_", "-"))
        text = helps.get(field.name)
        if hints[field.name] is bool:
            parser.add_argument(flag, dest=field.name, action="store_true", help=text)
            continue
        default = field.default
        described = f"{text} (default {default})" if text else f"default {default}"
        parser.add_argument(
            flag,
            dest=field.name,
            type=_option_type(hints[field.name]),
            default=default,
            help=described,
        )


def settings_from_args(settings: type[T], args: argparse.Namespace) -> T:
    """The settings the options of :func:`add_settings_options` gave (validated)."""
    names = [field.name for field in dataclasses.fields(typing.cast(Any, settings))]
    return settings(**{name: getattr(args, name) for name in names})
