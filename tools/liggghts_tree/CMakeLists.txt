cmake_minimum_required(VERSION 3.18)
project(liggghts_with_lbm LANGUAGES C CXX)

# Builds a LIGGGHTS 3.x source tree's src/ folder, into which
# tools/build_into_liggghts.sh has copied this project's styles, as one
# `liggghts` executable. The styles register through LIGGGHTS's own
# FixStyle(...) blocks (Make.sh style writes style_fix.h), not through the
# project driver's registry. Reference: README, "Building into LIGGGHTS".
set(LIGGGHTS_SRC "" CACHE PATH "the tree's src/ folder (holds lammps.h)")
option(LBM_NATIVE "Optimise the project's sources for the build machine's CPU (-march=native)" ON)
option(LIGGGHTS_WITH_VTK "Build LIGGGHTS's VTK dump styles" ON)
if(NOT EXISTS "${LIGGGHTS_SRC}/lammps.h")
  message(FATAL_ERROR "LIGGGHTS_SRC='${LIGGGHTS_SRC}' is not a LIGGGHTS src/ folder (no lammps.h)")
endif()
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
# Flags come per target below, not from the build type.
set(CMAKE_CXX_FLAGS_RELEASE "")
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(MPI REQUIRED COMPONENTS CXX)
# VTK 9: the project's fluid output (lbm_vtk.cpp) and LIGGGHTS's VTK dumps
find_package(VTK 9 REQUIRED COMPONENTS CommonCore CommonDataModel CommonExecutionModel FiltersCore IOLegacy
             IOXML IOParallelXML ParallelCore ParallelMPI)

# LIGGGHTS's generated headers: style_*.h from the FixStyle blocks, and the
# contact-model tables, as its own CMakeLists.txt and Makefile do.
foreach(what style models)
  execute_process(COMMAND sh Make.sh ${what} WORKING_DIRECTORY ${LIGGGHTS_SRC}
                  RESULT_VARIABLE make_sh_result OUTPUT_QUIET)
  if(NOT make_sh_result EQUAL 0)
    message(FATAL_ERROR "sh Make.sh ${what} failed in ${LIGGGHTS_SRC}")
  endif()
endforeach()

file(GLOB LBM_SOURCES ${LIGGGHTS_SRC}/lbm_*.cpp ${LIGGGHTS_SRC}/coupling_*.cpp
                      ${LIGGGHTS_SRC}/fix_lbm_*.cpp)
if(NOT LBM_SOURCES)
  message(FATAL_ERROR "no lbm_*.cpp, coupling_*.cpp, fix_lbm_*.cpp in ${LIGGGHTS_SRC}: copy them first (tools/build_into_liggghts.sh)")
endif()
file(GLOB LIGGGHTS_SOURCES ${LIGGGHTS_SRC}/*.cpp)
list(REMOVE_ITEM LIGGGHTS_SOURCES ${LBM_SOURCES})

# LIGGGHTS itself: its own optimisation flags (src/CMakeLists.txt, src/MAKE),
# no -march=native and no NDEBUG, like Debian's build, so DEM results agree
# with the stock library; its many warnings are not ours to fix.
add_library(liggghts_objects OBJECT ${LIGGGHTS_SOURCES})
target_compile_options(liggghts_objects PRIVATE -O2 -funroll-loops -fstrict-aliasing -w)
target_compile_definitions(liggghts_objects PRIVATE LAMMPS_GZIP)
target_include_directories(liggghts_objects PRIVATE ${LIGGGHTS_SRC})
target_link_libraries(liggghts_objects PRIVATE MPI::MPI_CXX)

# The project's styles: the flags of the project build (CMakeLists.txt).
include(${CMAKE_CURRENT_LIST_DIR}/../../cmake/lbm_source_options.cmake)
lbm_source_options(${LIGGGHTS_SRC})
add_library(lbm_objects OBJECT ${LBM_SOURCES})
target_compile_options(lbm_objects PRIVATE -O3 -Wall -Wextra)
if(LBM_NATIVE)
  target_compile_options(lbm_objects PRIVATE -march=native)
endif()
target_compile_definitions(lbm_objects PRIVATE NDEBUG)
target_include_directories(lbm_objects SYSTEM PRIVATE ${LIGGGHTS_SRC})
target_link_libraries(lbm_objects PRIVATE MPI::MPI_CXX ${VTK_LIBRARIES})

add_executable(liggghts $<TARGET_OBJECTS:liggghts_objects> $<TARGET_OBJECTS:lbm_objects>)
target_link_libraries(liggghts PRIVATE MPI::MPI_CXX ${VTK_LIBRARIES})

if(LIGGGHTS_WITH_VTK)
  target_compile_definitions(liggghts_objects PRIVATE LAMMPS_VTK)
  target_link_libraries(liggghts_objects PRIVATE ${VTK_LIBRARIES})
endif()
find_package(JPEG)
if(JPEG_FOUND)
  target_compile_definitions(liggghts_objects PRIVATE LAMMPS_JPEG)
  target_include_directories(liggghts_objects PRIVATE ${JPEG_INCLUDE_DIRS})
  target_link_libraries(liggghts PRIVATE ${JPEG_LIBRARIES})
endif()
