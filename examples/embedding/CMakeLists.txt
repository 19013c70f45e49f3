# The closed-loop example (arm_pd.c) against the C project `symflex generate` writes for the two-link arm:
#   symflex generate examples/two_link_arm.yaml --out build/two_link_arm --values
#   cmake -S examples/embedding -B build/arm_pd -DMODEL_DIR=$PWD/build/two_link_arm
#   cmake --build build/arm_pd && build/arm_pd/arm_pd > arm_pd.csv
cmake_minimum_required(VERSION 3.13)
project(arm_pd LANGUAGES C)

set(MODEL_DIR "" CACHE PATH "the directory written by symflex generate examples/two_link_arm.yaml --values")
if(NOT EXISTS "${MODEL_DIR}/two_link_arm_idas.h" OR NOT EXISTS "${MODEL_DIR}/two_link_arm_values.h")
  message(FATAL_ERROR "MODEL_DIR (${MODEL_DIR}) must hold two_link_arm_idas.h and two_link_arm_values.h: "
          "run symflex generate examples/two_link_arm.yaml --out DIR --values and pass -DMODEL_DIR=DIR")
endif()
add_subdirectory(${MODEL_DIR} two_link_arm)   # the model's own CMakeLists.txt: two_link_arm_static/_shared

add_executable(arm_pd arm_pd.c)
set_target_properties(arm_pd PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(arm_pd PRIVATE -Wall -Wextra -pedantic -Werror)
endif()
target_link_libraries(arm_pd PRIVATE two_link_arm_static)
