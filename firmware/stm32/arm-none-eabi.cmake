# Cross toolchain: Debian's gcc-arm-none-eabi + libnewlib-arm-none-eabi (make setup installs them).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)   # no start-up code to link a test program
