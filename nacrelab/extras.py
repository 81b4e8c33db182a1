"""Which extra a command needs, and the one line that says so where it is not installed.

`pip install nacrelab` is the client: `nacrelab.client` and the commands that talk to a running
service. Running the engine needs the `engine` extra, serving it the `server` extra (pyproject.toml
says what each holds: the installed package's metadata is read here, never a copy of the list).
Standard library only: it runs on the lightest install, before any command imports its libraries.
"""

from __future__ import annotations

import importlib.util
import re
from importlib import metadata

DIST = "nacrelab"

#: command -> the extra it needs (a command not listed needs the base install only)
NEEDS = {"simulate": "engine", "serve": "server", "worker": "server", "user": "server",
         "worker-token": "server", "verify": "server"}

# a requirement as a wheel's metadata writes it: `numba==0.68.1; extra == "engine"`,
# `nacrelab[engine]; extra == "server"`
_REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?[^;]*(?:;\s*(.*))?$")
_NAMED = 4  # missing distributions a message names (the rest counted): one short line
_EXTRA_MARKER = re.compile(r"""^extra\s*==\s*["']([^"']+)["']$""")


def install_hint(extra: str) -> str:
    return f'pip install "{DIST}[{extra}]"'


def distributions(extra: str, requires: list[str] | None = None) -> list[str]:
    """The distributions the extra adds to the base install, in metadata order, an extra it names
    (`nacrelab[engine]` in `server`) expanded; [] where the package's metadata is not installed
    (a source checkout run without `pip install`)."""
    if requires is None:
        try:
            requires = metadata.requires(DIST) or []
        except metadata.PackageNotFoundError:
            return []
    out: list[str] = []
    for text in requires:
        m = _REQUIREMENT.match(text)
        if m is None:
            continue
        name, inner, marker = m.group(1), m.group(2), (m.group(3) or "").strip()
        wanted = _EXTRA_MARKER.match(marker)
        if wanted is None or wanted.group(1) != extra:
            continue
        if name.lower() == DIST:  # the project's own extra, named by another
            for sub in (inner or "").split(","):
                out += [d for d in distributions(sub.strip(), requires) if d not in out]
        elif name not in out:
            out.append(name)
    return out


def missing(extra: str) -> list[str]:
    """The extra's distributions that are not installed."""
    absent = []
    for name in distributions(extra):
        try:
            metadata.version(name)
        except metadata.PackageNotFoundError:
            absent.append(name)
    return absent


def problem(command: str) -> str | None:
    """What `nacrelab <command>` lacks, as one line, or None when it can run."""
    extra = NEEDS.get(command)
    if extra is None:
        return None
    absent = missing(extra)
    if not absent:
        return None
    named = ", ".join(absent[:_NAMED]) + (f" and {len(absent) - _NAMED} more" if len(absent) > _NAMED else "")
    return f"needs the {extra} extra (not installed: {named}): {install_hint(extra)}"


def module_problem(command: str, exc: ModuleNotFoundError) -> str | None:
    """The same line for an import that failed while the command ran (a checkout run without its
    metadata), None where the command needs no extra or the module's package exists (a missing
    submodule of an installed package is a defect, not a missing extra)."""
    extra = NEEDS.get(command)
    top = (exc.name or "").split(".")[0]
    if extra is None or not top or importlib.util.find_spec(top) is not None:
        return None
    return f"needs the {extra} extra (cannot import {top}): {install_hint(extra)}"
