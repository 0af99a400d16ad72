"""The live rerun dashboard of a HIL run (docs/dashboard.md).

    import dashboards
    dashboards.blueprint(parameters=None)        # the rerun blueprint, as data (live and bench view)
    lst = dashboards.RerunListener("runs/x", serve=True)   # a loop listener; saves runs/x/run.rrd
    dashboards.log_run("runs/x")                 # run.rrd for a finished run folder

Viewers are started by the bench, bound to 127.0.0.1 only (dashboards.viewer).

The names below are loaded on first use: a command that needs one part (the layout's blueprint,
the replay) does not import the others (the viewer's subprocess and sockets) with it. A run
imports no part of this package: the archive's Foxglove scene draws with bench.drawing.
"""

from bench.lazy import lazy_names

_WHERE = {"APP_ID": "layout", "TIMELINE": "layout", "blueprint": "layout",
          "RRD_FILE": "listener", "RerunListener": "listener", "log_run": "replay",
          "ViewerError": "viewer", "ViewerProcess": "viewer", "start_native": "viewer",
          "start_web": "viewer"}

__all__ = list(_WHERE)


__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
