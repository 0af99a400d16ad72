"""sysid's branches of the bench's one error tree (bench/errors.py)."""

from bench.errors import RunFailure, UserInputError


class SysidError(UserInputError):
    """A problem with a log or an option, worded for the user (what and where): exit 2."""


class SysidFailure(RunFailure):
    """The work itself failed on valid input: a fit whose every start broke down, a simulation
    the plant could not complete, a fit that fails its own quality check: exit 1."""


class PoorFit(SysidFailure):
    """A fit that ran but fails its quality check (the model does not explain the log)."""
