"""The built-in transports' names, in declaration order: what a scenario's [transport] `name`
may be, known without building the option tables (bench.transports.options declares each
transport's options and checks its table against this tuple when it is imported)."""

TRANSPORT_NAMES: tuple[str, ...] = ("serial", "zenoh", "can", "inproc")
