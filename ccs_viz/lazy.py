"""A click group whose commands are imported only when invoked.

``ccs-viz --help`` then stays fast, and no command pays for another's heavy imports
(rerun, open3d, camera SDKs).
"""

from __future__ import annotations

import importlib

import click


class LazyGroup(click.Group):
    """Commands from a mapping name -> (module, attribute, one-line help), in that order."""

    def __init__(self, *args, lazy: dict[str, tuple[str, str, str]], section: str = "Commands", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.lazy, self.section = lazy, section

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.lazy)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in self.lazy:
            return None
        module, attr, _ = self.lazy[name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section(self.section):
            formatter.write_dl([(n, h) for n, (_, _, h) in self.lazy.items()])
