// VTK output: every rank writes its piece, rank 0 the .pvti index; rank 0
// reads the dataset back with VTK's own readers (vtkXMLPImageDataReader for
// the assembled dataset, vtkXMLImageDataReader for one piece) and checks
// geometry and values at every node. Run under mpirun with 1, 2 and 4 ranks.
// Variants: Float32 with each compressor (LZ4, the default; zlib; none) and
// Float64.
#include <gtest/gtest.h>
#include <mpi.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "lbm_decomposition.h"
#include "lbm_lattice.h"
#include "lbm_vtk.h"

#include <vtkCellData.h>
#include <vtkDataArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkXMLImageDataReader.h>
#include <vtkXMLPImageDataReader.h>

using namespace lbm;

namespace {

int world_rank() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}
int world_size() {
  int s = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &s);
  return s;
}

// Known state per global node.
void state_at(int gx, int gy, int gz, double &rho, double u[3]) {
  rho = 1.0 + 0.001 * gx - 0.002 * gy + 0.0005 * gz;
  u[0] = 0.01 * gx;
  u[1] = -0.003 * gy + 0.001 * gz;
  u[2] = 0.0007 * (gx + gy + gz);
}
bool solid_at(int gx, int gy, int gz) { return (gx * 7 + gy * 3 + gz) % 11 == 0; }

// A directory shared by all ranks, fresh for this run.
std::string scratch_dir() {
  char buf[256] = {0};
  if (world_rank() == 0) {
    std::string d =
        (std::filesystem::temp_directory_path() / ("lbm_vtk_test_" + std::to_string(::getpid()))).string();
    std::snprintf(buf, sizeof buf, "%s", d.c_str());
  }
  MPI_Bcast(buf, sizeof buf, MPI_CHAR, 0, MPI_COMM_WORLD);
  return buf;
}

struct VtkCase {
  BlockDecomposition b;
  Lattice lat;
};

VtkCase make(const int N[3]) {
  int grid[3] = {1, 1, 1};
  const int n = world_size();
  if (n == 2) grid[0] = 2;
  if (n == 4) grid[0] = 2, grid[1] = 2;
  if (n != 1 && n != 2 && n != 4) grid[2] = n;
  const bool per[3] = {true, false, false};
  VtkCase s{decompose_uniform(N, grid, per, MPI_COMM_WORLD), {}};
  s.lat = Lattice(s.b.local_nodes[0], s.b.local_nodes[1], s.b.local_nodes[2], s.b.offset);
  for (int z = 0; z < s.lat.nz(); ++z)
    for (int y = 0; y < s.lat.ny(); ++y)
      for (int x = 0; x < s.lat.nx(); ++x) {
        const int g[3] = {x + s.b.offset[0], y + s.b.offset[1], z + s.b.offset[2]};
        double rho, u[3];
        state_at(g[0], g[1], g[2], rho, u);
        const std::size_t c = s.lat.cell(x, y, z);
        s.lat.set_equilibrium(c, rho, u);
        if (solid_at(g[0], g[1], g[2])) s.lat.node_type(c) = kSolid;
      }
  return s;
}

std::string slurp(const std::string &path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST(Vtk, WritesPiecesAndIndexReadableByVtk) {
  const int N[3] = {6, 5, 3};
  VtkCase s = make(N);
  const std::string dir = scratch_dir();
  const std::string prefix = dir + "/sub/flow";  // directory created by write_vtk
  const double dx = 2e-3, box_lo[3] = {-0.01, 0.5, 1e-3};
  const double vscale = 3.5, rscale = 1000.0;
  const double force[3] = {0.0, 0.0, 0.0};
  const std::string index = write_vtk(s.lat, s.b, prefix, 250, dx, box_lo, vscale, rscale, force);
  EXPECT_EQ(index, prefix + "_250.pvti");
  for (int r = 0; r < world_size(); ++r) EXPECT_TRUE(std::filesystem::exists(vtk_piece_path(prefix, 250, r)));
  struct Variant {
    const char *name;
    bool f64;
    VtkCompression compression;
    const char *compressor;  // the piece header's compressor attribute ("" = none)
  };
  const Variant variants[] = {{"", false, VtkCompression::kLZ4, "vtkLZ4DataCompressor"},
                              {"_f64", true, VtkCompression::kLZ4, "vtkLZ4DataCompressor"},
                              {"_zlib", false, VtkCompression::kZLib, "vtkZLibDataCompressor"},
                              {"_raw", false, VtkCompression::kNone, ""}};
  for (const Variant &v : variants) {
    if (!*v.name) continue;  // the default options: written above
    VtkOptions opt;
    opt.double_precision = v.f64;
    opt.compression = v.compression;
    write_vtk(s.lat, s.b, prefix + v.name, 1, dx, box_lo, vscale, rscale, force, opt);
  }
  MPI_Barrier(MPI_COMM_WORLD);

  if (world_rank() == 0) {
    const std::string text = slurp(index);
    EXPECT_NE(text.find("WholeExtent=\"0 6 0 5 0 3\""), std::string::npos) << text;
    EXPECT_NE(text.find("Source=\"flow_250_0.vti\""), std::string::npos) << text;
    for (const Variant &v : variants) {
      SCOPED_TRACE(*v.name ? v.name : "default");
      const bool f64 = v.f64;
      const std::string piece0 = *v.name ? vtk_piece_path(prefix + v.name, 1, 0) : vtk_piece_path(prefix, 250, 0);
      const std::string head = slurp(piece0).substr(0, 400);
      if (*v.compressor)
        EXPECT_NE(head.find(std::string("compressor=\"") + v.compressor + "\""), std::string::npos) << head;
      else
        EXPECT_EQ(head.find("compressor="), std::string::npos) << head;
      vtkNew<vtkXMLPImageDataReader> reader;
      reader->SetFileName(*v.name ? vtk_index_path(prefix + v.name, 1).c_str() : index.c_str());
      reader->Update();
      vtkImageData *img = reader->GetOutput();
      ASSERT_NE(img, nullptr);
      int ext[6];
      img->GetExtent(ext);
      EXPECT_EQ(ext[0], 0);
      EXPECT_EQ(ext[1], N[0]);
      EXPECT_EQ(ext[3], N[1]);
      EXPECT_EQ(ext[5], N[2]);
      double o[3], sp[3];
      img->GetOrigin(o);
      img->GetSpacing(sp);
      for (int d = 0; d < 3; ++d) {
        EXPECT_DOUBLE_EQ(o[d], box_lo[d]);
        EXPECT_DOUBLE_EQ(sp[d], dx);
      }
      ASSERT_EQ(img->GetNumberOfCells(), N[0] * N[1] * N[2]);
      vtkDataArray *vel = img->GetCellData()->GetArray("velocity");
      vtkDataArray *rho = img->GetCellData()->GetArray("density");
      vtkDataArray *type = img->GetCellData()->GetArray("node_type");
      ASSERT_NE(vel, nullptr);
      ASSERT_NE(rho, nullptr);
      ASSERT_NE(type, nullptr);
      EXPECT_EQ(vel->GetNumberOfComponents(), 3);
      const double tol = f64 ? 1e-12 : 1e-6;
      int bad = 0;
      for (int z = 0; z < N[2]; ++z)
        for (int y = 0; y < N[1]; ++y)
          for (int x = 0; x < N[0]; ++x) {
            int ijk[3] = {x, y, z};
            const vtkIdType id = img->ComputeCellId(ijk);
            // the cell's centre is the node's position
            double r0, u[3];
            state_at(x, y, z, r0, u);
            const bool solid = solid_at(x, y, z);
            const double want_rho = solid ? 0.0 : r0 * rscale;
            bad += std::fabs(rho->GetTuple1(id) - want_rho) > tol * rscale * 2;
            for (int k = 0; k < 3; ++k)
              bad += std::fabs(vel->GetComponent(id, k) - (solid ? 0.0 : u[k] * vscale)) > tol * 4;
            bad += static_cast<int>(type->GetTuple1(id)) != (solid ? kSolid : kFluid);
          }
      EXPECT_EQ(bad, 0);
      // one node by hand: (4, 2, 1) centre at box_lo + (idx + 0.5) dx
      int ijk[3] = {4, 2, 1};
      const vtkIdType id = img->ComputeCellId(ijk);
      double bounds[6];
      img->GetCellBounds(id, bounds);
      EXPECT_NEAR(0.5 * (bounds[0] + bounds[1]), box_lo[0] + 4.5 * dx, 1e-12);
      EXPECT_NEAR(0.5 * (bounds[2] + bounds[3]), box_lo[1] + 2.5 * dx, 1e-12);
      EXPECT_NEAR(0.5 * (bounds[4] + bounds[5]), box_lo[2] + 1.5 * dx, 1e-12);
    }
    // A single piece is a valid dataset on its own.
    vtkNew<vtkXMLImageDataReader> piece;
    piece->SetFileName(vtk_piece_path(prefix, 250, 0).c_str());
    piece->Update();
    int ext[6];
    piece->GetOutput()->GetExtent(ext);
    EXPECT_EQ(ext[1] - ext[0], s.b.all_local_nodes[0]);
    EXPECT_EQ(piece->GetOutput()->GetNumberOfCells(),
              s.b.all_local_nodes[0] * s.b.all_local_nodes[1] * s.b.all_local_nodes[2]);
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
}

TEST(Vtk, UnwritableDirectoryThrowsOnAllRanks) {
  const int N[3] = {4, 4, 2};
  VtkCase s = make(N);
  const double box_lo[3] = {0, 0, 0};
  // a path below a regular file cannot be created
  const std::string dir = scratch_dir();
  if (world_rank() == 0) {
    std::filesystem::create_directories(dir);
    std::ofstream(dir + "/file") << "x";
  }
  MPI_Barrier(MPI_COMM_WORLD);
  EXPECT_THROW(write_vtk(s.lat, s.b, dir + "/file/flow", 0, 1.0, box_lo, 1.0, 1.0, nullptr), std::runtime_error);
  MPI_Barrier(MPI_COMM_WORLD);
  if (world_rank() == 0) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
}

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  if (world_rank() != 0) {
    auto &listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
  }
  int result = RUN_ALL_TESTS();
  int worst = 0;
  MPI_Allreduce(&result, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return worst;
}
