# HIL tests of this repository's firmware on the brachiator bench (README.md). The same steps as
# .github/workflows/hil.yml, line for line (the bench's tests/test_example_firmware_repo.py runs them).
hil:
  image: python:3.11   # gcc, make and git are there; cmake comes with the bench's build
  variables:
    # Where the bench comes from: a git URL (pin a tag or a commit), a path or a wheel.
    BENCH_SPEC: git+https://gitlab.com/your-group/brachiator-bench.git@main
    # every built-in scenario; the broken build must fail those its PID acts on
    SCENARIOS: damper position-step-10 position-step-20 position-step-40 dither-2 dither-2.5 dither-3 free-release
    BROKEN_SCENARIOS: position-step-10 dither-2.5
  script:
    - python3 -m venv .venv
    - .venv/bin/python -m pip install "$BENCH_SPEC"
    - make BENCH=.venv/bin/bench
    - .venv/bin/bench run-suite $SCENARIOS --firmware "exec:./build/my_fw --port {port} {set}" --out runs/hil --junit junit.xml
    # The suite must fail a known-broken build (a negated gain): exit 1, failures in its JUnit.
    - make broken BENCH=.venv/bin/bench
    - rc=0; .venv/bin/bench run-suite $BROKEN_SCENARIOS --firmware "exec:./build/my_fw-broken --port {port} {set}" --out runs/broken --junit junit-broken.xml || rc=$?; test "$rc" -eq 1
  artifacts:
    when: always
    paths: [runs/, junit.xml, junit-broken.xml]
    reports:
      junit: junit.xml
