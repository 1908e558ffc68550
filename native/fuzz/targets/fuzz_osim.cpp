// The native OpenSim model (osim/model.h) built from bytes, as musclerig_native.build_osim_model
// builds it from the description python/musclerig/osim.py makes: any counts, any indices (a few
// out of range, as a description from a hand-edited or hostile file may have), any kind numbers
// (the binding casts the description's integers), any numbers. A model that passes validate()
// is evaluated: couplers resolved, body frames, every function, every path's length and polyline
// over its wraps, its shown points, and moment arms about each coordinate.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <vector>

#include <Eigen/Geometry>

#include "../fuzz_common.h"
#include "musclerig/osim/model.h"

using namespace musclerig;
using namespace musclerig::osim;

namespace {

struct Bytes {
  FuzzedDataProvider& in;
  // MUSCLERIG_FUZZ_OSIM_TABLES=1: functions' tables always as the Python reader makes them (x
  // rising, as many y and coefficients as x, at least 2 points) and no NaN, to look past finding
  // osim-1 (a piecewise linear function read past its table at NaN or on a bad table).
  const bool tables_ok = std::getenv("MUSCLERIG_FUZZ_OSIM_TABLES") != nullptr;
  // Mostly small, sometimes anything (huge, tiny, NaN, infinite): the numbers a model file may hold.
  double real(double scale = 1.0) {
    switch (in.ConsumeIntegralInRange<int>(0, 15)) {  // no bytes left: 0, a small number
      case 11: return tables_ok ? 0.0 : std::numeric_limits<double>::quiet_NaN();
      case 12: return in.ConsumeBool() ? INFINITY : -INFINITY;
      case 13: return in.ConsumeFloatingPoint<double>();
      case 14: return 0.0;
      case 15: return in.ConsumeBool() ? 1e-300 : 1e300;
      default: return scale * (in.ConsumeIntegral<int16_t>() / 4096.0);
    }
  }
  // An index into [0, n): mostly valid, sometimes -1 (none) or just past the end.
  int index(int n, bool none_ok = true) {
    const int v = in.ConsumeIntegralInRange<int>(-2, n + 1);
    if (v == -2) return none_ok ? -1 : 0;
    if (v >= n && in.ConsumeIntegralInRange<int>(0, 7) != 7) return n > 0 ? v % n : (none_ok ? -1 : 0);
    return v;
  }
  int kind(int valid) { return in.ConsumeIntegralInRange<int>(0, 15) == 15 ? in.ConsumeIntegral<int8_t>() : in.ConsumeIntegralInRange<int>(0, valid - 1); }
  Eigen::Vector3d vec() { return {real(), real(), real()}; }
  Eigen::Matrix4d rigid() {
    Eigen::Matrix4d X = Eigen::Matrix4d::Identity();
    if (in.ConsumeBool()) {  // a rotation and a translation
      const Eigen::Vector3d a = vec();
      const double n = a.norm();
      if (n > 0 && std::isfinite(n))
        X.topLeftCorner<3, 3>() = Eigen::AngleAxisd(n, a / n).toRotationMatrix();
      X.topRightCorner<3, 1>() = vec();
    } else if (in.ConsumeBool()) {  // any 16 numbers
      for (int k = 0; k < 16; ++k) X(k / 4, k % 4) = real();
    }
    return X;
  }
  std::vector<double> list(int max) {
    std::vector<double> v(in.ConsumeIntegralInRange<int>(tables_ok ? 2 : 0, std::max(max, 2)));
    double x = real();
    if (!std::isfinite(x) && tables_ok) x = 0.0;
    for (double& e : v) e = tables_ok || in.ConsumeBool() ? (x += std::fabs(std::tanh(real())) + 1e-3) : real();  // mostly rising
    return v;
  }
};

OsimModel make(Bytes& b) {
  OsimModel m;
  const int nb = b.in.ConsumeIntegralInRange<int>(1, 6);
  const int nq = b.in.ConsumeIntegralInRange<int>(0, 6);
  const int nf = b.in.ConsumeIntegralInRange<int>(0, 6);
  m.body_count = nb;
  if (b.in.ConsumeIntegralInRange<int>(0, 31) == 31) m.body_count = b.in.ConsumeIntegralInRange<int>(-2, nb + 2);
  for (int f = 0; f < nf; ++f) {
    Function fn;
    fn.kind = static_cast<FunctionKind>(b.kind(6));
    fn.a = b.real();
    fn.b = b.real();
    const size_t k = b.in.ConsumeIntegralInRange<int>(0, 8);
    const bool consistent = b.tables_ok || b.in.ConsumeIntegralInRange<int>(0, 7) != 7;
    fn.x = b.list(8);
    if (b.tables_ok && k < 2) fn.x.resize(std::max<size_t>(fn.x.size(), 2), fn.x.back() + 1.0);
    if (consistent && !b.tables_ok) fn.x.resize(k, fn.x.empty() ? 0.0 : fn.x.back() + 1.0);
    for (auto* v : {&fn.y, &fn.cb, &fn.cc, &fn.cd}) {
      *v = b.list(8);
      if (consistent) v->resize(fn.x.size(), 0.0);
    }
    fn.inner = b.index(nf);
    m.functions.push_back(std::move(fn));
  }
  for (int j = 0; j < nb; ++j) {
    Joint jt;
    jt.parent = j == 0 ? 0 : b.index(j, false);
    jt.X_PF = b.rigid();
    jt.X_MB = b.rigid();
    for (int a = b.in.ConsumeIntegralInRange<int>(0, 6); a > 0; --a) {
      Axis ax;
      ax.rotation = b.in.ConsumeBool();
      ax.axis = b.vec();
      if (b.in.ConsumeBool()) ax.axis.normalize();  // as the binding does; a zero axis stays NaN
      ax.coordinate = b.index(nq);
      ax.function = b.index(nf);
      jt.axes.push_back(ax);
    }
    m.joints.push_back(std::move(jt));
  }
  if (b.in.ConsumeIntegralInRange<int>(0, 31) == 31) m.joints.resize(b.in.ConsumeIntegralInRange<int>(0, nb + 1));
  for (int c = b.in.ConsumeIntegralInRange<int>(0, 3); c > 0; --c)
    m.couplers.push_back({b.index(nq, false), b.index(nq, false), b.index(nf, false)});
  for (int q = 0; q < nq; ++q) m.defaults.push_back(b.real());
  const int nw = b.in.ConsumeIntegralInRange<int>(0, 3);
  for (int w = 0; w < nw; ++w) {
    WrapObject o;
    o.kind = static_cast<WrapKind>(b.kind(4));
    o.body = b.index(nb, false);
    o.X = b.rigid();
    o.axis = b.in.ConsumeIntegralInRange<int>(0, 15) == 15 ? b.in.ConsumeIntegral<int8_t>() : b.in.ConsumeIntegralInRange<int>(0, 2);
    o.sign = b.in.ConsumeIntegralInRange<int>(0, 15) == 15 ? b.in.ConsumeIntegral<int8_t>() : b.in.ConsumeIntegralInRange<int>(-1, 1);
    o.active = b.in.ConsumeIntegralInRange<int>(0, 7) != 7;
    o.radius = b.real(0.1);
    o.length = b.real(0.1);
    o.inner = b.real(0.1);
    o.outer = b.real(0.1);
    o.dims = b.vec() * 0.1;
    m.wraps.push_back(o);
  }
  for (int mu = b.in.ConsumeIntegralInRange<int>(0, 3); mu > 0; --mu) {
    Muscle out;
    out.name = "m" + std::to_string(mu);
    const int np = b.in.ConsumeIntegralInRange<int>(0, 6);
    for (int p = 0; p < np; ++p) {
      PathPoint pt;
      pt.body = b.index(nb, false);
      pt.local = b.vec() * 0.1;
      pt.condition = b.in.ConsumeIntegralInRange<int>(0, 3) == 3 ? b.index(nq) : -1;
      pt.lo = b.real();
      pt.hi = b.real();
      pt.moving = b.in.ConsumeIntegralInRange<int>(0, 3) == 3;
      for (int k = 0; k < 3; ++k) {
        pt.moving_coordinate[k] = b.index(nq);
        pt.moving_function[k] = b.index(nf);
      }
      out.points.push_back(pt);
    }
    for (int w = b.in.ConsumeIntegralInRange<int>(0, 2); w > 0; --w)
      out.wraps.push_back({b.index(nw, false), b.in.ConsumeIntegralInRange<int>(-2, np + 1),
                           b.in.ConsumeIntegralInRange<int>(-2, np + 1), static_cast<WrapMethod>(b.kind(3))});
    m.muscles.push_back(std::move(out));
  }
  return m;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzedDataProvider in(data, size);
  Bytes b{in};
  return fuzz::run_expecting_errors([&] {
    const OsimModel m = make(b);
    m.validate();
    std::vector<double> q = m.defaults;
    for (double& v : q)
      if (in.ConsumeBool()) v = b.real();
    resolve(m, q.data());
    std::vector<Eigen::Matrix4d> X;
    body_frames(m, q.data(), X);
    for (int f = 0; f < static_cast<int>(m.functions.size()); ++f) evaluate(m, f, b.real());
    std::vector<Eigen::Vector3d> poly, shown;
    for (int mu = 0; mu < static_cast<int>(m.muscles.size()); ++mu) {
      path_length(m, mu, X, q.data());
      path_length(m, mu, X, q.data(), &poly, in.ConsumeIntegralInRange<int>(0, 8));
      shown_points(m, mu, X, q.data(), shown);
    }
    std::vector<double> arms(m.muscles.size());
    for (int c = 0; c < static_cast<int>(q.size()); ++c) moment_arms(m, q.data(), c, 1e-6, arms.data());
  });
}
