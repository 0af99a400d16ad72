"""The live dashboard (dashboards/): a sil run logged through RerunListener, its run.rrd verified
by the rerun CLI and read back chunk by chunk; the robot's drawing; the blueprint; log_run of a
finished run folder; the viewers' loopback binding; `bench view` without a display; what reaches a
viewer's gRPC server (a headless rerun client saves it), and in which order."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

import dashboards
from bench import drawing as G
from dashboards import layout as L
from dashboards import viewer as V

REPO = Path(__file__).resolve().parents[1]


def _run(name: str, out: Path):
    """A run the way `bench run --viewer` makes it: bench.run logs run.rrd live through its
    RerunListener (here with no viewer)."""
    from bench.run import run_scenario
    from bench.scenario import load
    return run_scenario(load(REPO / "scenarios" / f"{name}.toml"), "sil", out,
                        dashboard={"spawn": False, "serve": False})


@pytest.fixture(scope="module")
def damper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("damper")
    _run("damper", out)
    return out


def read_series(rrd: Path) -> dict[str, tuple[np.ndarray, list]]:
    """entity path -> (bench time s, [row values]) of every temporal chunk, time-sorted."""
    from rerun.chunk import RrdReader
    got: dict[str, tuple[list, list]] = {}
    for c in RrdReader(rrd).stream():
        if c.is_static:
            continue
        rb = c.to_record_batch()
        names = rb.schema.names
        if L.TIMELINE not in names:
            continue
        t = rb.column(names.index(L.TIMELINE)).cast("int64").to_numpy() * 1e-9
        data = [n for n in names if ":" in n]     # component columns; other timelines have none
        data.sort(key=lambda n: not n.endswith((":text", ":scalars", ":state", ":strips")))
        col = rb.column(names.index(data[0])).to_pylist() if data else [None] * len(t)
        ts, vs = got.setdefault(c.entity_path.lstrip("/"), ([], []))
        ts.extend(t.tolist())
        vs.extend(col)
    out = {}
    for k, (ts, vs) in got.items():
        order = np.argsort(ts, kind="stable")
        out[k] = (np.asarray(ts)[order], [vs[i] for i in order])
    return out


def test_damper_rrd_verifies_clean_with_the_rerun_cli(damper_run):
    rrd = damper_run / dashboards.RRD_FILE
    assert rrd.is_file() and rrd.stat().st_size > 0
    done = subprocess.run([V.rerun_program(), "rrd", "verify", str(rrd)], capture_output=True,
                          text=True, env=V.child_env(), timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "verified without error" in (done.stdout + done.stderr)


def test_damper_rrd_holds_the_runs_channels_on_bench_time(damper_run):
    from bench.record import load_run
    rec = load_run(damper_run)
    series = read_series(damper_run / dashboards.RRD_FILE)
    t_plant, theta1 = rec.channel("plant.theta1")
    t, v = series["angles/theta1/truth"]
    np.testing.assert_array_equal(t, np.round(t_plant * 1e9) * 1e-9)   # every frame, ns timeline
    np.testing.assert_allclose([x[0] for x in v], theta1 * 180 / math.pi, rtol=0, atol=1e-12)
    t_tel, est = rec.channel("telemetry.est_theta2")
    t, v = series["angles/theta2/estimate"]
    assert len(t) == len(t_tel)
    np.testing.assert_allclose([x[0] for x in v], est * 180 / math.pi, atol=1e-12)
    # every declared series and the robot's parts are there, one drawing per plant frame
    for s in L.SERIES:
        assert s.path in series, s.path
    for path in (L.LINKS, L.JOINTS, L.GRIPPER_A, L.GRIPPER_B, L.IR_BEAM):
        assert len(series[path][0]) == len(t_plant), path
    # the current limit is the plant's own I2t limit at each frame
    _, i_lim = rec.channel("plant.I_limit")
    np.testing.assert_allclose([x[0] for x in series["motor/current/limit_high"][1]], i_lim)


def test_damper_rrd_carries_the_state_machine_events_and_blueprint(damper_run):
    from rerun.chunk import RrdReader
    from bench.record import load_run
    rec = load_run(damper_run)
    series = read_series(damper_run / dashboards.RRD_FILE)
    states = [e for e in rec.events if e["kind"] == "state"]
    t, v = series[L.FSM]
    assert [x[0] for x in v] == [e["state"] for e in states]
    np.testing.assert_allclose(t, [e["t"] for e in states], atol=1e-9)
    texts = [x[0] for x in series[L.EVENTS][1]]
    assert any(s.startswith("run_end") for s in texts)
    for e in rec.events:
        if e["kind"] != "state":
            assert any(s.startswith(e["kind"]) for s in texts), e
    assert RrdReader(damper_run / dashboards.RRD_FILE).blueprints(), "no blueprint in the .rrd"


def test_verdict_panel_shows_every_measurement(damper_run):
    from rerun.chunk import RrdReader
    verdict = json.loads((damper_run / "verdict.json").read_text())
    docs = []
    for c in RrdReader(damper_run / dashboards.RRD_FILE).stream():
        if c.entity_path.lstrip("/") == L.VERDICT:
            rb = c.to_record_batch()
            for n in rb.schema.names:
                if n.endswith("TextDocument:text"):
                    docs += [x[0] for x in rb.column(rb.schema.names.index(n)).to_pylist()]
    text = docs[-1]     # the last one written: the verdict, not the "in progress" note
    assert ("PASSED" if verdict["passed"] else "FAILED") in text
    for m in verdict["measurements"]:
        assert f"| {m['name']} |" in text


def test_log_run_rewrites_the_same_channels_from_the_record(damper_run, tmp_path):
    out = dashboards.log_run(damper_run, tmp_path / "again.rrd")
    live = read_series(damper_run / dashboards.RRD_FILE)
    again = read_series(out)
    for path in ("angles/theta1/truth", "motor/current/actual", "sensors/adc/ir_adc", L.FSM):
        np.testing.assert_array_equal(live[path][0], again[path][0])
        assert live[path][1] == again[path][1], path
    np.testing.assert_allclose(np.asarray(live[L.LINKS][1][-1]), np.asarray(again[L.LINKS][1][-1]))


def test_log_run_refuses_a_folder_that_is_not_a_run(tmp_path):
    from bench.errors import UserInputError
    with pytest.raises(UserInputError, match="no run.mcap"):
        dashboards.log_run(tmp_path)


def test_a_run_writes_run_rrd_only_when_asked(tmp_path):
    """The archive is the run's record; rerun's .rrd is made from it on request (--rrd), the
    same channels as the live listener draws, and a plain run neither writes it nor loads rerun."""
    from bench.run import run_scenario
    from bench.scenario import load
    scn = load(REPO / "scenarios" / "position-step-10.toml").with_overrides(["scenario.duration=0.5"])
    run_scenario(scn, "sil", tmp_path / "plain")
    assert not (tmp_path / "plain" / dashboards.RRD_FILE).exists()
    run_scenario(scn, "sil", tmp_path / "asked", rrd=True)
    run_scenario(scn, "sil", tmp_path / "live", dashboard={"spawn": False, "serve": False})
    asked = read_series(tmp_path / "asked" / dashboards.RRD_FILE)
    live = read_series(tmp_path / "live" / dashboards.RRD_FILE)
    for path in ("angles/theta1/truth", "sensors/adc/ir_adc", L.FSM):
        np.testing.assert_array_equal(asked[path][0], live[path][0])
        assert asked[path][1] == live[path][1], path


# -- the drawing ------------------------------------------------------------------------------------
def _cols(**kw):
    return {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in kw.items()}


def test_links_are_drawn_through_the_plants_joint_positions_mirrored_for_the_screen():
    cols = _cols(gripperA_x=0.0, gripperA_y=0.0, elbow_x=0.3, elbow_y=-0.7, ee_x=1.1, ee_y=-0.2)
    pts = G.links(cols)
    np.testing.assert_array_equal(pts[0], [[0.0, 0.0], [0.3, 0.7], [1.1, 0.2]])


def test_gripper_fingers_open_by_the_servo_position_and_colour_by_state():
    p = G.plant_parameters()
    centre = np.array([[1.0, 0.05], [1.0, 0.05], [1.0, 0.05]])
    pos = np.array([0.0, 1.0, 1.0 - p["d_line"] / p["jaw_opening"]])
    strips, colours = G.gripper(centre, pos, np.array([0.0, 0.0, 1.0]), p)
    gaps = strips[1::2, 0, 0] - strips[0::2, 0, 0]
    np.testing.assert_allclose(gaps, p["jaw_opening"] * (1 - pos))
    assert [tuple(c) for c in colours[::2]] == [L.OPEN_COLOUR, L.CLOSED_COLOUR, L.HOLDING_COLOUR]


def test_ir_beam_goes_from_clear_to_blocked_colour_with_the_adc_level():
    p = G.plant_parameters()
    strips, colours = G.ir_beam(np.zeros((2, 2)), np.array([1.0, 0.0]), p, 0.03)
    assert tuple(colours[0]) == L.BEAM_CLEAR and tuple(colours[1]) == L.BEAM_BLOCKED
    np.testing.assert_allclose(strips[0, :, 1], [-0.03, -0.03])      # beam_height above, mirrored


def test_scenario_parameters_override_the_fmu_defaults_and_move_the_damper():
    p = G.plant_parameters({"obstacle_x": 1.5, "obstacle_length": 0.2, "file": "x.toml"})
    scene = G.static_scene(p)
    xs = scene["damper"][:, 0]
    assert xs.min() == pytest.approx(1.4) and xs.max() == pytest.approx(1.6)
    (x0, x1), _ = L.robot_bounds(p)
    assert x0 < -p["l1"] - p["l2"] and x1 > 1.6


def test_blueprint_is_data_and_saves_as_rbl(tmp_path):
    import rerun.blueprint as rrb
    bp = dashboards.blueprint()
    assert isinstance(bp, rrb.Blueprint)
    bp.save(dashboards.APP_ID, str(tmp_path / "d.rbl"))
    assert (tmp_path / "d.rbl").stat().st_size > 0


# -- viewers: loopback only, clear errors ------------------------------------------------------------
def _listening_addresses(port: int) -> set[str]:
    text = subprocess.run(["ss", "-ltnH"], capture_output=True, text=True).stdout
    return {line.split()[3].rsplit(":", 1)[0] for line in text.splitlines()
            if line.split() and line.split()[3].endswith(f":{port}")}


def test_web_viewer_binds_loopback_only(tmp_path):
    proc = V.start_web(web_port=0, log_path=tmp_path / "rerun.log")
    try:
        assert _listening_addresses(proc.web_port) == {"127.0.0.1"}
        assert _listening_addresses(proc.grpc_port) == {"127.0.0.1"}
        assert proc.url.startswith(f"http://127.0.0.1:{proc.web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1")
    finally:
        proc.stop()
    assert not proc.alive()


def test_native_viewer_without_a_display_is_a_clear_error_before_any_work(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(V.ViewerError, match="no display"):
        dashboards.RerunListener(tmp_path / "x", spawn=True)
    assert not (tmp_path / "x" / dashboards.RRD_FILE).exists()


def test_bench_view_without_a_display_exits_2(damper_run, monkeypatch, capsys):
    from bench import cli
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if "bench.view_cli" not in cli.COMMAND_MODULES:     # until the coordinator registers it
        monkeypatch.setattr(cli, "COMMAND_MODULES", [*cli.COMMAND_MODULES, "bench.view_cli"])
    assert cli.main(["view", str(damper_run)]) == 2
    assert "no display" in capsys.readouterr().err


# -- the first view: the viewer first, the run over gRPC, the blueprint before the data ----------------
def _saved_view(served, tmp_path: Path, done_line: str) -> Path:
    """Connect a headless rerun client to the served viewer once its URL is out; what the
    viewer's server sent it, after the command printed done_line."""
    from tests.dashboard_clients import StreamSaver, grpc_url_of
    saver = StreamSaver(grpc_url_of(served.wait_url(60)), tmp_path / "got.rrd",
                        tmp_path / "saver.log")
    try:
        served.wait_line(done_line, 120)
        saver.wait_quiet(quiet_s=2.0)
    finally:
        saver.stop()
    return saver.path


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_bench_view_sends_a_recorded_run_to_a_viewer_given_no_file_blueprint_first(damper_run,
                                                                                  tmp_path):
    """rerun's server spins a core while it serves a file it loaded itself (on a busy host the
    first view stayed empty for ~50 s): `bench view` gives it none and sends the run over gRPC,
    the dashboard's blueprint before the data."""
    from tests.dashboard_clients import (bench_command, command_line, grpc_url_of, rerun_serving,
                                         served_command, store_kinds)
    with served_command(bench_command("view", str(damper_run), "--serve", "--web-port", "0"),
                        cwd=REPO) as served:
        server = rerun_serving(urlparse(grpc_url_of(served.wait_url(60))).port)
        args = command_line(server)
        assert args and not [a for a in args if a.endswith((".rrd", ".rbl"))], args
        got = _saved_view(served, tmp_path, "sent to the viewer")
    kinds = store_kinds(got)
    assert kinds[:1] == ["Blueprint"] and "Recording" in kinds, kinds
    sent, want = read_series(got), read_series(damper_run / dashboards.RRD_FILE)
    for path in ("angles/theta1/truth", "motor/current/limit_high", L.LINKS, L.FSM):
        np.testing.assert_array_equal(sent[path][0], want[path][0])
        assert sent[path][1] == want[path][1], path


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_bench_view_announces_the_viewer_before_it_logs_the_run_into_it(damper_run, tmp_path):
    """A run without run.rrd: the URL first (a browser loads the web viewer meanwhile), then the
    run logged into the viewer as run.rrd is written."""
    from tests.dashboard_clients import bench_command, served_command
    run = tmp_path / "run"
    shutil.copytree(damper_run, run)
    (run / dashboards.RRD_FILE).unlink()
    with served_command(bench_command("view", str(run), "--serve", "--web-port", "0"),
                        cwd=REPO) as served:
        got = _saved_view(served, tmp_path, "written from the record")
    texts = [line for _, line in served.lines]
    url = next(i for i, line in enumerate(texts) if line.startswith("web viewer: "))
    written = next(i for i, line in enumerate(texts) if "written from the record" in line)
    assert url < written, texts
    sent, want = read_series(got), read_series(run / dashboards.RRD_FILE)
    np.testing.assert_array_equal(sent["angles/theta1/truth"][0], want["angles/theta1/truth"][0])
    assert sent["angles/theta1/truth"][1] == want["angles/theta1/truth"][1]


def test_live_web_viewer_is_announced_before_rerun_is_loaded(tmp_path, monkeypatch):
    """`bench run --serve` prints the URL as soon as the viewer listens, before the listener
    imports rerun and builds the blueprint (≈ 3 s on a busy host)."""
    order = []
    real = L.blueprint
    monkeypatch.setattr(L, "blueprint", lambda *a, **k: (order.append("blueprint"), real(*a, **k))[1])
    lst = dashboards.RerunListener(tmp_path / "x", serve=True, web_port=0,
                                   on_viewer=lambda v: order.append(v.url))
    try:
        assert order == [lst.viewer.url, "blueprint"]
    finally:
        lst.close()
        lst.stop_viewer()
