# The compiled geometric core, armesh.geometry._gslim_core (C++17, nanobind), built by
# scikit-build-core from `pip install .` / `pip install -e .`.
cmake_minimum_required(VERSION 3.18...3.31)
project(armesh_core LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(nanobind CONFIG REQUIRED)

set(CORE src/armesh/geometry/csrc)
nanobind_add_module(_gslim_core NB_STATIC NOMINSIZE
  ${CORE}/module.cpp ${CORE}/gslim.cpp ${CORE}/quadrics.cpp ${CORE}/replay.cpp
  ${CORE}/splits.cpp ${CORE}/lod.cpp ${CORE}/timeline.cpp ${CORE}/obj_reader.cpp
  ${CORE}/jsonl.cpp ${CORE}/jsonl_reader.cpp ${CORE}/components.cpp)
# the Python reference and the core must round the same operations the same way: no
# fused multiply-add, no fast-math (the results are compared bit for bit)
if(MSVC)
  target_compile_options(_gslim_core PRIVATE /fp:precise)
else()
  target_compile_options(_gslim_core PRIVATE -ffp-contract=off -fno-fast-math -Wall)
endif()
install(TARGETS _gslim_core LIBRARY DESTINATION armesh/geometry)
