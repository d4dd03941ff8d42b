"""An env worker process: ``python -m mood_cli.env_worker ENV_ID FD``.

:class:`~mood_cli.environments.RealEnv` with ``workers > 1`` starts one per worker. It holds an
:class:`~mood_cli.environments.Envs`, says ``("ok", None)`` when ready, and answers the parent's
``(method, args)`` messages on the socket ``FD`` with ``("ok", result)`` or ``("error", message)``
until it gets ``("close", ())``.
The messages are pickles between two processes of the same run, never read from a file.
"""

from __future__ import annotations

import sys
from multiprocessing.connection import Connection

from .environments import Envs

__all__ = ["serve"]


def serve(env_id: str, conn: Connection) -> None:
    """Run the parent's ``Envs`` calls until it says close (or goes away)."""
    envs = Envs(env_id)
    try:
        conn.send(("ok", None))  # ready: the parent waits for this before it starts the clock
        while True:
            cmd, args = conn.recv()
            if cmd == "close":
                return
            try:
                conn.send(("ok", getattr(envs, cmd)(*args)))
            except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    except (EOFError, OSError, KeyboardInterrupt):  # the parent went away or Ctrl-C hit the process group
        return
    finally:
        envs.close()
        conn.close()


if __name__ == "__main__":
    serve(sys.argv[1], Connection(int(sys.argv[2])))
