# The brachiator firmware for an STM32F4 (Cortex-M4F, hard float): `python -m firmware.build
# --stm32` (docs/pil.md). The core and the serve loop are the host build's sources, unchanged;
# this tree adds the bare-metal HAL beside them.
cmake_minimum_required(VERSION 3.16)
project(brachiator_stm32 C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_FLAGS_RELEASE "-O2")   # the host build's -O3 unrolls for a cache the F4 lacks

set(FW ${CMAKE_CURRENT_SOURCE_DIR}/..)
set(PROTOCOL_C ${FW}/../protocols/c)
set(MCU_FLAGS -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16)
# -ffp-contract=off: no fused multiply-add (the M4F has VFMA; x86-64 without -march has none),
# so float results are rounded as on the host build (docs/pil.md: the records compared).
add_compile_options(${MCU_FLAGS} -ffp-contract=off -ffunction-sections -fdata-sections
                    -Wall -Wextra -Werror -pedantic -Wconversion -Wsign-conversion -Wshadow)
set(LDSCRIPT ${CMAKE_CURRENT_SOURCE_DIR}/stm32f405.ld)
add_link_options(${MCU_FLAGS} -nostartfiles -T${LDSCRIPT} -Wl,--gc-sections
                 -Wl,--no-warn-rwx-segments)

set(CORE ${FW}/brachiator/bra_config.c ${FW}/brachiator/bra_config_blob.c ${FW}/brachiator/bra_est.c
         ${FW}/brachiator/bra_ctrl.c ${FW}/brachiator/bra_fw.c ${FW}/brachiator/gen/traj_damper.c
         ${PROTOCOL_C}/brp_framing.c ${PROTOCOL_C}/brp_messages.c)
set(HAL startup.c clock.c usart.c)
set(INCLUDES ${CMAKE_CURRENT_SOURCE_DIR} ${FW}/brachiator ${FW}/brachiator/gen ${PROTOCOL_C})

# The firmware: what the qemu rung runs and what a board is flashed with.
add_executable(brachiator_fw.elf main.c ${HAL} ${CORE} ${FW}/brachiator/bra_serve.c)
target_include_directories(brachiator_fw.elf PRIVATE ${INCLUDES})
target_link_libraries(brachiator_fw.elf PRIVATE m)
target_link_options(brachiator_fw.elf PRIVATE -Wl,-Map=brachiator_fw.map)
set_target_properties(brachiator_fw.elf PROPERTIES LINK_DEPENDS ${LDSCRIPT})

# Cycles per frame under QEMU's instruction counting (benchmarks/bench_firmware_m4.py).
add_executable(bench_m4.elf bench_m4.c ${HAL} ${CORE})
target_include_directories(bench_m4.elf PRIVATE ${INCLUDES})
target_link_libraries(bench_m4.elf PRIVATE m)
set_target_properties(bench_m4.elf PROPERTIES LINK_DEPENDS ${LDSCRIPT})
