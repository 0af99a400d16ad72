# Set-up is part of every target: a fresh machine needs only Python 3.11, gcc and cmake.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
FMUS    := plant_fmu/dist/brachiator_plant.fmu plant_fmu/dist/brachiator_plant_fmi2.fmu
OUT     ?= runs/damper

.PHONY: run test test-loaded fmu firmware setup cross benchmarks mutation clean

run: setup fmu firmware
	$(BIN)/bench run damper --firmware process --replace --out $(OUT)

test: setup fmu firmware
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# The suite beside three busy processes per core, as on a shared CI runner (docs/testing.md).
test-loaded: setup fmu firmware
	$(BIN)/python -m tests.busy --per-core 3 -- $(BIN)/python -m pytest $(PYTEST_ARGS)

setup: $(STAMP) cross

# Debian's Cortex-M toolchain, newlib and QEMU for the `qemu` rung (docs/pil.md); checked on every
# set-up (cheap), so a venv made before the rung existed still gets them.
cross:
	command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null \
	  && test -f /usr/lib/arm-none-eabi/newlib/libc.a \
	  || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      gcc-arm-none-eabi libnewlib-arm-none-eabi binutils-arm-none-eabi qemu-system-arm)

$(STAMP): pyproject.toml
	@# Debian's Chromium for the dashboard's browser test (Playwright drives it; it never downloads one)
	command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium)
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==25.3
	$(BIN)/python -m pip install --quiet -e '.[test,ray]'
	touch $(STAMP)

fmu: setup
	$(BIN)/python -m plant_fmu.build

firmware: setup
	@mkdir -p build
	@$(BIN)/python -m firmware.build > build/firmware.log 2>&1 || { cat build/firmware.log; exit 1; }
	@$(BIN)/python -m firmware.build --stm32 >> build/firmware.log 2>&1 || { cat build/firmware.log; exit 1; }

mutation: setup fmu firmware
	$(BIN)/python -m mutation.run

benchmarks: setup fmu firmware
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build plant_fmu/dist $(VENV)
