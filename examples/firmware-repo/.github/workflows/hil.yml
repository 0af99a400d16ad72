# HIL tests of this repository's firmware on the brachiator bench (README.md). The same steps as
# .gitlab-ci.yml, line for line (the bench's tests/test_example_firmware_repo.py runs them).
name: hil
on: [push, pull_request]
permissions:
  contents: read
  checks: write          # the JUnit report as a check run
env:
  # Where the bench comes from: a git URL (pin a tag or a commit), a path or a wheel.
  BENCH_SPEC: git+https://github.com/your-org/brachiator-bench@main
  # every built-in scenario; the broken build must fail those its PID acts on
  SCENARIOS: damper position-step-10 position-step-20 position-step-40 dither-2 dither-2.5 dither-3 free-release
  BROKEN_SCENARIOS: position-step-10 dither-2.5
jobs:
  hil:
    runs-on: ubuntu-latest   # gcc, make and git are there; cmake comes with the bench's build
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11"}
      - run: python3 -m venv .venv
      - run: .venv/bin/python -m pip install "$BENCH_SPEC"
      - run: make BENCH=.venv/bin/bench
      - run: .venv/bin/bench run-suite $SCENARIOS --firmware "exec:./build/my_fw --port {port} {set}" --out runs/hil --junit junit.xml
      # The suite must fail a known-broken build (a negated gain): exit 1, failures in its JUnit.
      - run: make broken BENCH=.venv/bin/bench
      - run: rc=0; .venv/bin/bench run-suite $BROKEN_SCENARIOS --firmware "exec:./build/my_fw-broken --port {port} {set}" --out runs/broken --junit junit-broken.xml || rc=$?; test "$rc" -eq 1
      - uses: mikepenz/action-junit-report@v5
        if: always()
        with: {report_paths: junit.xml}
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: hil-runs
          path: |
            runs/
            junit*.xml
