# A CI job that runs the bench's built-in scenarios against the reference firmware and publishes
# the verdicts as JUnit. Copy into .github/workflows/ of a firmware repository and point
# --firmware at your own build (e.g. serial:/dev/ttyACM0 on a self-hosted runner with the board).
name: hil
on: [push, pull_request]
jobs:
  hil:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with: {python-version: "3.11"}
      - run: make setup fmu firmware
      - run: >
          .venv/bin/bench run-suite damper position-step-10 position-step-20 position-step-40
          dither-2.5 free-release --firmware process --out runs/ci --junit runs/ci/junit.xml
      - uses: actions/upload-artifact@v4
        if: always()
        with: {name: hil-runs, path: runs/ci}
