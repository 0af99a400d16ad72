"""bench.loop.fault_timers: when a transport fault may eat frames (the conversation then waits
only answer_timeout, whatever the firmware's liveness)."""

from bench.loop.fault_timers import FaultTimers


def test_transport_fault_on_follows_the_transport_windows_only():
    windows = [(0.10, 0.30, "drop", "link", "transport"), (0.20, 0.50, "delay", "link", "transport"),
               (0.00, 1.00, "stuck", "imu1", "sensor")]
    timers = FaultTimers(link=None, windows=windows)
    seen, events = [], []
    for k in range(70):
        t = k / 100
        timers.due(t, lambda t, kind, **info: events.append((t, kind, info["fault"])))
        seen.append(timers.transport_fault_on())
    # on from the first transport window's start to the last one's end, overlaps included;
    # the sensor window, open throughout, never makes frames lossy
    assert seen == [10 <= k < 50 for k in range(70)]
    assert [e[1:] for e in events] == [("fault_start", "stuck"), ("fault_start", "drop"),
                                       ("fault_start", "delay"), ("fault_end", "drop"),
                                       ("fault_end", "delay")]
