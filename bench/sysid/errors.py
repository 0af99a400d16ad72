"""The one error type sysid raises for bad logs or bad options (the CLI turns it into exit 2)."""


class SysidError(ValueError):
    """A problem with a log or an option, worded for the user (what and where)."""
