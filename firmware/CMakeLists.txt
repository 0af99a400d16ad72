# Reference firmware, host build (the "SIL process" rung): `python -m firmware.build`.
# protocols/c is compiled from its single source; nothing is copied or downloaded.
cmake_minimum_required(VERSION 3.16)
project(brachiator_firmware C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# ASan + UBSan for the tests (tests/test_firmware_echo.py builds a second tree with it on).
option(FIRMWARE_SANITIZE "build with -fsanitize=address,undefined" OFF)
if(FIRMWARE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

set(PROTOCOL_C ${CMAKE_CURRENT_SOURCE_DIR}/../protocols/c)
# The flags protocols/c is tested with (tests/test_protocol_vectors.py), warnings as errors.
set(STRICT_FLAGS -Wall -Wextra -Werror -pedantic -Wconversion -Wsign-conversion -Wshadow)
if(FIRMWARE_SANITIZE)
  # gcc 12's UBSan instrumentation of shifts makes -Wconversion flag explicit casts (e.g. in
  # brp_crc16_update); the plain build keeps these warnings as errors.
  list(APPEND STRICT_FLAGS -Wno-conversion -Wno-sign-conversion)
endif()

# The protocol: CRC-16, COBS, frames, packet decoder, generated message codec.
add_library(brp_protocol STATIC ${PROTOCOL_C}/brp_framing.c ${PROTOCOL_C}/brp_messages.c)
target_include_directories(brp_protocol PUBLIC ${PROTOCOL_C})
target_compile_options(brp_protocol PRIVATE ${STRICT_FLAGS})

# The echo core: no I/O, no malloc; what an MCU build links too.
add_library(echo_core STATIC echo/echo_core.c)
target_include_directories(echo_core PUBLIC echo)
target_link_libraries(echo_core PUBLIC brp_protocol)
target_compile_options(echo_core PRIVATE ${STRICT_FLAGS})

# POSIX HAL: a tty or pty in raw mode (the port and clock shared by both host firmwares).
add_library(posix_port STATIC posix/posix_port.c)
target_include_directories(posix_port PUBLIC posix)
target_compile_options(posix_port PRIVATE ${STRICT_FLAGS})
add_executable(echo_posix echo/echo_posix.c)
target_link_libraries(echo_posix PRIVATE echo_core posix_port)
target_compile_options(echo_posix PRIVATE ${STRICT_FLAGS})

# The core's own test (the only C here that prints): byte-at-a-time feeding, back-pressure,
# every error kind, a seeded fuzz.
add_executable(test_echo_core echo/test_echo_core.c)
target_link_libraries(test_echo_core PRIVATE echo_core)
target_compile_options(test_echo_core PRIVATE ${STRICT_FLAGS})

# ---- The brachiator firmware core (firmware/brachiator/, docs/firmware.md) ---------------------
# C11, no I/O: estimator, control, state machine. Position-independent so the same objects go
# into the shared library (the loop's `sil` rung) and the POSIX program (its `process` rung).
set_target_properties(brp_protocol PROPERTIES POSITION_INDEPENDENT_CODE ON)
set(BRA_SOURCES brachiator/bra_config.c brachiator/bra_est.c brachiator/bra_ctrl.c
                brachiator/bra_fw.c brachiator/gen/traj_damper.c)
add_library(bra_core STATIC ${BRA_SOURCES})
set_target_properties(bra_core PROPERTIES C_STANDARD 11 POSITION_INDEPENDENT_CODE ON)
target_include_directories(bra_core PUBLIC brachiator brachiator/gen)
target_link_libraries(bra_core PUBLIC brp_protocol)
target_compile_options(bra_core PRIVATE ${STRICT_FLAGS})
find_library(MATH_LIBRARY m)
if(MATH_LIBRARY)
  target_link_libraries(bra_core PUBLIC ${MATH_LIBRARY})
endif()

# The same sources compiled -ffreestanding (not linked): proof that an MCU port needs only a HAL.
add_library(bra_core_freestanding OBJECT ${BRA_SOURCES} brachiator/bra_serve.c brachiator/bra_config_blob.c
                                         ${PROTOCOL_C}/brp_framing.c
                                         ${PROTOCOL_C}/brp_messages.c)
set_target_properties(bra_core_freestanding PROPERTIES C_STANDARD 11)
target_include_directories(bra_core_freestanding PRIVATE brachiator brachiator/gen ${PROTOCOL_C})
target_compile_options(bra_core_freestanding PRIVATE ${STRICT_FLAGS} -ffreestanding)

# In-process API for ctypes (bench/firmware/): libbrachiator.so.
# Built from the sources (not from libbra_core.a) so that every API function is exported.
add_library(brachiator SHARED brachiator/bra_shared.c ${BRA_SOURCES})
set_target_properties(brachiator PROPERTIES C_STANDARD 11)
target_include_directories(brachiator PRIVATE brachiator brachiator/gen)
target_link_libraries(brachiator PRIVATE brp_protocol)
if(MATH_LIBRARY)
  target_link_libraries(brachiator PRIVATE ${MATH_LIBRARY})
endif()
target_compile_options(brachiator PRIVATE ${STRICT_FLAGS})

# The serve loop every HAL shares (framing, control frames, watchdog), then the POSIX HAL: the
# protocol over a serial device.
add_library(bra_serve STATIC brachiator/bra_serve.c)
set_target_properties(bra_serve PROPERTIES C_STANDARD 11)
target_link_libraries(bra_serve PUBLIC bra_core)
target_compile_options(bra_serve PRIVATE ${STRICT_FLAGS})
add_executable(brachiator_fw brachiator/posix/brachiator_posix.c)
set_target_properties(brachiator_fw PROPERTIES C_STANDARD 11)
target_link_libraries(brachiator_fw PRIVATE bra_serve posix_port)
target_compile_options(brachiator_fw PRIVATE ${STRICT_FLAGS})

# The core's own C tests and its per-frame timing benchmark.
add_executable(test_bra_core brachiator/test_bra_core.c)
set_target_properties(test_bra_core PROPERTIES C_STANDARD 11)
target_link_libraries(test_bra_core PRIVATE bra_core)
target_compile_options(test_bra_core PRIVATE ${STRICT_FLAGS})
add_executable(bench_bra_core brachiator/bench_bra_core.c)
set_target_properties(bench_bra_core PROPERTIES C_STANDARD 11)
target_link_libraries(bench_bra_core PRIVATE bra_core)
target_compile_options(bench_bra_core PRIVATE ${STRICT_FLAGS})

# The bench's native lane (firmware/lane/, bench/loop/lane.py): lockstep frames at `sil` in one
# call. It mirrors the Python path's floating-point operations one for one, so no contraction.
add_library(bench_lane SHARED lane/bench_lane.c lane/bench_scene.c)
set_target_properties(bench_lane PROPERTIES C_STANDARD 11)
find_package(Threads REQUIRED)
target_link_libraries(bench_lane PRIVATE brp_protocol Threads::Threads)
target_compile_options(bench_lane PRIVATE ${STRICT_FLAGS} -ffp-contract=off -fno-fast-math)
if(MATH_LIBRARY)
  target_link_libraries(bench_lane PRIVATE ${MATH_LIBRARY})
endif()
