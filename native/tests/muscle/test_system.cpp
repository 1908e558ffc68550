// The muscle system by hand: parallel steps that match serial ones.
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

TEST(MuscleSystem, BitIdenticalAcrossRunsAndThreadCounts) {
  const auto run = [](int threads) {
    MuscleSystem sys(threads);
    for (int m = 0; m < 6; ++m) {
      mesh::TriMesh e = mesh::ellipsoid(8 + m, 9, 40 + 3 * m, 16, 20);
      MuscleParams p = thesis_params();  // the thesis's model
      p.points = 8;
      p.slices = 7;
      p.elasticity_h = 1;
      p.time_step = 0.02;
      p.integrator = m % 2 ? Integrator::Implicit : Integrator::RK4;
      p.volume = m % 3 == 0 ? VolumeMode::Exact : VolumeMode::Approx;
      MuscleGrid g = resample(e, 7, 8, Eigen::Vector3d(0, 0, -40 - 3 * m), Eigen::Vector3d(0, 0, 40 + 3 * m));
      sys.add(std::make_unique<Muscle>(g, p));
    }
    std::vector<double> out;
    for (int f = 0; f < 30; ++f) {
      for (int m = 0; m < sys.size(); ++m) {
        const MuscleGrid& g = sys.muscle(m).rest_grid();
        const double s = 1.0 - 0.01 * f;
        sys.muscle(m).set_belly(g.origin * s, g.insertion * s + Eigen::Vector3d(0.2 * f, 0, 0));
      }
      sys.step(1.0 / 24);
    }
    for (int m = 0; m < sys.size(); ++m)
      out.insert(out.end(), sys.muscle(m).positions(), sys.muscle(m).positions() + 3 * sys.muscle(m).node_count());
    return out;
  };
  const std::vector<double> a = run(1), b = run(1), c = run(2), d = run(4);
  EXPECT_EQ(a, b);
  EXPECT_EQ(a, c);
  EXPECT_EQ(a, d);
}
