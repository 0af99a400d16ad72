# my_fw for the host, built against the bench it is tested with (README.md):
#   make          build/my_fw          the firmware
#   make broken   build/my_fw-broken   the same with the elbow gain negated (the HIL suite fails it)
#   make clean
# `bench c-sources` copies the bench's protocol codec and reference core into build/bench-c/,
# so the protocol always matches the installed bench. BENCH: the bench command (default: on PATH).
BENCH  ?= bench
CC     ?= gcc
CFLAGS ?= -std=c11 -O2 -Wall -Wextra
BENCH_C := build/bench-c
INCLUDES := -I$(BENCH_C)/protocol -I$(BENCH_C)/reference
# the shell expands these in the recipe, once bench c-sources has copied them
CORE_C := $(BENCH_C)/protocol/*.c $(BENCH_C)/reference/*.c $(BENCH_C)/reference/gen/*.c

.PHONY: all broken clean

all: build/my_fw

broken: build/my_fw-broken

$(BENCH_C)/.copied:
	$(BENCH) c-sources --out $(BENCH_C) -q
	touch $@

build/my_fw: src/main.c $(BENCH_C)/.copied
	$(CC) $(CFLAGS) $(INCLUDES) -o $@ src/main.c $(CORE_C) -lm

build/my_fw-broken: src/main.c $(BENCH_C)/.copied
	$(CC) $(CFLAGS) -DBROKEN_GAIN $(INCLUDES) -o $@ src/main.c $(CORE_C) -lm

clean:
	rm -rf build
