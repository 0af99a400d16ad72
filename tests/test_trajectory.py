"""bench.trajectory: the committed damper table, its open-loop catch in the plant FMU, the
generated C, the model against the FMU, and infeasible requests named."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from bench.trajectory import export_c, openloop, scenarios, solve
from bench.trajectory.model import USED_PARAMETERS, Chain
from bench.trajectory.report import COLUMNS, load

TABLE = export_c.TABLES_DIR / "damper"


@pytest.fixture(scope="module")
def table(fmu3_path):
    return load(TABLE)


def test_damper_table_open_loop_catches(table):
    """The table's torque, as duty at the plant's own ω2, brings jaw B to the catch point."""
    cols, summary = table
    params = summary["parameters"]
    cp = summary["catch_point"]
    res = openloop.run(cols, params, (cp["x"], cp["y"]), summary["problem"]["overshoot_speed_m_s"])
    # tolerance: the plant's capture radius less one 10 ms tick of travel at the catch speed
    assert res.tolerance == pytest.approx(0.5 * (params["jaw_opening"] - params["d_line"])
                                          - 0.01 * summary["problem"]["overshoot_speed_m_s"])
    assert res.miss <= res.tolerance, f"jaw {res.miss * 1e3:.1f} mm from the catch point"
    assert not res.collided
    assert res.caught


def test_damper_table_is_level_line_mirror_catch(table):
    """Start: jaw B on the line behind the damper; catch: on the line past it at the same d."""
    cols, s = table
    p = s["parameters"]
    ch = Chain.from_parameters(p)

    def jaw(i):
        t1, t2 = cols["theta1"][i], cols["theta2"][i]
        return (ch.l1 * math.sin(t1) + ch.l2 * math.sin(t1 + t2),
                -ch.l1 * math.cos(t1) - ch.l2 * math.cos(t1 + t2))
    x0, y0 = jaw(0)
    x1, y1 = jaw(-1)
    d = s["catch_distance_m"]
    assert (x0, y0) == pytest.approx((-d, p["line_y"]), abs=1e-6)
    assert (x1, y1) == pytest.approx((d, p["line_y"]), abs=1e-6)
    assert (s["catch_point"]["x"], s["catch_point"]["y"]) == pytest.approx((d, p["line_y"]))
    assert d > p["obstacle_x"] + 0.5 * p["obstacle_length"] + 0.5 * p["jaw_opening"]
    assert abs(cols["omega1"][0]) < 1e-9 and abs(cols["omega2"][0]) < 1e-9  # at rest
    assert np.allclose(np.diff(cols["t"]), 0.01)


def test_generated_c_matches_committed_table():
    """firmware/brachiator/gen is what export_c makes of the committed table (not hand-edited)."""
    for name, text in export_c.render().items():
        on_disk = (export_c.GEN_DIR / name).read_text()
        assert on_disk == text, f"{name} is stale: run `{export_c.DAMPER_COMMAND}`"
    assert export_c.DAMPER_COMMAND in (export_c.GEN_DIR / "traj_damper.c").read_text()


def test_committed_table_is_current(table):
    """Re-solving with today's plant defaults gives the committed table: a stale one fails."""
    cols, summary = table
    p = scenarios.parameters()
    assert {k: p[k] for k in USED_PARAMETERS} == summary["parameters"], \
        f"plant defaults changed: run `{export_c.DAMPER_COMMAND}`"
    sol = solve.solve(scenarios.build("damper", p))
    assert len(sol.t) == len(cols["t"])
    assert np.max(np.abs(sol.x[0] - cols["theta1"])) < 1e-4
    assert np.max(np.abs(sol.x[1] - cols["theta2"])) < 1e-4
    assert np.max(np.abs(sol.tau - cols["tau"])) < 1e-3
    assert sol.cost == pytest.approx(summary["cost_N2m2s"], rel=1e-5)


def test_model_matches_plant_fmu(make_plant):
    """The optimiser's dynamics, friction and motor = the FMU's, on a driven swing (RK4)."""
    from bench.trajectory.model import Motor

    p = scenarios.parameters()
    ch, mo = Chain.from_parameters(p), Motor.from_parameters(p)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    tau = mo.torque(u, x[3])
    f = ca.Function("f", [x, u], [ca.vertcat(x[2:4], ch.accelerations(x[0:2], x[2:4], tau))])
    x0 = np.array([0.4, -0.3, 0.0, 0.0])
    plant = make_plant(step=1e-3, parameters={"theta1_0": x0[0], "theta2_0": x0[1],
                                              "obstacle_length": 0.0})
    plant.set_inputs({"motor_enable": True})
    xs, h = x0.copy(), 1e-3 / 4        # the FMU's 0.25 ms RK4 sub-steps
    for k in range(800):
        duty = 0.1 * math.sin(2 * math.pi * 1.5 * k * 1e-3)
        plant.set_inputs({"motor_duty": duty})
        plant.step()
        for _ in range(4):
            k1 = np.asarray(f(xs, duty)).ravel()
            k2 = np.asarray(f(xs + h / 2 * k1, duty)).ravel()
            k3 = np.asarray(f(xs + h / 2 * k2, duty)).ravel()
            k4 = np.asarray(f(xs + h * k3, duty)).ravel()
            xs = xs + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    out = plant.get(["theta1", "theta2", "omega1", "omega2"])
    assert max(abs(out["omega1"]), abs(out["omega2"])) > 0.5   # it did swing
    # only the Coulomb ramp differs (tanh vs the plant's linear ramp within omega_th)
    assert [out[k] for k in ("theta1", "theta2", "omega1", "omega2")] == \
        pytest.approx(list(xs), abs=1e-4)


def test_too_long_damper_names_clearance():
    p = scenarios.parameters({"obstacle_length": 2.5})
    with pytest.raises(solve.InfeasibleSwing) as exc:
        solve.solve(scenarios.build("damper", p))
    assert "damper clearance" in str(exc.value) and "reach" in str(exc.value)


def test_tight_current_limit_is_named():
    """A controller that gives 1 A cannot swing the robot: the current limit is named."""
    p = scenarios.parameters({"I_peak": 1.0, "I_cont": 0.5})
    with pytest.raises(solve.InfeasibleSwing) as exc:
        solve.solve(scenarios.build("damper", p), coarse_only=True)
    assert "peak current" in str(exc.value)
    assert "IPOPT" not in str(exc.value).split("(")[0]
