#include "musclerig/skin/skin.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "musclerig/core/errors.h"
#include "musclerig/core/vectors.h"

namespace musclerig::skin {

using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

constexpr double kWallGap = 0.5;  // mm (at rig scale 1) a surface keeps from its wall


// Whether the segment o + t d, t in [0, tmax], meets the box [lo, hi].
bool segment_hits_box(const Vector3d& lo, const Vector3d& hi, const Vector3d& o, const Vector3d& d, double tmax) {
  double t0 = 0.0, t1 = tmax;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d[k]) < 1e-300) {
      if (o[k] < lo[k] || o[k] > hi[k]) return false;
      continue;
    }
    double a = (lo[k] - o[k]) / d[k], b = (hi[k] - o[k]) / d[k];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
    if (t0 > t1) return false;
  }
  return true;
}

// The outermost crossing of a mesh within (0, tmax] beyond `best`, raising it.
bool mesh_outermost(const mesh::TriangleBVH& bvh, const Vector3d& o, const Vector3d& d, double tmax, double& best) {
  mesh::RayHit hit;
  return bvh.farthest(o, d, 1e-9, tmax, best, hit);
}

double frame_scale(const FrameSet& f, int frame) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(f.rot + 9 * frame);
  return std::cbrt(std::abs(R.determinant()));
}

}  // namespace

Skin::Skin(std::string name, SkinLayout layout, std::vector<Primitive> primitives)
    : name_(std::move(name)), layout_(std::move(layout)), primitives_(std::move(primitives)) {
  for (const Primitive& p : primitives_) p.validate(layout_.params.threshold);
  placed_.resize(primitives_.size());
  chains_.resize(layout_.tubes.size());
  contours_.resize(layout_.tubes.size());
  for (size_t t = 0; t < layout_.tubes.size(); ++t) contours_[t].resize(layout_.tubes[t].rows.size());
  samples_.assign(3 * layout_.sample_count, 0.0);
  dir_.assign(layout_.sample_count, Vector3d::UnitX());
  root_.assign(layout_.tubes.size(), Vector3d::Zero());
  wall_point_.assign(layout_.walls.size(), Vector3d::Zero());
  wall_scale_.assign(layout_.walls.size(), 1.0);
  loop_scratch_.resize(layout_.tubes.size());
  for (size_t t = 1; t < layout_.tubes.size(); ++t) loop_scratch_[t - 1].assign(3 * layout_.tubes[t].rays, 0.0);
  wall_normal_.assign(layout_.walls.size(), Vector3d::Zero());
  reach_scale_.assign(layout_.tubes.size(), 1.0);
  tube_misses_.resize(layout_.tubes.size());
  for (size_t t = 0; t < layout_.tubes.size(); ++t)
    for (size_t r = 0; r < layout_.tubes[t].rows.size(); ++r)
      if (layout_.tubes[t].rows[r].kind == Row::Kind::Section || layout_.tubes[t].rows[r].kind == Row::Kind::Cap)
        section_jobs_.push_back({static_cast<int>(t), static_cast<int>(r)});
  hit_t_.assign(layout_.sample_count, -1.0);
  hit_.assign(layout_.sample_count, 0);
  vertices_.assign(3 * layout_.vertex_count, 0.0);
}

void Skin::set_primitives(std::vector<Primitive> primitives) {
  for (const Primitive& p : primitives) p.validate(layout_.params.threshold);
  primitives_ = std::move(primitives);
  placed_.resize(primitives_.size());
}

namespace {

void bounds(const std::vector<double>& V, Vector3d& lo, Vector3d& hi) {
  lo.setConstant(std::numeric_limits<double>::infinity());
  hi.setConstant(-std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < V.size(); i += 3)
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::min(lo[k], V[i + k]);
      hi[k] = std::max(hi[k], V[i + k]);
    }
}

// A checked source (who: "skin 'S': bone 'B'" or "...: muscle 'M'") with its BVH; bounds left to the caller.
TriangleSource make_source(const std::string& who, const std::string& name, GroupMask groups, bool rigid,
                           const double* V, int nv, const int* F, int nf) {
  if (nv < 3 || nf < 1) throw ValidationError(who + ": an empty mesh cannot be hit by the skin's rays");
  for (int i = 0; i < 3 * nv; ++i)
    if (!std::isfinite(V[i])) throw ValidationError(who + ": its vertices are not all finite");
  for (int i = 0; i < 3 * nf; ++i)
    if (F[i] < 0 || F[i] >= nv) throw ValidationError(who + ": a face refers to vertex " + std::to_string(F[i]) +
                                                       " of " + std::to_string(nv));
  if (groups == 0) throw ValidationError(who + " belongs to no skin group");
  TriangleSource s;
  s.name = name;
  s.groups = groups;
  s.rigid = rigid;
  s.vertices.assign(V, V + 3 * nv);
  s.faces.assign(F, F + 3 * nf);
  s.bvh.build(V, nv, F, nf);
  return s;
}

}  // namespace

int Skin::add_rigid_source(const std::string& name, GroupMask groups, int frame, const double* V, int nv,
                           const int* F, int nf) {
  TriangleSource s = make_source("skin '" + name_ + "': bone '" + name + "'", name, groups, true, V, nv, F, nf);
  s.frame = frame;
  bounds(s.vertices, s.lo_local, s.hi_local);
  rigid_.push_back(std::move(s));
  return static_cast<int>(rigid_.size()) - 1;
}

int Skin::add_deforming_source(const std::string& name, GroupMask groups, const double* V, int nv, const int* F,
                               int nf) {
  TriangleSource s = make_source("skin '" + name_ + "': muscle '" + name + "'", name, groups, false, V, nv, F, nf);
  bounds(s.vertices, s.lo, s.hi);
  deforming_.push_back(std::move(s));
  return static_cast<int>(deforming_.size()) - 1;
}

void Skin::validate(int frame_count) const {
  const std::string who = "skin '" + name_ + "'";
  for (const Primitive& p : primitives_)
    if (p.frame < 0 || p.frame >= frame_count)
      throw ValidationError(who + ": " + kind_name(p.kind) + " '" + p.name + "' rides on no bone (its bone was " +
                            "deleted or renamed?); parent it to a bone of the armature");
  for (const TriangleSource& s : rigid_)
    if (s.frame < 0 || s.frame >= frame_count)
      throw ValidationError(who + ": bone '" + s.name + "' rides on no bone of the armature");
  // Every group a contour samples (beyond the root group) must hold something.
  GroupMask filled = 0;
  for (const Primitive& p : primitives_) filled |= p.groups;
  for (const TriangleSource& s : rigid_) filled |= s.groups;
  for (const TriangleSource& s : deforming_) filled |= s.groups;
  const auto check = [&](GroupMask sampled, const std::string& where) {
    const GroupMask own = sampled & ~group_bit(kRoot);
    if (own && !(own & filled) && !(sampled & group_bit(kRoot) & filled))
      throw ValidationError(who + ": the " + where + " samples groups " + describe_groups(own) +
                            ", which have nothing in them (no primitive, bone or muscle); add a primitive to " +
                            describe_groups(own & -own) + " or put something in the root group");
  };
  for (const Tube& t : layout_.tubes)
    for (size_t r = 0; r < t.rows.size(); ++r)
      if (t.rows[r].kind != Row::Kind::Loop) check(t.rows[r].groups, t.name + "'s contour " + std::to_string(r + 1));
}

void Skin::place_primitives(const FrameSet& frames, const double* angles) {
  for (size_t i = 0; i < primitives_.size(); ++i) {
    const Primitive& p = primitives_[i];
    const EllipsoidShape s = shape_at(p, angles ? angles[i] : p.angle_default);
    placed_[i] = place(p, s, frames.origin + 3 * p.frame, frames.rot + 9 * p.frame, layout_.params.threshold);
  }
}

void Skin::update_sources(const FrameSet& frames, const std::vector<const double*>& deforming) {
  if (deforming.size() != deforming_.size())
    throw ValidationError("skin '" + name_ + "': " + std::to_string(deforming_.size()) + " muscles but " +
                          std::to_string(deforming.size()) + " vertex arrays this frame");
  for (TriangleSource& s : rigid_) {
    const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(frames.rot + 9 * s.frame);
    s.origin = Vector3d(frames.origin[3 * s.frame], frames.origin[3 * s.frame + 1], frames.origin[3 * s.frame + 2]);
    s.inverse = R.inverse();
    s.lo.setConstant(std::numeric_limits<double>::infinity());
    s.hi.setConstant(-std::numeric_limits<double>::infinity());
    for (int c = 0; c < 8; ++c) {
      const Vector3d l((c & 1) ? s.hi_local[0] : s.lo_local[0], (c & 2) ? s.hi_local[1] : s.lo_local[1],
                       (c & 4) ? s.hi_local[2] : s.lo_local[2]);
      const Vector3d w = s.origin + R * l;
      s.lo = s.lo.cwiseMin(w);
      s.hi = s.hi.cwiseMax(w);
    }
  }
  for (size_t i = 0; i < deforming_.size(); ++i) {
    TriangleSource& s = deforming_[i];
    std::copy(deforming[i], deforming[i] + s.vertices.size(), s.vertices.begin());
    s.bvh.refit(s.vertices.data());
    bounds(s.vertices, s.lo, s.hi);
  }
}

bool Skin::outermost(const Vector3d& o, const Vector3d& d, double tmax, GroupMask groups, double& t) const {
  return outermost_hit(primitives_, placed_, rigid_, deforming_, layout_.params.threshold, o, d, tmax, groups, t);
}

bool outermost_hit(const std::vector<Primitive>& primitives_, const std::vector<PlacedPrimitive>& placed_,
                   const std::vector<TriangleSource>& rigid_, const std::vector<TriangleSource>& deforming_,
                   double threshold, const Vector3d& o, const Vector3d& d, double tmax, GroupMask groups, double& t) {
  double best = -1.0, x;
  thread_local std::vector<const PlacedPrimitive*> balls;
  balls.clear();
  for (size_t i = 0; i < primitives_.size(); ++i) {
    if (!(primitives_[i].groups & groups)) continue;
    const PlacedPrimitive& p = placed_[i];
    if (!segment_hits_box(p.lo, p.hi, o, d, tmax)) continue;
    if (primitives_[i].kind == PrimitiveKind::Metaball) {
      balls.push_back(&p);
    } else if (ellipsoid_exit(p, o, d, tmax, x)) {
      best = std::max(best, x);
    }
  }
  if (!balls.empty() && metaball_exit(balls.data(), static_cast<int>(balls.size()), threshold, o, d, tmax, x))
    best = std::max(best, x);
  // Meshes share the running best: a mesh whose box ends before it is not searched.
  for (const TriangleSource& s : rigid_) {
    if (!(s.groups & groups) || !segment_hits_box(s.lo, s.hi, o, d, tmax)) continue;
    mesh_outermost(s.bvh, s.inverse * (o - s.origin), s.inverse * d, tmax, best);
  }
  for (const TriangleSource& s : deforming_) {
    if (!(s.groups & groups) || !segment_hits_box(s.lo, s.hi, o, d, tmax)) continue;
    mesh_outermost(s.bvh, o, d, tmax, best);
  }
  t = best;
  return best > 0;
}

void Skin::chain_now(int tube, const FrameSet& frames) {
  const Chain& c = layout_.tubes[tube].chain;
  ChainNow& n = chains_[tube];
  const size_t np = c.points.size();
  n.P.resize(np);
  n.a.resize(np - 1);
  n.L.resize(np - 1);
  n.ref.resize(np - 1);
  for (size_t k = 0; k < np; ++k) n.P[k] = frames.point(c.points[k]);
  for (size_t k = 0; k + 1 < np; ++k) {
    const Vector3d d = n.P[k + 1] - n.P[k];
    n.L[k] = d.norm();
    n.a[k] = normalized_or(d, k > 0 ? n.a[k - 1] : Vector3d::UnitZ());
    n.ref[k] = frames.rotation(c.points[k].frame) * c.ref_local[k];
  }
}

Skin::Contour Skin::section_contour(int tube, const Row& row) const {
  const ChainNow& c = chains_[tube];
  const int k = row.segment, last = static_cast<int>(c.L.size()) - 1;
  const double s = row.fraction * c.L[k];
  const double zone = layout_.params.joint_zone;
  Contour out;
  out.origin = c.P[k] + s * c.a[k];
  Vector3d n = c.a[k];
  Vector3d ref = in_plane(c.ref[k], n);
  const auto bisector = [&](int j) {  // the plane between segments j-1 and j
    const Vector3d b = c.a[j - 1] + c.a[j];
    return normalized_or(b, any_perpendicular(c.a[j]));
  };
  const double zin = k > 0 ? zone * std::min(c.L[k - 1], c.L[k]) : 0.0;
  const double zout = k < last ? zone * std::min(c.L[k], c.L[k + 1]) : 0.0;
  if (k > 0 && s < zin) {
    const double w = s / zin;  // 0 at the joint, 1 where the zone ends
    n = normalized_or((1 - w) * bisector(k) + w * c.a[k], c.a[k]);
    const Vector3d joint_ref = in_plane(in_plane(c.ref[k - 1], c.a[k - 1]) + in_plane(c.ref[k], c.a[k]), n);
    ref = in_plane((1 - w) * joint_ref + w * in_plane(c.ref[k], c.a[k]), n);
  } else if (k < last && c.L[k] - s < zout) {
    const double w = (c.L[k] - s) / zout;
    n = normalized_or((1 - w) * bisector(k + 1) + w * c.a[k], c.a[k]);
    const Vector3d joint_ref = in_plane(in_plane(c.ref[k], c.a[k]) + in_plane(c.ref[k + 1], c.a[k + 1]), n);
    ref = in_plane((1 - w) * joint_ref + w * in_plane(c.ref[k], c.a[k]), n);
  } else {
    ref = in_plane(ref, n);
  }
  out.normal = n;
  out.ref = ref;
  return out;
}

void Skin::cast_row(int tube, int r, const FrameSet& frames) {
  const Tube& t = layout_.tubes[tube];
  const Row& row = t.rows[r];
  const Contour c = section_contour(tube, row);
  contours_[tube][r] = c;
  const double reach = layout_.params.ray_length * reach_scale_[tube];
  (void)frames;
  // Neighbouring contours' planes bound the rays, so contours never cross where a limb bends.
  Contour nb[2];
  int nnb = 0;
  const bool cap = row.kind == Row::Kind::Cap;
  if (!cap && r > 0 && t.rows[r - 1].kind == Row::Kind::Section) nb[nnb++] = section_contour(tube, t.rows[r - 1]);
  if (!cap && r + 1 < static_cast<int>(t.rows.size()) && t.rows[r + 1].kind == Row::Kind::Section)
    nb[nnb++] = section_contour(tube, t.rows[r + 1]);
  const Vector3d side = c.normal.cross(c.ref);
  const double lat_c = cap ? std::cos(row.blend) : 1.0, lat_s = cap ? std::sin(row.blend) : 0.0;
  for (int j = 0; j < t.rays; ++j) {
    const double th = t.ray_angle[j];
    const Vector3d d = lat_c * (std::cos(th) * c.ref + std::sin(th) * side) + lat_s * c.normal;
    double tmax = wall_limit(row.walls, c.origin, d, reach);
    if (!cap) tmax = joint_limit(tube, row, c.origin, d, tmax);
    for (int q = 0; q < nnb; ++q) {
      const double den = nb[q].normal.dot(d);
      if (std::abs(den) < 1e-9) continue;
      const double x = nb[q].normal.dot(nb[q].origin - c.origin) / den;
      if (x > 0) tmax = std::min(tmax, 0.95 * x);
    }
    const int idx = t.first_sample + r * t.rays + j;
    double hit;
    const bool ok = outermost(c.origin, d, tmax, row.groups, hit);
    hit_[idx] = ok;
    hit_t_[idx] = ok ? hit : -1.0;
    dir_[idx] = d;
    const Vector3d p = c.origin + (ok ? hit : 0.0) * d;
    for (int k = 0; k < 3; ++k) samples_[3 * idx + k] = p[k];
  }
  // The pole: one ray along the tube's end from its last contour's centre.
  if (r + 1 == static_cast<int>(t.rows.size())) {
    const ChainNow& ch = chains_[tube];
    const Vector3d d = c.normal;
    const Vector3d tip = ch.P.back();
    double hit;
    const double reach_pole = std::max(reach, 2.0 * (tip - c.origin).norm());
    const bool ok = outermost(c.origin, d, reach_pole, row.groups, hit);
    const Vector3d p = ok ? Vector3d(c.origin + hit * d) : tip;
    for (int k = 0; k < 3; ++k) samples_[3 * t.pole_sample + k] = p[k];
    hit_[t.pole_sample] = ok;
  }
}

double Skin::joint_limit(int tube, const Row& row, const Vector3d& o, const Vector3d& d, double tmax) const {
  // A contour's rays stay on their side of the planes halving the bends at its segment's joints,
  // so the two sides of a bent elbow or knee meet there in a crease and never pass each other.
  const ChainNow& c = chains_[tube];
  const int k = row.segment, last = static_cast<int>(c.L.size()) - 1;
  const double gap = kWallGap * reach_scale_[tube];
  const auto hold = [&](const Vector3d& p, const Vector3d& n) {  // keep (x - p).n >= 0
    const double side = (o - p).dot(n), toward = d.dot(n);
    if (side > 0 && toward < 0) tmax = std::min(tmax, std::max(0.0, side - gap) / -toward);
  };
  if (k > 0 && row.fraction > 0) hold(c.P[k], normalized_or(c.a[k - 1] + c.a[k], c.a[k]));
  if (k < last) hold(c.P[k + 1], -normalized_or(c.a[k] + c.a[k + 1], c.a[k]));
  return tmax;
}

double Skin::wall_limit(unsigned walls, const Vector3d& o, const Vector3d& d, double tmax) const {
  for (size_t w = 0; walls; ++w, walls >>= 1) {
    if (!(walls & 1u)) continue;
    const Vector3d& p = wall_point_[w];
    const Vector3d& n = wall_normal_[w];
    const double side = (o - p).dot(n), toward = d.dot(n);
    if (side <= 0 || toward >= 0) continue;  // a ray that starts across the wall is not held back
    tmax = std::min(tmax, std::max(0.0, side - kWallGap * wall_scale_[w]) / -toward);
  }
  return tmax;
}

void Skin::order_transitions(int tube) {
  const Tube& t = layout_.tubes[tube];
  // Legs only: a leg's loop (its half of the torso's bottom ring) lies across the thigh, so "along
  // the leg" orders its junction. An arm's loop (the hole in the torso's side) runs along the arm.
  if (t.rows.empty() || (t.rows[0].piece != Piece::RightLeg && t.rows[0].piece != Piece::LeftLeg)) return;
  int first = 0;
  while (first < static_cast<int>(t.rows.size()) && t.rows[first].kind != Row::Kind::Section) ++first;
  if (first >= static_cast<int>(t.rows.size()) || first < 2) return;
  const Contour& f = contours_[tube][first];
  for (int j = 0; j < t.rays; ++j) {
    const auto at = [&](int r) { return &samples_[3 * (t.first_sample + r * t.rays + j)]; };
    const auto height = [&](int r) { return f.normal.dot(Vector3d(at(r)) - f.origin); };
    const double h0 = height(0), hf = height(first);
    double prev = h0;
    for (int r = 1; r < first; ++r) {
      const double w = static_cast<double>(r) / first;
      const double h = height(r);
      const double want = std::min(hf, std::max({h, (1 - w) * h0 + w * hf, prev}));
      if (want != h) {
        double* p = at(r);
        for (int k = 0; k < 3; ++k) p[k] += (want - h) * f.normal[k];
      }
      prev = want;
    }
  }
}

void Skin::cast_transition(int tube, int r) {
  const Tube& t = layout_.tubes[tube];
  const Row& row = t.rows[r];
  const int first = static_cast<int>(std::find_if(t.rows.begin(), t.rows.end(), [](const Row& x) {
                                       return x.kind == Row::Kind::Section;
                                     }) - t.rows.begin());
  const Contour& f = contours_[tube][first];
  const Vector3d root = root_[tube];
  const double w = row.blend;
  const Vector3d o = (1 - w) * root + w * f.origin;
  contours_[tube][r] = {o, f.normal, f.ref};
  const Vector3d side = f.normal.cross(f.ref);
  const double reach = layout_.params.ray_length * reach_scale_[tube];
  // Rays from the root blending from toward the loop to around the first contour.
  for (int j = 0; j < t.rays; ++j) {
    const double th = t.ray_angle[j];
    const Vector3d D = std::cos(th) * f.ref + std::sin(th) * side;
    const Vector3d Q(&loop_scratch_[tube - 1][3 * j]);  // the loop, resampled
    const Vector3d toward = normalized_or(Q - root, D);
    const Vector3d d = normalized_or((1 - w) * toward + w * D, D);
    const int idx = t.first_sample + r * t.rays + j;
    // Near the loop a ray looks about as far as the loop (not through the torso to its far side).
    const double look = (1 - w) * 1.25 * (Q - o).norm() + w * reach;
    double tmax = wall_limit(row.walls, o, d, std::min(reach, look));
    // A junction's rays stay behind the limb's first contour: where the limb bends at its root
    // (a hip flexed, an arm raised) the junction creases there rather than folding over it.
    const double side_f = (f.origin - o).dot(f.normal), toward_f = d.dot(f.normal);
    if (side_f > 0 && toward_f > 1e-9) tmax = std::min(tmax, 0.98 * side_f / toward_f);
    double hit;
    const bool ok = outermost(o, d, tmax, row.groups, hit);
    hit_[idx] = ok;
    hit_t_[idx] = ok ? hit : -1.0;
    dir_[idx] = d;
    const Vector3d p = o + (ok ? hit : 0.0) * d;
    for (int k = 0; k < 3; ++k) samples_[3 * idx + k] = p[k];
  }
}


void Skin::fill_misses(int tube) {
  const Tube& t = layout_.tubes[tube];
  std::vector<RowMiss>& report = tube_misses_[tube];
  report.clear();
  const int R = t.rays;
  const int nrows = static_cast<int>(t.rows.size());
  const auto has_hits = [&](int r) {
    for (int j = 0; j < R; ++j)
      if (hit_[t.first_sample + r * R + j]) return true;
    return false;
  };
  for (int r = 0; r < nrows; ++r) {
    if (t.rows[r].kind == Row::Kind::Loop) continue;
    const int base = t.first_sample + r * R;
    int missed = 0;
    for (int j = 0; j < R; ++j) missed += !hit_[base + j];
    if (missed == 0) continue;
    report.push_back({tube, r, missed});
    if (missed < R) {  // from the row's nearest hits on either side, round the contour
      for (int j = 0; j < R; ++j) {
        if (hit_[base + j]) continue;
        int a = 1, b = 1;
        while (!hit_[base + (j - a + R) % R]) ++a;
        while (!hit_[base + (j + b) % R]) ++b;
        const double ta = hit_t_[base + (j - a + R) % R], tb = hit_t_[base + (j + b) % R];
        hit_t_[base + j] = ta + (tb - ta) * a / static_cast<double>(a + b);
      }
    } else {  // from the nearest row with hits, ray by ray
      int src = -1;
      for (int q = 1; q < nrows && src < 0; ++q) {
        if (r - q >= 0 && t.rows[r - q].kind != Row::Kind::Loop && has_hits(r - q)) src = r - q;
        else if (r + q < nrows && has_hits(r + q)) src = r + q;
      }
      for (int j = 0; j < R; ++j)
        hit_t_[base + j] = src >= 0 ? std::max(0.0, hit_t_[t.first_sample + src * R + j]) : 0.05 * layout_.params.ray_length;
    }
    const Vector3d& o = contours_[tube][r].origin;
    for (int j = 0; j < R; ++j) {
      if (hit_[base + j]) continue;
      const Vector3d p = o + hit_t_[base + j] * dir_[base + j];
      for (int k = 0; k < 3; ++k) samples_[3 * (base + j) + k] = p[k];
    }
  }
}

void Skin::tessellate(int tube) {
  const Tube& t = layout_.tubes[tube];
  const int R = t.rays;
  // A limb's first ring is its junction loop, whose vertices the torso (and the seam) place.
  for (int i = tube == 0 ? 0 : 1; i < t.tess_rows; ++i) {
    const int* rows = &t.along_row[4 * i];
    const double* wr = &t.along_weight[4 * i];
    for (int j = 0; j < t.tess_cols; ++j) {
      const int v = t.vertex[i * t.tess_cols + j];
      if (v < 0) continue;
      const int* rays = &t.around_ray[4 * j];
      const double* wc = &t.around_weight[4 * j];
      double p[3] = {0, 0, 0};
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
          const double w = wr[a] * wc[b];
          const double* s = &samples_[3 * (t.first_sample + rows[a] * R + rays[b])];
          p[0] += w * s[0];
          p[1] += w * s[1];
          p[2] += w * s[2];
        }
      for (int k = 0; k < 3; ++k) vertices_[3 * v + k] = p[k];
    }
  }
  for (int k = 0; k < 3; ++k) vertices_[3 * t.pole_vertex + k] = samples_[3 * t.pole_sample + k];
}

void Skin::seam_step(const FrameSet& frames) {
  const SkinLayout& L = layout_;
  const int K = static_cast<int>(L.seam_dir_local.size());
  const Vector3d o = frames.point(L.seam_origin);
  const Matrix3d R = frames.rotation(L.seam_frame);
  const Vector3d up = R * L.seam_up_local;
  const Vector3d F(&vertices_[3 * L.seam_front_vertex]), B(&vertices_[3 * L.seam_back_vertex]);
  const double reach = L.params.ray_length * reach_scale_[0];
  for (int k = 0; k < K; ++k) {
    const Vector3d d = R * L.seam_dir_local[k];
    double hit;
    const int idx = L.seam_first_sample + k;
    const bool ok = outermost(o, d, reach, L.seam_groups, hit);
    hit_[idx] = ok;
    // Under the crotch the seam runs no higher than the line from the front to the back of the
    // bottom ring (a little above it at most), so that each leg's loop stays one simple ring.
    const Vector3d line = F + (B - F) * (k + 1.0) / (K + 1.0);
    Vector3d p = ok ? Vector3d(o + hit * d) : line;
    const double above = (p - line).dot(up) - 0.05 * (B - F).norm();
    if (above > 0) p -= above * up;
    for (int c = 0; c < 3; ++c) samples_[3 * idx + c] = p[c];
  }
  const auto control = [&](int c) -> Vector3d {
    if (c == 0) return F;
    if (c == K + 1) return B;
    return Vector3d(&samples_[3 * (L.seam_first_sample + c - 1)]);
  };
  for (size_t q = 0; q < L.seam_vertex.size(); ++q) {
    Vector3d p = Vector3d::Zero();
    for (int a = 0; a < 4; ++a) p += L.seam_weight[4 * q + a] * control(L.seam_control[4 * q + a]);
    for (int c = 0; c < 3; ++c) vertices_[3 * L.seam_vertex[q] + c] = p[c];
  }
}

void Skin::evaluate(const FrameSet& frames, const double* angles, const std::vector<const double*>& deforming,
                    ThreadPool& pool) {
  place_primitives(frames, angles);
  update_sources(frames, deforming);
  for (size_t t = 0; t < layout_.tubes.size(); ++t) {
    chain_now(static_cast<int>(t), frames);
    const Tube& tube = layout_.tubes[t];
    reach_scale_[t] = frame_scale(frames, tube.chain.points[0].frame);
    if (tube.root.frame >= 0) root_[t] = frames.point(tube.root);
  }
  for (size_t w = 0; w < layout_.walls.size(); ++w) {
    const Wall& wall = layout_.walls[w];
    wall_point_[w] = frames.point(wall.point);
    wall_normal_[w] = frames.rotation(wall.point.frame) * wall.normal_local;
    wall_scale_[w] = frame_scale(frames, wall.point.frame);
  }
  // Every contour on the skeleton, in parallel; then the torso and the crotch seam.
  const std::function<void(int)> sections = [&](int i) { cast_row(section_jobs_[i].first, section_jobs_[i].second, frames); };
  pool.parallel_for(static_cast<int>(section_jobs_.size()), sections);
  fill_misses(0);
  tessellate(0);
  seam_step(frames);
  // The limbs from their junction loops: the loop resampled as the first row, the transitions cast.
  const std::function<void(int)> limb = [&](int i) {
    const int ti = i + 1;
    const Tube& t = layout_.tubes[ti];
    const int L = static_cast<int>(t.loop.size());
    double* Q = &loop_scratch_[i][0];
    const int tess = L / t.rays;  // the loop has tessellation vertices per span: its knots are every tess-th
    for (int j = 0; j < t.rays; ++j)
      for (int k = 0; k < 3; ++k) Q[3 * j + k] = vertices_[3 * t.loop[j * tess] + k];
    // The limb's first control points are the resampled loop's knots: its patch starts at the loop
    // (the periodic B-spline over them runs just inside it, smoothed as the rest of the skin is).
    std::copy(Q, Q + 3 * t.rays, &samples_[3 * t.first_sample]);
    for (int j = 0; j < t.rays; ++j) hit_[t.first_sample + j] = 1;
    for (size_t r = 0; r < t.rows.size(); ++r)
      if (t.rows[r].kind == Row::Kind::Transition) cast_transition(ti, static_cast<int>(r));
    fill_misses(ti);
    order_transitions(ti);
    tessellate(ti);
  };
  pool.parallel_for(static_cast<int>(layout_.tubes.size()) - 1, limb);
  smooth_junctions();
  misses_.clear();
  for (const auto& m : tube_misses_) misses_.insert(misses_.end(), m.begin(), m.end());
}

void Skin::smooth_junctions() {
  // Taubin's lambda|mu passes: smooths the crease where two patches meet without shrinking the band.
  const SkinLayout& L = layout_;
  const int n = static_cast<int>(L.smooth_vertex.size());
  smooth_scratch_.resize(3 * n);
  for (int pass = 0; pass < 2 * L.params.smoothing; ++pass) {
    const double f = pass % 2 == 0 ? 0.5 : -0.53;
    for (int i = 0; i < n; ++i) {
      const int v = L.smooth_vertex[i];
      double c[3] = {0, 0, 0};
      const int a = L.smooth_start[i], b = L.smooth_start[i + 1];
      for (int q = a; q < b; ++q)
        for (int k = 0; k < 3; ++k) c[k] += vertices_[3 * L.smooth_neighbour[q] + k];
      for (int k = 0; k < 3; ++k) {
        const double x = vertices_[3 * v + k];
        smooth_scratch_[3 * i + k] = x + f * (c[k] / std::max(1, b - a) - x);
      }
    }
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) vertices_[3 * L.smooth_vertex[i] + k] = smooth_scratch_[3 * i + k];
  }
}

void Skin::write(float* out, const double* A) const {
  const int n = layout_.vertex_count;
  for (int i = 0; i < n; ++i) {
    const double* p = &vertices_[3 * i];
    for (int r = 0; r < 3; ++r)
      out[3 * i + r] = static_cast<float>(A ? A[4 * r] * p[0] + A[4 * r + 1] * p[1] + A[4 * r + 2] * p[2] + A[4 * r + 3]
                                            : p[r]);
  }
}

std::string Skin::miss_report() const {
  std::string out;
  for (const RowMiss& m : misses_) {
    const Tube& t = layout_.tubes[m.tube];
    if (!out.empty()) out += "; ";
    out += t.name + ": " + std::to_string(m.rays) + " of " + std::to_string(t.rays) + " rays on contour " +
           std::to_string(m.row + 1) + " (groups " + describe_groups(t.rows[m.row].groups & ~group_bit(kRoot)) +
           ") hit nothing";
  }
  return out;
}

}  // namespace musclerig::skin
