"""`python -m cpmctl` is the `cpmctl` command."""

from cpmctl.cli import _entry

_entry()
