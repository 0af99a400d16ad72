from bench.verdict import Verdict


def test_no_measurements_is_not_a_pass():
    v = Verdict("s", "sil", 0, [])
    assert not v.passed
    assert "no measurements" in v.full_reason()


def test_a_lost_firmware_fails_whatever_the_measurements():
    import numpy as np

    from bench.verdict import evaluate, parse_measurement

    class Src:
        def channel(self, ref):
            return np.arange(3.0), np.zeros(3)

        def unit(self, ref):
            return ""

        def scalar(self, ref):
            raise KeyError(ref)

    ok = evaluate([parse_measurement({"name": "m", "from": "max(plant.x)", "high": 1})], Src())
    assert ok[0].passed
    v = Verdict("s", "process", 0, ok, reason="firmware lost at t = 1.000 s", run_failed=True)
    assert not v.passed and v.full_reason().startswith("firmware lost")
