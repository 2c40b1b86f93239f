"""Click options shared by several commands, and turning them into ``Params``."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable
from pathlib import Path

import click

from ccs_pose.params import METHODS, Params

from .errors import UserError


def params_options(fn: Callable) -> Callable:
    """``--method``, ``--set name=value`` (repeatable) and ``--params FILE.json``."""
    fn = click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE",
                      help="Override one parameter (repeatable), e.g. --set gamma=0.8.")(fn)
    fn = click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
                      help="Start from parameters saved as JSON (Params.to_json()).")(fn)
    fn = click.option("--method", type=click.Choice(METHODS), default=None,
                      help="Pipeline method: 'thesis' (faithful baseline) or 'robust'.")(fn)
    return fn


def tolerance_options(fn: Callable) -> Callable:
    """``--tol-mm``, ``--tol-deg``, ``--tol-px``: how far two runs' results may differ and still agree.

    The defaults agree only to the last digits of one machine; between machines (another CPU,
    NumPy or OpenCV: ``ccs_viz.runtime``) 1e-3 lets floating-point differences agree.
    """
    from .reports.diff import AgreementTolerance

    for name, what in (("px", "circle-centre"), ("deg", "rotation"), ("mm", "translation")):
        fn = click.option(f"--tol-{name}", type=float, default=getattr(AgreementTolerance(), name), show_default=True,
                          help=f"Largest {what} difference that agrees.")(fn)
    return fn


def also_option(fn: Callable) -> Callable:
    """``--also METHOD``: run a second method on every frame and show it beside the first."""
    return click.option("--also", type=click.Choice(METHODS), default=None,
                        help="Also run this method on every frame and show its ellipses, pose and series "
                             "(e.g. --also thesis next to the robust default).")(fn)


def also_params(also: str | None, params: Params) -> Params | None:
    """The second method's parameters: the same ones, other method, no tracking."""
    return None if also is None else params.replace(method=also, track=0)


def build_params(method: str | None, params_file: Path | None, overrides: Iterable[str],
                 base: Params | None = None) -> Params:
    """Params from (in order) a base, a JSON file, --method, --set; errors as one line."""
    try:
        p = base or Params()
        if params_file is not None:
            try:
                p = Params.from_json(params_file.read_text())
            except OSError as e:
                raise UserError(f"{params_file}: {e.strerror}") from None
            except json.JSONDecodeError as e:
                raise UserError(f"{params_file}: not JSON ({e.msg})") from None
        if method is not None:
            p = p.replace(method=method)
        return p.with_overrides(overrides)
    except ValueError as e:
        raise UserError(str(e)) from None
