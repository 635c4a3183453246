# Native core of cbf-ompl, built by scikit-build-core (pip install . / pip install -e .).
cmake_minimum_required(VERSION 3.18...3.30)
project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES C CXX)

if(NOT SKBUILD)
  message(WARNING "Build cbf-ompl with pip (pip install -e .); a bare CMake build is only for debugging.")
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(nanobind CONFIG REQUIRED)

# The safety gate relies on IEEE semantics: no fast-math, no contraction into FMAs
# (so the core's results do not depend on whether the CPU has FMA).
set(CBF_OMPL_FP_FLAGS -O2 -ffp-contract=off -fno-fast-math)

# tools/sanitize_core.sh configures a separate build tree with this on: the whole
# core (steering, QP, tree, planner loop, bindings) under AddressSanitizer and
# UBSan, -O1 (the sanitizers' usual level), every UB report fatal.
option(CBF_OMPL_SANITIZE "Build _core with -fsanitize=address,undefined (debugging, never for a wheel)" OFF)
if(CBF_OMPL_SANITIZE)
  set(CBF_OMPL_FP_FLAGS -O1 -g -ffp-contract=off -fno-fast-math)
  set(CBF_OMPL_SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
endif()

nanobind_add_module(_core NB_STATIC
  cbf_ompl/native/src/module.cpp
  cbf_ompl/native/src/bind_steering.cpp
  cbf_ompl/native/src/bind_tree.cpp
  cbf_ompl/native/src/bind_planner.cpp
  cbf_ompl/native/src/bind_cross_entropy.cpp
  cbf_ompl/native/src/bind_shape_testing.cpp
  cbf_ompl/native/src/bind_scene.cpp
  cbf_ompl/native/src/tree.cpp
  cbf_ompl/native/src/tree_index.cpp
)
target_include_directories(_core PRIVATE cbf_ompl/native/src)
target_compile_options(_core PRIVATE ${CBF_OMPL_FP_FLAGS} ${CBF_OMPL_SAN_FLAGS} -Wall -Wextra)
target_link_options(_core PRIVATE ${CBF_OMPL_SAN_FLAGS})
install(TARGETS _core LIBRARY DESTINATION cbf_ompl/native)
