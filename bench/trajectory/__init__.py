"""Optimal brachiation swings (issue 8): minimum-∫τ² by direct collocation, IPOPT via casadi.

    from bench.trajectory import scenarios, solve, report
    p = scenarios.parameters(overrides)            # FMU defaults + a parameter file
    pb = scenarios.build("damper", p)              # a Problem (frame: docs/trajectory.md)
    sol = solve.solve(pb)                          # 10 ms nodes; InfeasibleSwing names the limit
    traj = report.Trajectory.from_solution(pb, sol, p)
    traj.write(out_dir)                            # trajectory.csv, trajectory.json, trajectory.png

`bench trajectory damper|damper-phase2|swing-up|jumper --out DIR` is bench.trajectory.cli.
"""
