"""A finished run in rerun: log_run writes a run folder (run.mcap, verdict.json, scenario.toml) as
DIR/run.rrd with the dashboard's blueprint, through the same listener code as a live run (and into
a running viewer as it goes, with viewer=); send_rrd sends an existing .rrd to a running viewer.

Both reach the viewer over its gRPC server, never as a file it loads (dashboards/viewer.py)."""

from __future__ import annotations

import json
from pathlib import Path

from dashboards.listener import RRD_FILE, RerunListener


def _scenario(run_dir: Path):
    """The run's resolved scenario.toml, or None if it has none."""
    path = Path(run_dir) / "scenario.toml"
    if not path.is_file():
        return None
    from bench.scenario import load
    return load(path)


def run_parameters(run_dir: Path) -> dict:
    """The run's plant parameters from its resolved scenario.toml ({} if it has none)."""
    scn = _scenario(run_dir)
    return scn.plant_parameters if scn is not None else {}


def log_run(run_dir, out=None, *, allow_partial: bool = False, **listener_options) -> Path:
    """Write the run's .rrd (default DIR/run.rrd; never over its inputs) and return its path.
    A partial record is refused unless allow_partial (bench.record.open_run). Extra keywords go
    to RerunListener (viewer= a running viewer that fills as the file is written, spawn=, ...)."""
    from bench.files import check_output_file
    from bench.record import load_run
    run_dir = Path(run_dir)
    rec = load_run(run_dir, allow_partial=allow_partial)   # RecordError (exit 2): not a run folder
    out = Path(out) if out is not None else run_dir / RRD_FILE
    from bench.loop.schema import ARCHIVE_FILE, SCENARIO_FILE, VERDICT_FILE
    inputs = [run_dir / n for n in (ARCHIVE_FILE, VERDICT_FILE, SCENARIO_FILE)]
    check_output_file(out, flag="--out", inputs=[p for p in inputs if p.exists()])
    verdict_path = run_dir / "verdict.json"
    verdict = json.loads(verdict_path.read_text()) if verdict_path.is_file() else None
    title = f"{verdict['scenario']} @ {verdict['firmware']}" if verdict else run_dir.name
    from dashboards.layout import limit_lines
    scn = _scenario(run_dir)
    lst = RerunListener(out, parameters=scn.plant_parameters if scn else {}, title=title,
                        limits=limit_lines(scn.measurements, scn.duration) if scn else (),
                        **listener_options)
    groups = {g: rec.group_names(g) for g in rec.groups()}
    lst.start(groups, dict(rec.units), {"telemetry.fsm_state": rec.choices("telemetry.fsm_state")})
    lst.log_blocks({g: rec.group(g) for g in groups})
    for e in rec.events:
        if e["kind"] != "state":     # the listener draws the state machine from the telemetry
            lst.event(e["t"], e["kind"], {k: v for k, v in e.items() if k not in ("t", "kind")})
    if verdict is not None:
        lst.verdict(verdict)
    lst.close()
    return out


def send_rrd(rrd, viewer, parameters=None) -> None:
    """Send an .rrd's recording to a running viewer (dashboards.viewer.ViewerProcess) over its
    gRPC server: the dashboard's blueprint (`parameters`: the run's plant parameters) first, then
    the recording's chunks in file order; returns when they are sent (the server keeps them for
    a browser that connects later)."""
    import rerun as rr
    from rerun.chunk import RrdReader
    from dashboards.layout import APP_ID, blueprint
    rec = rr.RecordingStream(APP_ID)
    rec.set_sinks(rr.GrpcSink(viewer.grpc_url), default_blueprint=blueprint(parameters))
    rec.send_chunks(RrdReader(rrd).stream())   # a stream also reads an .rrd without a footer
    rec.flush()
    rec.disconnect()
