// VTK XML output of the fluid: one ImageData piece per rank plus a parallel
// index written by rank 0, readable by ParaView/VisIt/VTK as one dataset.
//
// Files, for prefix P and step S (P may contain directories, created if
// missing):
//   P_S_R.vti  piece of rank R, written by VTK's vtkXMLImageDataWriter
//              (appended raw binary, UInt64 headers, compressed blocks:
//              VtkOptions::compression);
//   P_S.pvti   parallel index (rank 0) listing the pieces by file name only,
//              so the directory can be moved as a whole. Written directly:
//              vtkXMLPImageDataWriter would need VTK's MPI controller in the
//              pipeline and write the pieces itself; the index is 20 lines of
//              metadata, checked with vtkXMLPImageDataReader (mpi_test_vtk).
// Existing files are overwritten, as LIGGGHTS's dump commands do.
//
// Geometry: lattice nodes sit at cell centres (lbm_lattice.h), so the data
// are CELL data on an image whose points are the cell corners:
//   Origin = box_lo_si, Spacing = dx_si (all three axes),
//   WholeExtent = 0 Nx 0 Ny 0 Nz (point indices; Nx*Ny*Nz cells),
//   piece extent of a rank = offset .. offset + local_nodes per axis.
// Adjacent pieces share their boundary corner points, as VTK's structured
// extents require; no cell is written twice. ParaView shows cell-centred
// values; apply "Cell Data to Point Data" for smooth contours.
//
// Arrays (cell data, x fastest):
//   velocity  (3 comp.) u * velocity_scale_si, u as Lattice::moments() (the
//             velocity of the last collision, Guo forcing with the given body
//             force); 0 at non-fluid nodes;
//   density   rho * density_scale_si; 0 at non-fluid nodes (the convention of
//             compute_macroscopic());
//   node_type UInt8 NodeType (0 fluid, 1 solid, 2 wall, 3 ghost).
// velocity/density are Float32 by default (VtkOptions::double_precision for
// Float64).
#pragma once

#include <string>

#include "lbm_decomposition.h"
#include "lbm_lattice.h"

namespace lbm {

enum class VtkCompression { kNone, kZLib, kLZ4 };

struct VtkOptions {
  bool double_precision = false;  // Float64 instead of Float32 for velocity and density
  // LZ4 by default: measured on the paper flume (benchmarks/bench_vtk_output.cpp,
  // docs/fix_lbm_fluid.md "VTK output")
  VtkCompression compression = VtkCompression::kLZ4;
};

// Writes this rank's piece and, on rank 0, the .pvti index. COLLECTIVE over
// decomp.comm (a broadcast after creating the directory, an allreduce of the
// outcome): every rank throws the same std::runtime_error if any rank failed
// to write. body_force_lattice may be nullptr. Returns the .pvti path.
std::string write_vtk(const Lattice &lattice, const BlockDecomposition &decomp, const std::string &path_prefix,
                      long step, double dx_si, const double box_lo_si[3], double velocity_scale_si,
                      double density_scale_si, const double body_force_lattice[3], const VtkOptions &options = {});

// File names used by write_vtk (for tests and scripts).
std::string vtk_piece_path(const std::string &path_prefix, long step, int rank);
std::string vtk_index_path(const std::string &path_prefix, long step);

}  // namespace lbm
