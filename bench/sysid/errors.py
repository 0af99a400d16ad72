"""The errors sysid raises: the user's mistakes (exit 2) and failures of the work itself (exit 1)."""


class SysidError(ValueError):
    """A problem with a log or an option, worded for the user (what and where)."""


class SysidFailure(RuntimeError):
    """The work itself failed on valid input: a fit whose every start broke down, a simulation
    the plant could not complete."""
