"""TOML documents by name or path: the built-ins inside the package, or a user's file.

Scenarios (``khepera_mj/scenarios``) and studies (``khepera_mj/studies``) ship as TOML files in
package folders, found through :mod:`importlib.resources`; a user's file is given by path.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from khepera_mj.errors import UserInputError


def builtin_files(folder: str) -> list[str]:
    """Names (without ``.toml``) of the TOML files in the package folder ``folder``, sorted."""
    files = resources.files("khepera_mj") / folder
    return sorted(p.name[: -len(".toml")] for p in files.iterdir() if p.name.endswith(".toml"))


def read_toml(
    name_or_path: str | Path, folder: str, kind: str, error: type[UserInputError]
) -> tuple[dict[str, Any], str, Path | None]:
    """Reads a built-in TOML resource by name, or a user's TOML file by path.

    Args:
        name_or_path: A name (``paper-s1``) of a file in the package folder ``folder``, or a
            path (anything ending in ``.toml``, containing ``/`` or existing).
        folder: The package folder of the built-ins (``scenarios``, ``studies``).
        kind: What it is, for messages (``scenario``, ``study``).
        error: The exception type to raise.

    Returns:
        The parsed data, the source name used in messages (the path, or ``builtin:NAME``) and
        the directory of a user's file (``None`` for a built-in).

    Raises:
        error: An unknown name, an unreadable file or invalid TOML, in one line.
    """
    text_source = str(name_or_path)
    path = Path(name_or_path)
    base_dir = None
    if path.suffix == ".toml" or path.exists() or "/" in text_source:
        if path.is_dir():
            raise error(f"{text_source}: is a directory, not a {kind} file")
        if not path.is_file():
            raise error(f"{text_source}: no such {kind} file")
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise error(f"{text_source}: cannot read ({err.strerror})") from None
        except UnicodeDecodeError as err:
            raise error(
                f"{text_source}: not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset "
                f"{err.start}); save the file as UTF-8"
            ) from None
        source, base_dir = text_source, path.resolve().parent
    else:
        resource = resources.files("khepera_mj") / folder / f"{text_source}.toml"
        if not resource.is_file():
            names = builtin_files(folder)
            raise error(
                f"{text_source}: not a built-in {kind} (built-ins: {', '.join(names)}) "
                "and not a file"
            )
        text = resource.read_text(encoding="utf-8")
        source = f"builtin:{text_source}"
    try:
        return tomllib.loads(text), source, base_dir
    except tomllib.TOMLDecodeError as err:
        raise error(f"{source}: invalid TOML ({err})") from None
