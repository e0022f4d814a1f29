"""The command-line tools (``lerobot-grasp-*``)."""

from __future__ import annotations

from collections.abc import Callable


def root_cause(exc: BaseException) -> BaseException:
    """The innermost cause (draccus wraps config validation errors in ParsingError)."""
    while exc.__cause__ is not None:
        exc = exc.__cause__
    return exc


def run_cli(name: str, cli: Callable[[], object], errors: tuple[type[BaseException], ...] = ()) -> None:
    """Run a draccus CLI; user errors (bad flags, files, Hub) exit with one ``name: error: ...`` line."""
    import draccus

    from lerobot_grasp.datasets.hub import HubError

    try:
        cli()
    except (ValueError, FileNotFoundError, HubError, draccus.utils.ParsingError, *errors) as exc:
        exc = exc if isinstance(exc, HubError) else root_cause(exc)
        raise SystemExit(f"{name}: error: {exc}") from None
