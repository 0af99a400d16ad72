"""The live rerun dashboard of a HIL run (docs/dashboard.md).

    import dashboards
    dashboards.blueprint(parameters=None)        # the rerun blueprint, as data (live and bench view)
    lst = dashboards.RerunListener("runs/x", serve=True)   # a loop listener; saves runs/x/run.rrd
    dashboards.log_run("runs/x")                 # run.rrd for a finished run folder

Viewers are started by the bench, bound to 127.0.0.1 only (dashboards.viewer).
"""

from dashboards.layout import APP_ID, TIMELINE, blueprint
from dashboards.listener import RRD_FILE, RerunListener
from dashboards.replay import log_run
from dashboards.viewer import ViewerError, ViewerProcess, start_native, start_web

__all__ = ["APP_ID", "TIMELINE", "RRD_FILE", "blueprint", "RerunListener", "log_run", "ViewerError",
           "ViewerProcess", "start_native", "start_web"]
