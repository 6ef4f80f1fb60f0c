"""Help pages as users of command lines expect them: no `<bool>` beside a flag, argument
names in capitals (`SCENE`, `[DIR]`) instead of Typer's `{scene}`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from typer.core import TyperArgument, TyperGroup, TyperOption


def plain(params: list[Any]) -> list[Any]:
    """Give each flag an empty type column and each argument a capitalised name."""
    for p in params:
        if isinstance(p, TyperOption) and p.is_flag:
            p.metavar = ""
        elif isinstance(p, TyperArgument):
            p.metavar = p.metavar or (p.name or "arg").upper()
            shown = p.metavar if p.required else f"[{p.metavar}]"
            p.get_usage_pieces = _usage(shown)  # type: ignore[method-assign,assignment]
    return params


def _usage(shown: str) -> Callable[[Any], list[str]]:
    return lambda ctx: [shown]


class PlainHelpGroup(TyperGroup):
    """The `microdex` group: its own options and every command's shown plainly."""

    def get_params(self, ctx: Any) -> list[Any]:
        return plain(super().get_params(ctx))

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        command = super().get_command(ctx, cmd_name)
        if command is not None:
            plain(command.get_params(ctx))
        return command
