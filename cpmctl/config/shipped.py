"""The default config files shipped inside the package, and where a command finds its config.

``cpmctl/config/shipped/*.yaml`` are the repository's ``config/*.yaml`` (symbolic links in the
checkout, real files in a wheel: setuptools copies the content), so there is one definition of
each file. A command's default config is ``./config/NAME`` when the working directory has one
(the checkout, or a directory made by ``cpmctl init``), else the shipped copy; an explicit
``--config FILE`` is always taken as given. ``cpmctl init DIR`` writes editable copies.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from cpmctl.errors import CommandError

SHIPPED_DIR = Path(__file__).resolve().parent / "shipped"
# the files, as the package holds them (one definition: the folder); controller.yaml and
# emulator*.yaml name cpm.yaml relative to themselves, so they stay together in one folder
NAMES = tuple(sorted(p.name for p in SHIPPED_DIR.glob("*.yaml")))
LOCAL_DIR = "config"


def shipped_path(name: str) -> str:
    """The packaged copy of ``name`` (one of :data:`NAMES`)."""
    if name not in NAMES:
        raise CommandError(f"no shipped config named {name!r} (there are {', '.join(NAMES)})")
    # not .resolve()d: in a checkout the link's folder is where its relative references point
    return str(Path(__file__).parent / "shipped" / name)


def default_config(name: str, cwd: str | os.PathLike | None = None) -> str:
    """``config/NAME`` under the working directory (or ``cwd``) if it is there, else the shipped copy."""
    local = Path(cwd) if cwd is not None else Path()
    local = local / LOCAL_DIR / name
    return str(local) if local.is_file() else shipped_path(name)


def write_copies(directory: str | os.PathLike, force: bool = False) -> list[Path]:
    """Copy every shipped config into ``directory`` (created if missing). Existing files are
    kept unless ``force``: CommandError naming them. Returns the files written."""
    target = Path(directory)
    if target.exists() and not target.is_dir():
        raise CommandError(f"{target}: exists and is not a directory")
    existing = [n for n in NAMES if (target / n).exists()]
    if existing and not force:
        raise CommandError(f"{target}: already has {', '.join(existing)} (--force overwrites)")
    try:
        target.mkdir(parents=True, exist_ok=True)
        written = []
        for n in NAMES:
            dst = target / n
            shutil.copyfile(shipped_path(n), dst)  # follows the checkout's links: real files
            written.append(dst)
    except OSError as err:
        raise CommandError(f"{target}: cannot write the config copies: {err.strerror or err}") from None
    return written
