"""The live rerun dashboard of a HIL run (docs/dashboard.md).

    import dashboards
    dashboards.blueprint(parameters=None)        # the rerun blueprint, as data (live and bench view)
    lst = dashboards.RerunListener("runs/x", serve=True)   # a loop listener; saves runs/x/run.rrd
    dashboards.log_run("runs/x")                 # run.rrd for a finished run folder

Viewers are started by the bench, bound to 127.0.0.1 only (dashboards.viewer).

The names below are loaded on first use: the archive's Foxglove scene draws with
dashboards.geometry on every run, which must not import the listener, the replay and the viewer
(subprocess, sockets) with it.
"""

from bench.lazy import lazy_names

_WHERE = {"APP_ID": "layout", "TIMELINE": "layout", "blueprint": "layout",
          "RRD_FILE": "listener", "RerunListener": "listener", "log_run": "replay",
          "ViewerError": "viewer", "ViewerProcess": "viewer", "start_native": "viewer",
          "start_web": "viewer"}

__all__ = list(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
