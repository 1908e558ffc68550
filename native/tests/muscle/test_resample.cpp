// Resampling shapes into grids and binding meshes to them.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "musclerig/core/errors.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/io/template_io.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/action_line.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/system.h"
#include "musclerig/muscle/wrapping.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/rotation.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

}  // namespace

TEST(Resample, GridOnAnEllipsoidAndErrorsNamingTheSlice) {
  mesh::TriMesh e = mesh::ellipsoid(10, 15, 50, 20, 24);
  mesh::validate_closed(e);
  MuscleGrid g = resample(e, 7, 8, Eigen::Vector3d(0, 0, -50), Eigen::Vector3d(0, 0, 50));
  EXPECT_EQ(g.node_count(), 58);
  for (int s = 0; s < 7; ++s)
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d p = g.nodes.row(g.node(s, k));
      const double f = p.x() * p.x() / 100 + p.y() * p.y() / 225 + p.z() * p.z() / 2500;
      EXPECT_NEAR(f, 1.0, 0.02);  // on the (polygonized) surface
    }
  try {
    resample(e, 7, 8, Eigen::Vector3d(30, 0, -50), Eigen::Vector3d(30, 0, 50));
    FAIL();
  } catch (const ValidationError& err) {
    EXPECT_NE(std::string(err.what()).find("slice 0"), std::string::npos) << err.what();
  }
  Eigen::Vector3d a, b;
  principal_axis(e, a, b);
  EXPECT_NEAR(std::abs(a.z() - b.z()), 100.0, 1e-6);
}

TEST(Binding, ReproducesTheMeshAtRestAndFollowsTheGrid) {
  mesh::TriMesh e = mesh::ellipsoid(10, 10, 40, 30, 36);
  MuscleGrid g = resample(e, 9, 12, Eigen::Vector3d(0, 0, -40), Eigen::Vector3d(0, 0, 40));
  SurfaceBinding b = bind_surface(g, e.V);
  std::vector<double> nodes(g.nodes.data(), g.nodes.data() + g.nodes.size());
  std::vector<float> out(3 * e.V.rows());
  deform_surface(b, nodes.data(), out.data());
  for (Eigen::Index i = 0; i < e.V.rows(); ++i)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(out[3 * i + k], e.V(i, k), 1e-4);
  for (size_t i = 0; i < nodes.size(); ++i) nodes[i] += (i % 3 == 0) ? 5.0 : 0.0;  // shift the grid in x
  deform_surface(b, nodes.data(), out.data());
  for (Eigen::Index i = 0; i < e.V.rows(); ++i) EXPECT_NEAR(out[3 * i], e.V(i, 0) + 5.0, 1e-4);
}
