"""Errors the CLI prints as one line (exit status 2).

In a module of their own, not in cli.py: under ``python -m swarm_mission.gcs.cli`` cli.py runs as
``__main__``, a second copy of the module, and a class defined there would not be the one the
commands raise.
"""


class UserError(Exception):
    """A problem the user can fix (unreachable vehicle, bad argument): printed as one line."""
