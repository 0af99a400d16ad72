"""The manoeuvres `bench trajectory` solves, by name: casadi-free, so the CLI's parser (and
`bench --help`) does not load the optimiser."""

SCENARIOS = ("damper", "damper-phase2", "swing-up", "jumper")
