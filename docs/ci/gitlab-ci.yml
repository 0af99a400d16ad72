# The same job for GitLab CI; the JUnit report shows each measurement as a test case.
hil:
  image: python:3.11
  script:
    - apt-get update && apt-get install -y gcc cmake
    - make setup fmu firmware
    - .venv/bin/bench run-suite damper position-step-10 dither-2.5 --firmware sil --out runs/ci --junit junit.xml
  artifacts:
    when: always
    paths: [runs/ci]
    reports:
      junit: junit.xml
