from bench.verdict import Verdict


def test_no_measurements_is_not_a_pass():
    v = Verdict("s", "sil", 0, [])
    assert not v.passed
    assert "no measurements" in v.full_reason()
