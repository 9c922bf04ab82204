"""Loading KS designs: a shipped name (``ks7``, ``mimic``) or a path to a TOML file."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from aerobat.design.schema import NESTED_TOO_DEEP, Design, DesignError, check_design
from aerobat.files import input_problem


def shipped_designs() -> list[str]:
    """Names of the designs that ship with the package."""
    folder = resources.files("aerobat.design.designs")
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def design_path(name_or_path: str | Path) -> Path:
    """The TOML file behind a shipped design name or a path."""
    text = str(name_or_path)
    if text in shipped_designs():
        return Path(str(resources.files("aerobat.design.designs") / f"{text}.toml"))
    path = Path(text)
    if path.suffix == ".toml" or path.exists():
        why = input_problem(path, "design file")
        if why is not None:
            raise DesignError(f"{why}; shipped designs: {', '.join(shipped_designs())}")
        return path
    raise DesignError(
        f"unknown design {text!r}: give a shipped name ({', '.join(shipped_designs())}) "
        "or the path of a .toml design file"
    )


def load_design(name_or_path: str | Path) -> Design:
    """Load and validate a KS design.

    Parameters
    ----------
    name_or_path
        A shipped design name (see :func:`shipped_designs`) or a path to a TOML design file.

    Raises
    ------
    DesignError
        With the file, the key, the value and why, for any malformed or inconsistent file.
    """
    path = design_path(name_or_path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise DesignError(f"{path}: not valid TOML: {err}") from None
    except RecursionError:  # arrays or tables nested thousands deep
        raise DesignError(f"{path}: {NESTED_TOO_DEEP}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DesignError(f"{path}: cannot read the design file: {err}") from None
    return design_from_dict(raw, where=str(path))


def design_from_dict(raw: dict, where: str = "<dict>") -> Design:
    """Validate a design given as a (TOML-shaped) dictionary. Raises DesignError."""
    try:
        design = Design.model_validate(raw)
    except ValidationError as err:
        first = err.errors()[0]
        key = ".".join(str(p) for p in first["loc"]) or "<top>"
        value = first.get("input")
        shown = value if not isinstance(value, dict) else f"{{{', '.join(map(str, value))}}}"
        more = f" (and {err.error_count() - 1} more problems)" if err.error_count() > 1 else ""
        raise DesignError(f"{where}: key '{key}' = {shown!r}: {first['msg']}{more}") from None
    check_design(design, where)
    return design


def as_design(design: Design | str | Path) -> Design:
    """A design as given, or loaded from its name or path (:func:`load_design`)."""
    return design if isinstance(design, Design) else load_design(design)
