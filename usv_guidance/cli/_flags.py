"""What the commands share about their options: flag names in errors, outputs, extras.

The library names its own parameters in a ConfigError; a command names its flags. A command
wraps its library calls in :func:`flags` with the parameter -> flag table of its options, so
``MockSitl(speedup=-1)`` (``<sim>: speedup: ...``) reaches the user of
``usv-guidance sim --speedup -1`` as ``<cli>: --speedup: ...``. Errors about a file (a config,
scenario or mission: their source is the path) pass through as they are.

:func:`require_matplotlib` checks an option that draws before anything runs, and
:func:`write_atomic` writes an output file so that none is ever half-written.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO

from ..errors import ConfigError

__all__ = ["flags", "require_matplotlib", "write_atomic"]


@contextlib.contextmanager
def flags(names: Mapping[str, str]) -> Iterator[None]:
    """Reword a library ConfigError (source ``<...>``) about parameter P as one about names[P]."""
    try:
        yield
    except ConfigError as exc:
        flag = names.get(exc.key)
        if flag is None or not exc.source.startswith("<"):
            raise
        raise ConfigError("<cli>", flag, exc.reason) from None


def require_matplotlib(flag: str) -> None:
    """ConfigError naming ``flag`` (exit 2, before anything runs) without matplotlib."""
    try:
        import matplotlib  # noqa: F401
    except ModuleNotFoundError:
        raise ConfigError("<cli>", flag, "needs matplotlib; install it with "
                          "`pip install usv-guidance[plot]`") from None


def write_atomic(path: Path, write: Callable[[IO], None], *, binary: bool = False) -> None:
    """Write through a temporary file in the same directory, then rename over ``path``."""
    directory = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot write: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})
                       ) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise ConfigError(str(path), "", f"cannot write: {exc.strerror}") from None
        raise
