"""The emulator's clock modes and serving transports: the one definition, importable without numba
(the CLI builds its parser from these)."""

from cpmctl.transport.kinds import SERVED

LOCKSTEP = "lockstep"  # the plant advances one control period per voltage command
REALTIME = "realtime"  # the plant runs on the wall clock
CLOCKS = (LOCKSTEP, REALTIME)
TRANSPORTS = SERVED  # what `cpmctl emulator --transport` serves, from the one table of transport kinds
