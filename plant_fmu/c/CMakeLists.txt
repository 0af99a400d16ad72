# Both FMUs from the same sources: the physics (model.c) and the FMI-neutral instance logic
# (instance.c) are shared; only the thin glue differs (fmi3_glue.c / fmi2_glue.c).
cmake_minimum_required(VERSION 3.16)
project(brachiator_plant C)

set(FMI_HEADERS_DIR "" CACHE PATH "directory with fmi2*.h and fmi3*.h (fmpy/c-code)")
set(GEN_DIR "" CACHE PATH "directory with the generated plant_vars.h")
set(MODEL_ID_FMI3 brachiator_plant CACHE STRING "FMI 3.0 model identifier")
set(MODEL_ID_FMI2 brachiator_plant_fmi2 CACHE STRING "FMI 2.0 model identifier")

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_VISIBILITY_PRESET hidden)  # export only the FMI functions
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

# -ffp-contract=off: no fused multiply-adds, so results do not depend on the compiler's choice
add_compile_options(-Wall -Wextra -Wno-unused-parameter -ffp-contract=off)

add_library(plant_core OBJECT model.c dynamics.c geometry.c instance.c snapshot.c)
target_include_directories(plant_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${GEN_DIR})

foreach(V 3 2)
  set(ID ${MODEL_ID_FMI${V}})
  add_library(${ID} SHARED fmi${V}_glue.c $<TARGET_OBJECTS:plant_core>)
  target_include_directories(${ID} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${GEN_DIR} ${FMI_HEADERS_DIR})
  target_link_libraries(${ID} PRIVATE m)
  set_target_properties(${ID} PROPERTIES PREFIX "" OUTPUT_NAME ${ID})
  target_link_options(${ID} PRIVATE -Wl,--no-undefined)
endforeach()
