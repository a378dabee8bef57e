# Benchmark drivers (not tests): build with the project, run by hand or via
# benchmarks/bench_fluid.py. See docs/performance.md.
add_executable(bench_lbm_kernel ${CMAKE_CURRENT_SOURCE_DIR}/bench_lbm_kernel.cpp)
target_link_libraries(bench_lbm_kernel PRIVATE lbm_lattice lbm_warnings)
# Run time versus error and stability map (serial); see docs/performance.md.
add_executable(bench_accuracy ${CMAKE_CURRENT_SOURCE_DIR}/bench_accuracy.cpp)
target_link_libraries(bench_accuracy PRIVATE lbm_coupling lbm_warnings)
# Coupling core on the flume-like scene of issue 3 (serial); see docs/coupling.md.
add_executable(bench_coupling_core ${CMAKE_CURRENT_SOURCE_DIR}/bench_coupling_core.cpp)
target_link_libraries(bench_coupling_core PRIVATE lbm_coupling lbm_warnings)
# Contact stability of the explicit coupling (glass sphere on a floor); see docs/coupling.md.
add_executable(bench_contact_stability ${CMAKE_CURRENT_SOURCE_DIR}/bench_contact_stability.cpp)
target_link_libraries(bench_contact_stability PRIVATE lbm_coupling lbm_warnings)
# Mass conservation of Bouzidi vs half-way bounce-back links (static pack); see docs/coupling.md.
add_executable(bench_link_mass ${CMAKE_CURRENT_SOURCE_DIR}/bench_link_mass.cpp)
target_link_libraries(bench_link_mass PRIVATE lbm_coupling lbm_warnings)
# Cost and size of a fluid VTK snapshot per compressor; see docs/fix_lbm_fluid.md.
add_executable(bench_vtk_output ${CMAKE_CURRENT_SOURCE_DIR}/bench_vtk_output.cpp)
target_link_libraries(bench_vtk_output PRIVATE lbm_lattice lbm_warnings)
