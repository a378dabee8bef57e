# Per-file compile options of the project's lattice sources, shared by the
# project build (CMakeLists.txt) and the LIGGGHTS source-tree build
# (tools/liggghts_tree/CMakeLists.txt), so both compile the kernels alike.
#
# The kernel's vector body and its scalar remainder must round alike (a node's
# result may not depend on where a row is cut into chunks, e.g. by the MPI
# decomposition): no contraction of a*b+c into FMA, which GCC applies
# differently to the two. -fno-math-errno -fno-trapping-math change no value
# (the kernel never reads errno or FP exception flags) and let GCC vectorise
# more freely: +15-25 % in single precision (docs/performance.md).
# The walls' row-wise moments and Navier fit (lbm_boundary.cpp): the same reason.
function(lbm_source_options source_dir)
  set_source_files_properties(${source_dir}/lbm_collision.cpp PROPERTIES
                              COMPILE_OPTIONS "-ffp-contract=off;-fno-math-errno;-fno-trapping-math")
  set_source_files_properties(${source_dir}/lbm_boundary.cpp PROPERTIES
                              COMPILE_OPTIONS "-ffp-contract=off")
endfunction()
