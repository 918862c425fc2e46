"""``python -m pinilc.output.viz --parent PID``: the meshcat server process that
:class:`~pinilc.output.viz.server.MeshcatServer` starts
(:func:`~pinilc.output.viz.server._server_main`)."""

import sys

from pinilc.output.viz.server import _server_main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(_server_main())
