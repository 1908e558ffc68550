#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <string>
#include <utility>

#include "musclerig/core/errors.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/grid_rk4.h"
#include "musclerig/muscle/integrators.h"
#include "musclerig/muscle/muscle.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/simulator.h"
#include "musclerig/mesh/volume.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

constexpr double kPi = 3.14159265358979323846;

// One free node on a spring to a fixed node: x(t) along x.
struct Oscillator {
  SpringSet springs;
  AngularSpringSet none;
  std::vector<unsigned char> kin{1, 0};
  std::vector<double> fixed{0, 0, 0, 0, 0, 0};
  Dynamics d;
  Oscillator(double k, double m, double rest) {
    springs.add(0, 1, k);
    springs.rest[0] = rest;
    d.n = 2;
    d.mass = m;
    d.damping = 0.0;
    d.elastic = &springs;
    d.angular = &none;
    d.kinematic = &kin;
  }
  // Position error at time T after starting at rest+amp.
  double run(double amp, double h, double T, std::vector<double>* trace = nullptr) {
    RK4Stepper rk;
    rk.init(2);
    std::vector<double> x{0, 0, 0, springs.rest[0] + amp, 0, 0}, v(6, 0.0);
    const int n = static_cast<int>(std::round(T / h));
    for (int i = 0; i < n; ++i) {
      rk.step(d, KinematicPath{fixed.data(), fixed.data(), 0, 1}, h, x.data(), v.data());
      if (trace) trace->push_back(x[3] - springs.rest[0]);
    }
    return x[3];
  }
};

Muscle make_muscle(MuscleParams p, double length = 120.0, double radius = 20.0) {
  mesh::TriMesh e = mesh::ellipsoid(radius, radius, 0.5 * length, 24, 32);
  mesh::validate_closed(e);
  MuscleGrid g = resample(e, p.slices, p.points, Eigen::Vector3d(0, 0, -0.5 * length), Eigen::Vector3d(0, 0, 0.5 * length));
  return Muscle(g, p, "test");
}

MuscleParams figure_params() {  // Figure 4.19's constants (the thesis's model) on the thesis's 82-point grid
  MuscleParams p = thesis_params();
  p.points = 8;
  p.slices = 10;
  p.time_step = 0.05;
  return p;
}

SimulatorFrame compress(Muscle& m, double strain, int frames = 400, double dt = 0.1) {
  const MuscleGrid& g = m.rest_grid();
  LengthDrivenSimulator sim(m, g.origin, g.insertion);
  sim.set_target_strain(strain);
  SimulatorFrame f;
  for (int i = 0; i < frames; ++i) f = sim.advance(dt);
  return f;
}

}  // namespace

TEST(Integrators, SingleSpringOscillatesWithTheAnalyticPeriod) {
  const double k = 5.0, m = 0.25;
  Oscillator osc(k, m, 10.0);
  const double period = 2 * kPi * std::sqrt(m / k);
  std::vector<double> trace;
  const double h = period / 400;
  osc.run(1.0, h, 5 * period, &trace);
  // Upward zero crossings, interpolated.
  std::vector<double> crossings;
  for (size_t i = 1; i < trace.size(); ++i)
    if (trace[i - 1] < 0 && trace[i] >= 0) crossings.push_back(h * (i - trace[i] / (trace[i] - trace[i - 1])));
  ASSERT_GE(crossings.size(), 4u);
  const double measured = (crossings.back() - crossings.front()) / (crossings.size() - 1);
  EXPECT_NEAR(measured, period, 1e-6 * period);
}

TEST(Integrators, RK4ConvergesAtFourthOrder) {
  const double k = 5.0, m = 0.25, amp = 1.0;
  Oscillator osc(k, m, 10.0);
  const double w = std::sqrt(k / m), T = 1.0;
  const double exact = 10.0 + amp * std::cos(w * T);
  const double e1 = std::abs(osc.run(amp, T / 50, T) - exact);
  const double e2 = std::abs(osc.run(amp, T / 100, T) - exact);
  const double order = std::log2(e1 / e2);
  EXPECT_NEAR(order, 4.0, 0.15) << e1 << " " << e2;
}

TEST(Muscle, ZeroForceAtRestAndStaysAtRest) {
  Muscle m = make_muscle(figure_params());
  std::vector<double> f(3 * m.node_count());
  m.forces(2, f.data());
  double worst = 0.0;
  for (double v : f) worst = std::max(worst, std::abs(v));
  EXPECT_LT(worst, 1e-9);
  const std::vector<double> before(m.positions(), m.positions() + 3 * m.node_count());
  for (int i = 0; i < 50; ++i) m.step(0.1);
  // The solver runs in float32: the shape may round to float once, and then it must not drift.
  for (int i = 0; i < 3 * m.node_count(); ++i) EXPECT_NEAR(m.positions()[i], before[i], 1e-5) << i;
  EXPECT_TRUE(m.at_rest());
  EXPECT_EQ(m.instability_count(), 0);
}

TEST(Muscle, ParticleCountAndMass) {
  MuscleParams p = figure_params();
  Muscle m = make_muscle(p);
  EXPECT_EQ(m.node_count(), 82);  // the thesis's 82-point muscle: 8 x 10 + 2 extremities
  EXPECT_DOUBLE_EQ(m.particle_mass(), 16.0 / 82);
  EXPECT_GT(mesh::surface_volume(m.faces(), m.positions()), 0.0);  // outward triangulation
}

TEST(Muscle, CompressionBulgesTheBelly) {
  Muscle m = make_muscle(figure_params());
  SimulatorFrame f = compress(m, -0.3);
  EXPECT_NEAR(f.length_ratio, 0.7, 1e-9);
  EXPECT_GT(f.mid_area_ratio, 1.05);
  EXPECT_GT(f.max_radius_ratio, 1.02);
  EXPECT_LT(f.kinetic_energy, 1e-3);
  EXPECT_EQ(m.instability_count(), 0);
}

TEST(Muscle, MoreCurvatureKeepsTheVolumeCloserToRest) {
  // Figure 4.24: 20% compression, the same elasticity, curvature 1, 5 and 10. With weak curvature
  // the free rings balloon; raising it holds the shape and the volume nearer its rest value.
  double previous_change = 1e9;
  for (double c : {1.0, 5.0, 10.0}) {
    MuscleParams p = figure_params();
    p.curvature_h = p.curvature_v = c;
    Muscle m = make_muscle(p);
    SimulatorFrame f = compress(m, -0.2);
    const double change = std::abs(f.volume_ratio - 1.0);
    EXPECT_LT(change, previous_change) << "curvature " << c << ": volume ratio " << f.volume_ratio;
    previous_change = change;
  }
  EXPECT_LT(previous_change, 0.05);
}

TEST(Muscle, ExactVolumeStaysWithinOnePercent) {
  for (Integrator integ : {Integrator::RK4, Integrator::Implicit}) {
    MuscleParams p = figure_params();
    p.elasticity_h = p.curvature_h = 2.0;  // rings that hold together
    p.fiber_stiffness = 2.0;               // fibres share the compression along the belly
    p.volume = VolumeMode::Exact;
    p.integrator = integ;
    Muscle m = make_muscle(p);
    const MuscleGrid& g = m.rest_grid();
    LengthDrivenSimulator sim(m, g.origin, g.insertion);
    sim.set_target_strain(-0.3);
    for (int i = 0; i < 300; ++i) {
      SimulatorFrame f = sim.advance(0.1);
      ASSERT_NEAR(f.volume_ratio, 1.0, 0.01) << "frame " << i;
    }
    EXPECT_GT(m.mid_slice_area() / m.rest_mid_slice_area(), 1.05);
  }
}

TEST(Muscle, ActivationBulgesAtConstantLineLength) {
  // Rings that hold together (without ring springs each meridian moves on its own, and how far the
  // shell bulges depends on a buckling). The activated rest shape is 0.7 as long and, at the same
  // volume, 1/0.7 as wide in cross-section: the muscle settles into it with the line held still.
  MuscleParams p = figure_params();
  p.elasticity_h = p.curvature_h = 0.5;
  Muscle m = make_muscle(p);
  const MuscleGrid& g = m.rest_grid();
  LengthDrivenSimulator sim(m, g.origin, g.insertion);
  m.set_activation(1.0);
  SimulatorFrame f;
  for (int i = 0; i < 400; ++i) f = sim.advance(0.1);
  EXPECT_DOUBLE_EQ(f.length_ratio, 1.0);
  EXPECT_NEAR(m.belly_length() / m.rest_belly_length(), 0.7, 1e-6);
  EXPECT_NEAR(f.mid_area_ratio, 1 / 0.7, 0.05);
  EXPECT_EQ(m.instability_count(), 0);
}

TEST(Muscle, ImplicitIsStableWhereRK4BlowsUp) {
  MuscleParams p = figure_params();
  p.elasticity_h = p.elasticity_v = 5000.0;
  p.curvature_h = p.curvature_v = 5000.0;
  p.time_step = 1.0 / 24;  // one step per frame, the line moving 0.5 mm per step
  p.integrator = Integrator::RK4;
  Muscle explicit_m = make_muscle(p);
  compress(explicit_m, -0.3, 120, 1.0 / 24);
  EXPECT_GT(explicit_m.instability_count(), 0);  // detected and reset, never NaN
  for (int i = 0; i < 3 * explicit_m.node_count(); ++i) ASSERT_TRUE(std::isfinite(explicit_m.positions()[i]));

  p.integrator = Integrator::Implicit;
  Muscle implicit_m = make_muscle(p);
  SimulatorFrame f = compress(implicit_m, -0.3, 120, 1.0 / 24);
  EXPECT_EQ(implicit_m.instability_count(), 0);
  EXPECT_NEAR(f.length_ratio, 0.7, 1e-9);
  EXPECT_GT(f.volume_ratio, 0.3);  // a stiff shell compressed this far buckles, but stays whole
  EXPECT_LT(f.volume_ratio, 2.0);
  for (int i = 0; i < 3 * implicit_m.node_count(); ++i) ASSERT_TRUE(std::isfinite(implicit_m.positions()[i]));
}

TEST(Muscle, LengthStepsizeLimitsTheLineSpeed) {
  MuscleParams p = figure_params();
  p.length_stepsize = 0.5;
  p.time_step = 0.1;
  Muscle m = make_muscle(p);
  const MuscleGrid& g = m.rest_grid();
  LengthDrivenSimulator sim(m, g.origin, g.insertion);
  sim.set_target_strain(-0.3);  // 36 mm at 0.5 mm per iteration: 72 iterations
  SimulatorFrame f = sim.advance(1.0);  // 10 iterations
  EXPECT_NEAR(sim.length(), sim.rest_length() - 5.0, 1e-9);
  EXPECT_THROW(sim.set_target_strain(-0.31), ValidationError);
  (void)f;
}

TEST(Muscle, AbsurdParametersAreRejected) {
  MuscleParams p = figure_params();
  p.total_mass = 0.0;
  EXPECT_THROW(make_muscle(p), ValidationError);
  p = figure_params();
  p.damping = std::nan("");
  EXPECT_THROW(make_muscle(p), ValidationError);
}

TEST(GridRK4, EveryKernelBuildMatchesTheGenericSpringKernels) {
  // A perturbed, moving state with moving extremities: each SIMD build of the float32 grid kernel
  // and springs.h + RK4Stepper (double) agree to float precision, on the thesis's grid and on the
  // smallest ones (one slice, three points: the ghost rows and extremity columns touch).
  for (const auto& [slices, points] : {std::pair{10, 8}, std::pair{1, 3}, std::pair{2, 5}, std::pair{16, 12}}) {
    SCOPED_TRACE(std::to_string(slices) + " slices x " + std::to_string(points) + " points");
    MuscleParams p = figure_params();
    p.slices = slices;
    p.points = points;
    p.elasticity_h = 1.5;
    p.curvature_h = 0.7;
    p.fiber_stiffness = 0.8;
    Muscle m = make_muscle(p);
    const int n = m.node_count();
    std::vector<double> x(m.positions(), m.positions() + 3 * n), v(3 * n);
    for (int i = 0; i < 3 * n; ++i) {
      x[i] += 0.7 * std::sin(1.3 * i);
      v[i] = 0.4 * std::cos(0.7 * i);
    }
    std::vector<unsigned char> kin(n, 0);
    kin[0] = kin[n - 1] = 1;
    std::vector<double> frac(n);
    const MuscleGrid& g = m.rest_grid();
    const Eigen::Vector3d u = (g.insertion - g.origin).normalized();
    for (int i = 0; i < n; ++i)
      frac[i] = (Eigen::Vector3d(g.nodes.row(i)) - g.origin).dot(u) / (g.insertion - g.origin).norm();
    Dynamics d;
    d.n = n;
    d.mass = m.particle_mass();
    d.damping = p.damping;
    d.elastic = &m.elastic();
    d.angular = &m.angular();
    d.kinematic = &kin;
    d.fiber_k = p.fiber_stiffness;
    d.fiber_fraction = frac.data();
    d.axis_from = 0;
    d.axis_to = n - 1;
    RK4Stepper ref;
    ref.init(n);
    std::vector<double> a_ref(3 * n);
    ref.acceleration(d, x.data(), v.data(), a_ref.data());
    // The extremities move 2 mm during the step.
    std::vector<double> x1 = x;
    for (int c = 0; c < 3; ++c) {
      x1[c] += 2.0 * (c == 2);
      x1[3 * (n - 1) + c] -= 1.0 + 0.5 * c;
    }
    std::vector<double> xr = x, vr = v;
    ref.step(d, KinematicPath{x.data(), x1.data(), 0, 1}, 0.01, xr.data(), vr.data());

    std::vector<const GridKernels*> builds{&generic_grid_kernels(), avx2_grid_kernels(), avx512_grid_kernels()};
    int tested = 0;
    for (const GridKernels* k : builds) {
      if (!k) continue;
      ++tested;
      SCOPED_TRACE(k->isa);
      GridRK4 grid;
      grid.use_kernels(*k);
      GridSpringConstants gk{p.elasticity_h, p.elasticity_v, p.curvature_h, p.curvature_v, p.fiber_stiffness,
                             m.particle_mass(), p.damping};
      std::vector<double> rest(m.positions(), m.positions() + 3 * n), a_grid(3 * n);
      grid.init(p.slices, p.points, gk, rest.data());
      grid.load(x.data(), v.data());
      grid.acceleration_nodes(a_grid.data());
      double scale = 0.0;  // accelerations are sums of spring forces of this size
      for (double a : a_ref) scale = std::max(scale, std::abs(a));
      for (int i = 0; i < 3 * n; ++i) ASSERT_NEAR(a_grid[i], a_ref[i], 1e-5 * scale) << i;
      const double* A0 = x.data();
      const double* B0 = x.data() + 3 * (n - 1);
      const double* A1 = x1.data();
      const double* B1 = x1.data() + 3 * (n - 1);
      grid.step(0.01, A0, B0, A1, B1, 0, 1);
      std::vector<double> xg(3 * n), vg(3 * n);
      grid.store(xg.data(), vg.data());
      for (int i = 0; i < 3 * n; ++i) {
        ASSERT_NEAR(xg[i], xr[i], 1e-6 * (1 + std::abs(xr[i]))) << i;
        ASSERT_NEAR(vg[i], vr[i], 1e-4 * (1 + std::abs(vr[i]))) << i;
      }
    }
    EXPECT_GE(tested, 1);
  }
  if (!std::getenv("MUSCLERIG_SIMD"))  // unless narrowed, the widest build runs
    EXPECT_STREQ(best_grid_kernels().isa, (avx512_grid_kernels()  ? "avx512"
                                         : avx2_grid_kernels() ? "avx2"
                                                               : "generic"));
}

#include "musclerig/muscle/constraints.h"

TEST(Constraints, ZonalRegionFollowsItsFrameAndGoalsAttract) {
  for (Integrator integ : {Integrator::RK4, Integrator::Implicit}) {
    MuscleParams p = figure_params();
    p.elasticity_h = p.curvature_h = 1.0;
    p.integrator = integ;
    Muscle m = make_muscle(p);
    // One frame, the identity at the origin; the region: slice 2.
    std::vector<double> origin{0, 0, 0}, rot{1, 0, 0, 0, 1, 0, 0, 0, 1};
    Frames frames{origin.data(), rot.data(), 1};
    std::vector<int> region;
    for (int k = 0; k < p.points; ++k) region.push_back(m.rest_grid().node(2, k));
    std::vector<ZonalConstraint> zc{bind_zonal(m, frames, 0, region, 50.0)};
    const std::vector<double> before(m.positions(), m.positions() + 3 * m.node_count());
    origin[0] = 6.0;  // the structure moves 6 mm sideways
    for (int f = 0; f < 200; ++f) {
      apply_zonal(m, zc, frames);
      m.step(0.05);
    }
    for (int i : region) {
      EXPECT_NEAR(m.positions()[3 * i] - before[3 * i], 6.0, 0.5) << "node " << i;
      EXPECT_NEAR(m.positions()[3 * i + 2], before[3 * i + 2], 0.5);
    }
    // A node far from the region moves less: the rest of the muscle only follows through its springs.
    const int far = m.rest_grid().node(8, 0);
    EXPECT_LT(m.positions()[3 * far] - before[3 * far], 6.0);
    EXPECT_EQ(m.instability_count(), 0);
  }
}
