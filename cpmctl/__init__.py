"""cpmctl: robust transverse-feedback-linearization path following for the Clearpath Manipulator.

``cpmctl.__version__`` is the one definition of the package version (pyproject.toml reads it);
:class:`cpmctl.client.Client` is the Python client of a running daemon's control socket.
"""

__version__ = "0.1.0"
