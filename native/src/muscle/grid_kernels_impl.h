// The grid kernels of grid_kernels.h, written once against a lane pack `Pack` and included by one
// translation unit per instruction set, inside that unit's own namespace. Pack provides:
//   V, W                       the lane type and width
//   load(p), store(p, v), set(x)
//   rsqrt(v)                   1/sqrt(v), to float precision
//   at_least(v, t)             max(v, t), keeping NaN
//   ssqrt(x)                   scalar sqrt
// and V supports + - * with other V values.
// Nothing here may include a header or use the standard library: an instruction-set unit must not
// emit shared inline functions compiled for its instruction set.

namespace {

using V = Pack::V;
constexpr int W = Pack::W;
constexpr float kTinyLength2 = 1e-24f;

inline V L(const float* p) { return Pack::load(p); }
inline void S(float* p, V v) { Pack::store(p, v); }

// k (L0 / |d| - 1), the spring's force on its first end per unit of d.
inline V spring_scale(V dx, V dy, V dz, const float* k, const float* rest, int i) {
  const V len2 = Pack::at_least(dx * dx + dy * dy + dz * dz, kTinyLength2);
  return L(k + i) * (L(rest + i) * Pack::rsqrt(len2) - Pack::set(1.0f));
}

// One family's spring at entry i, with d = x_i - (other end), stored in f.
inline void family(float* __restrict f, const float* __restrict k, const float* __restrict rest, int st, int i, V dx,
                   V dy, V dz) {
  const V c = spring_scale(dx, dy, dz, k, rest, i);
  S(f + i, c * dx);
  S(f + st + i, c * dy);
  S(f + 2 * st + i, c * dz);
}

void forces(const GridView& g, const float* x, int lo, int hi) {
  const int R = g.row, st = g.stride;
  const float* __restrict px = x;
  const float* __restrict py = x + st;
  const float* __restrict pz = x + 2 * st;
  const bool eh = g.on[kElasticH], ev = g.on[kElasticV], ah = g.on[kAngularH], av = g.on[kAngularV];
  float* __restrict feh = g.force[kElasticH];
  float* __restrict fev = g.force[kElasticV];
  float* __restrict fah = g.force[kAngularH];
  float* __restrict fav = g.force[kAngularV];
  const float* __restrict keh = g.stiff[kElasticH];
  const float* __restrict kev = g.stiff[kElasticV];
  const float* __restrict kah = g.stiff[kAngularH];
  const float* __restrict kav = g.stiff[kAngularV];
  const float* __restrict reh = g.rest[kElasticH];
  const float* __restrict rev = g.rest[kElasticV];
  const float* __restrict rah = g.rest[kAngularH];
  const float* __restrict rav = g.rest[kAngularV];
  const V half = Pack::set(0.5f);
  for (int i = lo; i < hi; i += W) {
    const V x0 = L(px + i), y0 = L(py + i), z0 = L(pz + i);
    if (eh || ah) {
      const V xu = L(px + i + R), yu = L(py + i + R), zu = L(pz + i + R);
      if (eh) family(feh, keh, reh, st, i, x0 - xu, y0 - yu, z0 - zu);
      if (ah)
        family(fah, kah, rah, st, i, x0 - half * (L(px + i - R) + xu), y0 - half * (L(py + i - R) + yu),
               z0 - half * (L(pz + i - R) + zu));
    }
    if (ev || av) {
      const V xn = L(px + i + 1), yn = L(py + i + 1), zn = L(pz + i + 1);
      if (ev) family(fev, kev, rev, st, i, x0 - xn, y0 - yn, z0 - zn);
      if (av)
        family(fav, kav, rav, st, i, x0 - half * (L(px + i - 1) + xn), y0 - half * (L(py + i - 1) + yn),
               z0 - half * (L(pz + i - 1) + zn));
    }
  }
}

void external(const GridView& g, const ExternalView& e, const float* x, int e0, int e1, int lo, int hi) {
  const int st = g.stride;
  const float* __restrict px = x;
  const float* __restrict py = x + st;
  const float* __restrict pz = x + 2 * st;
  float* __restrict out = g.ext;
  const float ux = px[e1] - px[e0], uy = py[e1] - py[e0], uz = pz[e1] - pz[e0];
  const float len = Pack::ssqrt(ux * ux + uy * uy + uz * uz);
  const bool fiber = e.fiber_k > 0 && len > 1e-12f;
  const float inv = fiber ? 1.0f / len : 0.0f;
  const V nx = Pack::set(ux * inv), ny = Pack::set(uy * inv), nz = Pack::set(uz * inv);
  const V ox = Pack::set(px[e0]), oy = Pack::set(py[e0]), oz = Pack::set(pz[e0]);
  const V k = Pack::set(-e.fiber_k), vlen = Pack::set(len), zero = Pack::set(0.0f);
  const V gt = Pack::set(e.goal_t), m = Pack::set(e.mass);
  const V ax = Pack::set(e.acc[0]), ay = Pack::set(e.acc[1]), az = Pack::set(e.acc[2]);
  const V wx = Pack::set(e.alpha[0]), wy = Pack::set(e.alpha[1]), wz = Pack::set(e.alpha[2]);
  const V cx = Pack::set(e.centre[0]), cy = Pack::set(e.centre[1]), cz = Pack::set(e.centre[2]);
  for (int i = lo; i < hi; i += W) {
    const V x0 = L(px + i), y0 = L(py + i), z0 = L(pz + i);
    V fx = zero, fy = zero, fz = zero;
    if (fiber) {
      const V along = (x0 - ox) * nx + (y0 - oy) * ny + (z0 - oz) * nz;
      const V c = k * (along - L(e.frac + i) * vlen);
      fx = c * nx;
      fy = c * ny;
      fz = c * nz;
    }
    if (e.goal_k) {
      const V gk = L(e.goal_k + i);
      fx = fx + gk * (L(e.goal + i) + gt * L(e.goal_d + i) - x0);
      fy = fy + gk * (L(e.goal + st + i) + gt * L(e.goal_d + st + i) - y0);
      fz = fz + gk * (L(e.goal + 2 * st + i) + gt * L(e.goal_d + 2 * st + i) - z0);
    }
    if (e.inertial) {
      // m (acc + alpha x r), r = x - centre
      const V rx = x0 - cx, ry = y0 - cy, rz = z0 - cz;
      fx = fx + m * (ax + (wy * rz - wz * ry));
      fy = fy + m * (ay + (wz * rx - wx * rz));
      fz = fz + m * (az + (wx * ry - wy * rx));
    }
    S(out + i, fx);
    S(out + st + i, fy);
    S(out + 2 * st + i, fz);
  }
}

// The forces of GridView, hoisted out of the loops (the kernels' stores cannot move them).
struct Forces {
  const float* __restrict eh;
  const float* __restrict ev;
  const float* __restrict ah;
  const float* __restrict av;
  const float* __restrict ext;
  const float* __restrict free;
  int R;
  explicit Forces(const GridView& g)
      : eh(g.on[kElasticH] ? g.force[kElasticH] : nullptr),
        ev(g.on[kElasticV] ? g.force[kElasticV] : nullptr),
        ah(g.on[kAngularH] ? g.force[kAngularH] : nullptr),
        av(g.on[kAngularV] ? g.force[kAngularV] : nullptr),
        ext(g.ext),
        free(g.free),
        R(g.row) {}
  // The resultant spring (and external) force on entry i of block o (0, stride, 2 stride).
  V at(int o, int i) const {
    const V half = Pack::set(0.5f);
    V f = Pack::set(0.0f);
    const int j = o + i;
    if (eh) f = f + (L(eh + j) - L(eh + j - R));
    if (ev) f = f + (L(ev + j) - L(ev + j - 1));
    if (ah) f = f + (L(ah + j) - half * (L(ah + j - R) + L(ah + j + R)));
    if (av) f = f + (L(av + j) - half * (L(av + j - 1) + L(av + j + 1)));
    if (ext) f = f + L(ext + j);
    return f;
  }
};

template <int Stage>
void stage_t(const GridView& g, const StageView& s, int lo, int hi) {
  const int st = g.stride;
  const Forces F(g);
  const float* x0 = s.x0;
  const float* v0 = s.v0;
  const float* v_in = s.v_in;
  float* x_out = s.x_out;
  float* v_out = s.v_out;
  float* __restrict acc_x = s.acc_x;
  float* __restrict acc_v = s.acc_v;
  const V inv_m = Pack::set(s.inv_mass), gamma = Pack::set(s.gamma), c = Pack::set(s.c), two = Pack::set(2.0f);
  for (int i = lo; i < hi; i += W) {
    const V fr = L(F.free + i);
    for (int o = 0; o < 3 * st; o += st) {
      const int j = o + i;
      const V vin = L(v_in + j);
      const V a = fr * (F.at(o, i) - gamma * vin) * inv_m;
      if (Stage == 0) {
        S(acc_x + j, vin);
        S(acc_v + j, a);
      } else if (Stage < 3) {
        S(acc_x + j, L(acc_x + j) + two * vin);
        S(acc_v + j, L(acc_v + j) + two * a);
      }
      if (Stage < 3) {
        S(x_out + j, L(x0 + j) + c * vin);
        S(v_out + j, L(v0 + j) + c * a);
      } else {
        S(x_out + j, L(x0 + j) + c * (L(acc_x + j) + vin));
        S(v_out + j, L(v0 + j) + c * (L(acc_v + j) + a));
      }
    }
  }
}

void stage(const GridView& g, const StageView& s, int which, int lo, int hi) {
  switch (which) {
    case 0: stage_t<0>(g, s, lo, hi); break;
    case 1: stage_t<1>(g, s, lo, hi); break;
    case 2: stage_t<2>(g, s, lo, hi); break;
    default: stage_t<3>(g, s, lo, hi); break;
  }
}

void acceleration(const GridView& g, const float* v, float inv_mass, float gamma, float* a, int lo, int hi) {
  const int st = g.stride;
  const Forces F(g);
  const V im = Pack::set(inv_mass), gm = Pack::set(gamma);
  for (int i = lo; i < hi; i += W) {
    const V fr = L(F.free + i);
    for (int o = 0; o < 3 * st; o += st) S(a + o + i, fr * (F.at(o, i) - gm * L(v + o + i)) * im);
  }
}

bool healthy(const float* x, const float* v, int st, int lo, int hi, const float* c, float r2) {
  int bad = 0;
  for (int i = lo; i < hi; ++i) {
    const float dx = x[i] - c[0], dy = x[st + i] - c[1], dz = x[2 * st + i] - c[2];
    const float d2 = dx * dx + dy * dy + dz * dz;                       // NaN or inf fails d2 <= r2
    const float vz = v[i] * 0.0f + v[st + i] * 0.0f + v[2 * st + i] * 0.0f;  // NaN unless all finite
    bad |= static_cast<int>(!(d2 <= r2)) | static_cast<int>(!(vz == 0.0f));
  }
  return bad == 0;
}

GridKernels table() { return GridKernels{Pack::isa, W, forces, external, stage, acceleration, healthy}; }

}  // namespace
