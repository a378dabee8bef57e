cmake_minimum_required(VERSION 3.18)
project(liggghts_lbm LANGUAGES CXX)

# Builds the LBM styles against Debian's LIGGGHTS 3.8 (liggghts, libliggghts-dev),
# Open MPI, Eigen and VTK 9, all from Debian's packages.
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
find_package(Eigen3 REQUIRED NO_MODULE)

find_path(LIGGGHTS_INCLUDE_DIR lammps.h PATHS /usr/include/liggghts REQUIRED)
find_library(LIGGGHTS_LIBRARY NAMES liggghts REQUIRED)
find_program(LIGGGHTS_STOCK_EXECUTABLE liggghts)

# Project compile options: warnings as the developers' guide demands.
add_library(lbm_warnings INTERFACE)
target_compile_options(lbm_warnings INTERFACE -Wall -Wextra)
if(LBM_NATIVE)
  target_compile_options(lbm_warnings INTERFACE -march=native)
endif()

# Lattice core: no LIGGGHTS dependency, unit-testable on its own.
file(GLOB LBM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_*.cpp)
add_library(lbm_core STATIC ${LBM_CORE_SOURCES})
# The kernel's vector body and its scalar remainder must round alike (a node's
# result may not depend on where a row is cut into chunks, e.g. by the MPI
# decomposition): no contraction of a*b+c into FMA, which GCC applies
# differently to the two. -fno-math-errno -fno-trapping-math change no value
# (the kernel never reads errno or FP exception flags) and let GCC vectorise
# more freely: +15-25 % in single precision (docs/performance.md).
set_source_files_properties(${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_collision.cpp PROPERTIES
                            COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno;-fno-trapping-math")
# the walls' row-wise moments and Navier fit: the same reason
set_source_files_properties(${CMAKE_SOURCE_DIR}/liggghts_lbm/lbm_boundary.cpp PROPERTIES
                            COMPILE_OPTIONS "-ffp-contract=off")
target_include_directories(lbm_core PUBLIC ${CMAKE_SOURCE_DIR}/liggghts_lbm)
target_link_libraries(lbm_core PUBLIC MPI::MPI_CXX Eigen3::Eigen PRIVATE lbm_warnings)
set_target_properties(lbm_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

# Particle coupling core (coupling_*.cpp): also LIGGGHTS-free.
file(GLOB LBM_COUPLING_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/coupling_*.cpp)
if(LBM_COUPLING_SOURCES)
  target_sources(lbm_core PRIVATE ${LBM_COUPLING_SOURCES})
endif()

# VTK output
find_package(VTK 9 COMPONENTS CommonCore CommonDataModel IOXML IOParallelXML)
if(VTK_FOUND)
  target_link_libraries(lbm_core PUBLIC ${VTK_LIBRARIES})
  target_compile_definitions(lbm_core PUBLIC LBM_HAVE_VTK=1)
endif()

# LIGGGHTS adapters (fix_*.cpp) + registry, and the executable.
file(GLOB LBM_FIX_SOURCES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/liggghts_lbm/fix_*.cpp)
add_library(lbm_styles STATIC ${LBM_FIX_SOURCES} ${CMAKE_SOURCE_DIR}/liggghts_lbm/style_registry.cpp)
target_include_directories(lbm_styles PUBLIC ${LIGGGHTS_INCLUDE_DIR})
target_link_libraries(lbm_styles PUBLIC lbm_core ${LIGGGHTS_LIBRARY} PRIVATE lbm_warnings)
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
