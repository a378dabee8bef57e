cmake_minimum_required(VERSION 3.18)
project(liggghts_lbm LANGUAGES CXX)

# Builds the LBM styles against Debian's LIGGGHTS 3.8 (liggghts, libliggghts-dev),
# Open MPI and VTK 9, all from Debian's packages.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
option(LBM_NATIVE "Optimise for the build machine's CPU (-march=native)" ON)

find_package(MPI REQUIRED COMPONENTS CXX)

find_path(LIGGGHTS_INCLUDE_DIR lammps.h PATHS /usr/include/liggghts REQUIRED)
find_library(LIGGGHTS_LIBRARY NAMES liggghts REQUIRED)
find_program(LIGGGHTS_STOCK_EXECUTABLE liggghts)

# Project compile options: warnings as the developers' guide demands.
add_library(lbm_warnings INTERFACE)
target_compile_options(lbm_warnings INTERFACE -Wall -Wextra)
if(LBM_NATIVE)
  target_compile_options(lbm_warnings INTERFACE -march=native)
endif()

# Three layers, one library each; a source may include only its own layer and
# those below (lattice core < coupling < LIGGGHTS adapters). The sources share
# one folder, so the rule is checked before anything compiles: an include from
# a higher layer fails the build (cmake/check_layers.cmake).
add_custom_target(lbm_layer_check
  COMMAND ${CMAKE_COMMAND} -DSRC=${CMAKE_SOURCE_DIR}/liggghts_lbm -P ${CMAKE_SOURCE_DIR}/cmake/check_layers.cmake
  COMMENT "Checking the include layers of liggghts_lbm/")
include(${CMAKE_SOURCE_DIR}/cmake/lbm_source_options.cmake)
lbm_source_options(${CMAKE_SOURCE_DIR}/liggghts_lbm)  # -ffp-contract=off on kernel and walls (why: in the file)

# Lattice core (lbm_*): no LIGGGHTS dependency, unit-testable on its own.
file(GLOB LBM_LATTICE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_*.cpp)
add_library(lbm_lattice STATIC ${LBM_LATTICE_SOURCES})
add_dependencies(lbm_lattice lbm_layer_check)
target_include_directories(lbm_lattice PUBLIC ${CMAKE_SOURCE_DIR}/liggghts_lbm)
find_package(VTK 9 REQUIRED COMPONENTS CommonCore CommonDataModel IOXML IOParallelXML)
target_link_libraries(lbm_lattice PUBLIC MPI::MPI_CXX ${VTK_LIBRARIES} PRIVATE lbm_warnings)
set_target_properties(lbm_lattice PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Particle coupling (coupling_*): on the lattice core, also LIGGGHTS-free.
file(GLOB LBM_COUPLING_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/coupling_*.cpp)
add_library(lbm_coupling STATIC ${LBM_COUPLING_SOURCES})
target_link_libraries(lbm_coupling PUBLIC lbm_lattice PRIVATE lbm_warnings)
set_target_properties(lbm_coupling PROPERTIES POSITION_INDEPENDENT_CODE ON)

# LIGGGHTS adapters (fix_*.cpp) + registry, and the executable.
file(GLOB LBM_FIX_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/fix_*.cpp)
add_library(lbm_styles STATIC ${LBM_FIX_SOURCES} ${CMAKE_SOURCE_DIR}/liggghts_lbm/style_registry.cpp)
target_link_libraries(lbm_styles PUBLIC lbm_coupling ${LIGGGHTS_LIBRARY} PRIVATE lbm_warnings)
# LIGGGHTS headers are not -Wextra clean; treat them as system headers.
target_include_directories(lbm_styles SYSTEM PUBLIC ${LIGGGHTS_INCLUDE_DIR})

add_executable(liggghts_lbm ${CMAKE_SOURCE_DIR}/liggghts_lbm/main.cpp)
target_link_libraries(liggghts_lbm PRIVATE lbm_styles lbm_warnings)

# Benchmarks (benchmarks/bench_lbm_kernel; docs/performance.md)
option(LBM_BUILD_BENCHMARKS "Build the benchmark drivers in benchmarks/" ON)
if(LBM_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

# Tests
include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests/cpp)
endif()
