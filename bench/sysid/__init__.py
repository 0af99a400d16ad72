"""System identification: the experiments of ROBOT.md §10 (pendulum release, double-pendulum
release, motor step, gripper load), each able to simulate itself on the bench and to estimate
plant parameters from a log. See docs/sysid.md."""
