#include "lbm_vtk.h"

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include <vtkCellData.h>
#include <vtkDoubleArray.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkUnsignedCharArray.h>
#include <vtkXMLImageDataWriter.h>

namespace lbm {

namespace {

std::string fmt(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string extent_string(const int lo[3], const int n[3]) {
  std::ostringstream s;
  s << lo[0] << ' ' << lo[0] + n[0] << ' ' << lo[1] << ' ' << lo[1] + n[1] << ' ' << lo[2] << ' ' << lo[2] + n[2];
  return s.str();
}

std::string basename_of(const std::string &path) { return std::filesystem::path(path).filename().string(); }

// The cell-data arrays of one piece; 0 velocity and density at non-fluid
// nodes (the convention of compute_macroscopic()).
template <typename Array, typename Real>
void fill_arrays(const Lattice &lat, const double force[3], double vscale, double rscale, Array *vel, Array *rho,
                 vtkUnsignedCharArray *type) {
  const vtkIdType n = static_cast<vtkIdType>(lat.nx()) * lat.ny() * lat.nz();
  vel->SetName("velocity");
  vel->SetNumberOfComponents(3);
  vel->SetNumberOfTuples(n);
  rho->SetName("density");
  rho->SetNumberOfTuples(n);
  type->SetName("node_type");
  type->SetNumberOfTuples(n);
  Real *v = vel->GetPointer(0), *r = rho->GetPointer(0);
  unsigned char *t = type->GetPointer(0);
  vtkIdType k = 0;
  for (int z = 0; z < lat.nz(); ++z)
    for (int y = 0; y < lat.ny(); ++y)
      for (int x = 0; x < lat.nx(); ++x, ++k) {
        const std::size_t c = lat.cell(x, y, z);
        const std::uint8_t nt = lat.node_type(c);
        double rc = 0.0, u[3] = {0.0, 0.0, 0.0};
        if (nt == kFluid) lat.moments(c, force, rc, u);
        for (int d = 0; d < 3; ++d) v[3 * k + d] = static_cast<Real>(u[d] * vscale);
        r[k] = static_cast<Real>(rc * rscale);
        t[k] = nt;
      }
}

// One rank's piece through VTK's own ImageData writer (appended raw binary,
// UInt64 headers, the chosen compressor). Returns an error message, empty on
// success.
template <typename Array, typename Real>
std::string write_piece(const std::string &path, const Lattice &lat, const BlockDecomposition &b, double dx,
                        const double origin[3], double vscale, double rscale, const double force[3],
                        VtkCompression compression) {
  vtkNew<vtkImageData> image;
  // point extent offset .. offset + local_nodes: the cells are the nodes
  image->SetExtent(b.offset[0], b.offset[0] + b.local_nodes[0], b.offset[1], b.offset[1] + b.local_nodes[1],
                   b.offset[2], b.offset[2] + b.local_nodes[2]);
  image->SetOrigin(origin[0], origin[1], origin[2]);
  image->SetSpacing(dx, dx, dx);
  vtkNew<Array> vel, rho;
  vtkNew<vtkUnsignedCharArray> type;
  fill_arrays<Array, Real>(lat, force, vscale, rscale, vel.GetPointer(), rho.GetPointer(), type.GetPointer());
  image->GetCellData()->SetVectors(vel);
  image->GetCellData()->SetScalars(rho);
  image->GetCellData()->AddArray(type);

  vtkNew<vtkXMLImageDataWriter> writer;
  writer->SetInputData(image);
  writer->SetFileName(path.c_str());
  writer->SetDataModeToAppended();
  writer->EncodeAppendedDataOff();
  writer->SetHeaderTypeToUInt64();
  switch (compression) {
    case VtkCompression::kNone: writer->SetCompressorTypeToNone(); break;
    case VtkCompression::kZLib: writer->SetCompressorTypeToZLib(); break;
    case VtkCompression::kLZ4: writer->SetCompressorTypeToLZ4(); break;
  }
  if (writer->Write() != 1) return "VTK could not write " + path;
  return "";
}

std::string write_index(const std::string &path, const std::string &prefix, long step, const BlockDecomposition &b,
                        double dx, const double origin[3], bool dbl) {
  const char *real_name = dbl ? "Float64" : "Float32";
  const int zero[3] = {0, 0, 0};
  std::ostringstream h;
  h << "<?xml version=\"1.0\"?>\n"
    << "<VTKFile type=\"PImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
    << "  <PImageData WholeExtent=\"" << extent_string(zero, b.global_nodes) << "\" GhostLevel=\"0\" Origin=\""
    << fmt(origin[0]) << ' ' << fmt(origin[1]) << ' ' << fmt(origin[2]) << "\" Spacing=\"" << fmt(dx) << ' '
    << fmt(dx) << ' ' << fmt(dx) << "\">\n"
    << "    <PPointData>\n    </PPointData>\n"
    << "    <PCellData Scalars=\"density\" Vectors=\"velocity\">\n"
    << "      <PDataArray type=\"" << real_name << "\" Name=\"velocity\" NumberOfComponents=\"3\"/>\n"
    << "      <PDataArray type=\"" << real_name << "\" Name=\"density\"/>\n"
    << "      <PDataArray type=\"UInt8\" Name=\"node_type\"/>\n"
    << "    </PCellData>\n";
  for (int r = 0; r < b.nranks; ++r)
    h << "    <Piece Extent=\"" << extent_string(&b.all_offset[3 * r], &b.all_local_nodes[3 * r]) << "\" Source=\""
      << basename_of(vtk_piece_path(prefix, step, r)) << "\"/>\n";
  h << "  </PImageData>\n</VTKFile>\n";
  std::ofstream out(path, std::ios::trunc);
  if (!out) return "cannot open " + path + " for writing";
  out << h.str();
  out.close();
  if (!out) return "error writing " + path;
  return "";
}

}  // namespace

std::string vtk_piece_path(const std::string &path_prefix, long step, int rank) {
  return path_prefix + "_" + std::to_string(step) + "_" + std::to_string(rank) + ".vti";
}

std::string vtk_index_path(const std::string &path_prefix, long step) {
  return path_prefix + "_" + std::to_string(step) + ".pvti";
}

std::string write_vtk(const Lattice &lattice, const BlockDecomposition &decomp, const std::string &path_prefix,
                      long step, double dx_si, const double box_lo_si[3], double velocity_scale_si,
                      double density_scale_si, const double body_force_lattice[3], const VtkOptions &options) {
  MPI_Comm comm = decomp.comm == MPI_COMM_NULL ? MPI_COMM_SELF : decomp.comm;
  std::string err;
  if (lattice.nx() != decomp.local_nodes[0] || lattice.ny() != decomp.local_nodes[1] ||
      lattice.nz() != decomp.local_nodes[2])
    err = "lattice block does not match the decomposition";

  // Rank 0 creates the directory; the broadcast doubles as the barrier.
  int dir_ok = 1;
  if (decomp.rank == 0) {
    const std::filesystem::path parent = std::filesystem::path(path_prefix).parent_path();
    std::error_code ec;
    if (!parent.empty()) std::filesystem::create_directories(parent, ec);
    dir_ok = ec ? 0 : 1;
  }
  MPI_Bcast(&dir_ok, 1, MPI_INT, 0, comm);
  if (!dir_ok && err.empty()) err = "cannot create the directory of " + path_prefix;

  if (err.empty()) {
    const std::string piece = vtk_piece_path(path_prefix, step, decomp.rank);
    err = options.double_precision
              ? write_piece<vtkDoubleArray, double>(piece, lattice, decomp, dx_si, box_lo_si, velocity_scale_si,
                                                    density_scale_si, body_force_lattice, options.compression)
              : write_piece<vtkFloatArray, float>(piece, lattice, decomp, dx_si, box_lo_si, velocity_scale_si,
                                                  density_scale_si, body_force_lattice, options.compression);
  }
  const std::string index = vtk_index_path(path_prefix, step);
  if (err.empty() && decomp.rank == 0)
    err = write_index(index, path_prefix, step, decomp, dx_si, box_lo_si, options.double_precision);

  int bad = err.empty() ? 0 : 1, any = 0;
  MPI_Allreduce(&bad, &any, 1, MPI_INT, MPI_MAX, comm);
  if (any) {
    // lowest failing rank's message to everyone
    int rank_bad = bad ? decomp.rank : 1 << 30, first = 0;
    MPI_Allreduce(&rank_bad, &first, 1, MPI_INT, MPI_MIN, comm);
    int len = static_cast<int>(err.size());
    MPI_Bcast(&len, 1, MPI_INT, first, comm);
    std::string msg(static_cast<std::size_t>(len), ' ');
    if (decomp.rank == first) msg = err;
    MPI_Bcast(msg.data(), len, MPI_CHAR, first, comm);
    throw std::runtime_error("lbm write_vtk (rank " + std::to_string(first) + "): " + msg);
  }
  return index;
}

}  // namespace lbm
