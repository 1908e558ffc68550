#include "musclerig/skin/layout.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include <Eigen/Geometry>

#include "musclerig/core/errors.h"
#include "musclerig/core/vectors.h"

namespace musclerig::skin {

using Eigen::Matrix3d;
using Eigen::Vector3d;

Vector3d FrameSet::point(const RigPoint& p) const {
  const double* o = origin + 3 * p.frame;
  const double* r = rot + 9 * p.frame;
  Vector3d out;
  for (int i = 0; i < 3; ++i) out[i] = o[i] + r[3 * i] * p.local[0] + r[3 * i + 1] * p.local[1] + r[3 * i + 2] * p.local[2];
  return out;
}

Matrix3d FrameSet::rotation(int frame) const {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(rot + 9 * frame);
  const double s = std::cbrt(std::abs(R.determinant()));
  return R / (s > 0 ? s : 1.0);
}

const char* piece_name(Piece p) {
  static const char* names[] = {"front_torso", "back_torso", "hip",       "head",      "right_arm", "left_arm",
                                "right_hand",  "left_hand",  "right_leg", "left_leg",  "right_foot", "left_foot"};
  const int i = static_cast<int>(p);
  return i >= 0 && i < static_cast<int>(Piece::Count) ? names[i] : "?";
}

// ---- B-spline bases -------------------------------------------------------------------------------

namespace {

// Cox-de Boor: the 4 nonzero cubic basis functions at u on knots t (span s: t[s] <= u < t[s+1]).
void cubic_basis(const std::vector<double>& t, int s, double u, double* N) {
  double left[4], right[4];
  N[0] = 1.0;
  for (int j = 1; j <= 3; ++j) {
    left[j] = u - t[s + 1 - j];
    right[j] = t[s + j] - u;
    double saved = 0.0;
    for (int r = 0; r < j; ++r) {
      const double den = right[r + 1] + left[j - r];
      const double tmp = den != 0 ? N[r] / den : 0.0;
      N[r] = saved + right[r + 1] * tmp;
      saved = left[j - r] * tmp;
    }
    N[j] = saved;
  }
}

double clamped_knot(int n, int i) { return std::clamp(i - 3, 0, n - 3); }

double greville(int n, int k) {
  return (clamped_knot(n, k + 1) + clamped_knot(n, k + 2) + clamped_knot(n, k + 3)) / 3.0;
}

}  // namespace

void clamped_basis(int n, double u, int* index, double* weight) {
  std::vector<double> t(n + 4);
  for (int i = 0; i < n + 4; ++i) t[i] = clamped_knot(n, i);
  u = std::clamp(u, 0.0, static_cast<double>(n - 3));
  int s = 3 + std::min(static_cast<int>(std::floor(u)), n - 4);  // t[s] <= u < t[s+1] (u = end: last span)
  cubic_basis(t, s, u, weight);
  for (int k = 0; k < 4; ++k) index[k] = s - 3 + k;
}

void periodic_basis(int n, double u, int* index, double* weight) {
  const double f = std::floor(u);
  const double x = u - f;
  const int j = static_cast<int>(f);
  const double x2 = x * x, x3 = x2 * x;
  weight[0] = (1 - x) * (1 - x) * (1 - x) / 6.0;
  weight[1] = (3 * x3 - 6 * x2 + 4) / 6.0;
  weight[2] = (-3 * x3 + 3 * x2 + 3 * x + 1) / 6.0;
  weight[3] = x3 / 6.0;
  for (int k = 0; k < 4; ++k) index[k] = (((j - 1 + k) % n) + n) % n;
}

// ---- building -------------------------------------------------------------------------------------

namespace {


RigPoint local_point(const FrameSet& f, int frame, const Vector3d& world) {
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(f.rot + 9 * frame);
  const Vector3d o(f.origin[3 * frame], f.origin[3 * frame + 1], f.origin[3 * frame + 2]);
  RigPoint p;
  p.frame = frame;
  p.local = R.inverse() * (world - o);
  return p;
}

constexpr int kCapRows = 3;      // dome rows at each tube's end
constexpr double kCapAt = 0.5;   // where along the last segment the dome's centre is

bool nt_too_small(int n) { return n < kCapRows + 4; }

struct Builder {
  const SkinRig& rig;
  const FrameSet& rest;
  const SkinParams& params;
  SkinLayout out;
  Vector3d up, right, forward;
  int next_vertex = 0;
  int next_sample = 0;

  Builder(const SkinRig& r, const FrameSet& f, const SkinParams& p) : rig(r), rest(f), params(p) {}

  void check_point(const RigPoint& p, const std::string& what) const {
    if (p.frame < 0 || p.frame >= rest.count)
      throw ValidationError("skin: " + what + " has no frame (map its joint to a bone)");
    if (!p.local.allFinite()) throw ValidationError("skin: " + what + " is not a finite point");
  }

  Vector3d at(const RigPoint& p) const { return rest.point(p); }

  // Chain geometry at rest.
  struct ChainRest {
    std::vector<Vector3d> P, a;
    std::vector<double> L, s;  // segment lengths, arc length at each point
  };
  ChainRest chain_rest(const Chain& c) const {
    ChainRest r;
    for (const RigPoint& p : c.points) r.P.push_back(at(p));
    r.s.push_back(0.0);
    for (size_t k = 0; k + 1 < r.P.size(); ++k) {
      const Vector3d d = r.P[k + 1] - r.P[k];
      r.L.push_back(d.norm());
      r.a.push_back(normalized_or(d, up));
      r.s.push_back(r.s.back() + r.L.back());
    }
    return r;
  }

  // Segment and fraction at arc length s along a chain.
  static void locate(const ChainRest& c, double s, int& seg, double& frac) {
    const int n = static_cast<int>(c.L.size());
    seg = n - 1;
    for (int k = 0; k < n; ++k)
      if (s <= c.s[k + 1] || k == n - 1) {
        seg = k;
        break;
      }
    frac = c.L[seg] > 0 ? std::clamp((s - c.s[seg]) / c.L[seg], 0.0, 1.0) : 0.0;
  }

  // Reference directions: ray 0 toward the front, carried along the chain by the rotation from one
  // segment's direction to the next (a foot's ray 0 points up from the shank's front).
  void set_references(Chain& c, const ChainRest& r, const Vector3d& start_ref) const {
    Vector3d ref = in_plane(start_ref, r.a[0]);
    c.ref_local.clear();
    for (size_t k = 0; k < r.a.size(); ++k) {
      if (k > 0) {
        const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(r.a[k - 1], r.a[k]);
        ref = in_plane(q * ref, r.a[k]);
      }
      c.ref_local.push_back(rest.rotation(c.points[k].frame).transpose() * ref);
    }
  }

  // A section row's contour frame at rest (origin, normal, ray 0), as skin.cpp computes it.
  void contour_at_rest(const Tube& t, const ChainRest& c, const Row& row, Vector3d& o, Vector3d& n, Vector3d& ref) const {
    const int k = row.segment;
    const double s = row.fraction * c.L[k];
    o = c.P[k] + s * c.a[k];
    n = c.a[k];
    ref = in_plane(rest.rotation(t.chain.points[k].frame) * t.chain.ref_local[k], n);
  }

  void tessellation(Tube& t, int control_rows) const {
    const int tess = params.tessellation;
    t.tess_rows = (control_rows - 3) * tess + 1;
    t.tess_cols = t.rays * tess;
    t.along_row.resize(4 * t.tess_rows);
    t.along_weight.resize(4 * t.tess_rows);
    for (int i = 0; i < t.tess_rows; ++i)
      clamped_basis(control_rows, static_cast<double>(i) / tess, &t.along_row[4 * i], &t.along_weight[4 * i]);
    t.around_ray.resize(4 * t.tess_cols);
    t.around_weight.resize(4 * t.tess_cols);
    for (int j = 0; j < t.tess_cols; ++j)
      periodic_basis(t.rays, static_cast<double>(j) / tess, &t.around_ray[4 * j], &t.around_weight[4 * j]);
  }

  // The control row whose Greville abscissa is nearest tessellated row i.
  int control_row_of(const Tube& t, int i) const {
    const int n = static_cast<int>(t.rows.size());
    const double u = static_cast<double>(i) / params.tessellation;
    int best = 0;
    double d = 1e300;
    for (int k = 0; k < n; ++k)
      if (std::abs(greville(n, k) - u) < d) {
        d = std::abs(greville(n, k) - u);
        best = k;
      }
    return best;
  }

  // Arc length along the tube's chain of tessellated row i (through the control rows' abscissae).
  double tess_arc(const std::vector<double>& row_arc, int i) const {
    const int n = static_cast<int>(row_arc.size());
    const double u = static_cast<double>(i) / params.tessellation;
    for (int k = 0; k + 1 < n; ++k) {
      const double g0 = greville(n, k), g1 = greville(n, k + 1);
      if (u <= g1 || k + 2 == n) {
        const double w = g1 > g0 ? std::clamp((u - g0) / (g1 - g0), 0.0, 1.0) : 0.0;
        return row_arc[k] + w * (row_arc[k + 1] - row_arc[k]);
      }
    }
    return row_arc.back();
  }

  // Dome rows at the tube's end: rays from the last section's centre, tilting toward the end.
  static void add_cap(Tube& t, std::vector<double>& arc, double centre_s, double end_s) {
    const Row last = t.rows.back();
    for (int k = 1; k <= kCapRows; ++k) {
      Row r = last;
      r.kind = Row::Kind::Cap;
      r.blend = 0.5 * M_PI * k / (kCapRows + 1);
      t.rows.push_back(r);
      arc.push_back(centre_s + (end_s - centre_s) * std::sin(r.blend));
    }
  }

  void add_tri(int a, int b, int c, Piece p) {
    out.faces.insert(out.faces.end(), {a, b, c});
    out.face_piece.push_back(static_cast<int>(p));
  }

  SkinLayout build();

  // The vertices within a few rings of every junction loop, with their neighbours.
  void smoothing_band() {
    const int nv = out.vertex_count;
    std::vector<std::set<int>> adj(nv);
    for (size_t f = 0; f < out.faces.size(); f += 3)
      for (int k = 0; k < 3; ++k) {
        const int a = out.faces[f + k], b = out.faces[f + (k + 1) % 3];
        adj[a].insert(b);
        adj[b].insert(a);
      }
    std::vector<int> depth(nv, -1);
    std::vector<int> frontier;
    for (const Tube& t : out.tubes)
      for (int v : t.loop)
        if (depth[v] < 0) {
          depth[v] = 0;
          frontier.push_back(v);
        }
    const int rings = params.tessellation + 1;
    for (int d = 1; d <= rings; ++d) {
      std::vector<int> next;
      for (int v : frontier)
        for (int w : adj[v])
          if (depth[w] < 0) {
            depth[w] = d;
            next.push_back(w);
          }
      frontier = next;
    }
    out.smooth_start.push_back(0);
    for (int v = 0; v < nv; ++v) {
      if (depth[v] < 0) continue;
      out.smooth_vertex.push_back(v);
      out.smooth_neighbour.insert(out.smooth_neighbour.end(), adj[v].begin(), adj[v].end());
      out.smooth_start.push_back(static_cast<int>(out.smooth_neighbour.size()));
    }
  }
};

SkinLayout Builder::build() {
  params.validate("skin");
  out.params = params;
  if (rig.spine.size() < 2) throw ValidationError("skin: the spine needs at least the pelvis and the head joint");
  if (rig.spine_groups.size() + 1 != rig.spine.size())
    throw ValidationError("skin: the spine has " + std::to_string(rig.spine.size()) + " points but " +
                          std::to_string(rig.spine_groups.size()) + " segment groups");
  for (size_t k = 0; k < rig.spine.size(); ++k) check_point(rig.spine[k], "spine point " + std::to_string(k + 1));
  check_point(rig.head_top, "the top of the head");
  const char* sides[2] = {"right", "left"};
  for (int s = 0; s < 2; ++s) {
    const std::string side = sides[s];
    check_point(rig.arms[s].shoulder, "the " + side + " shoulder");
    check_point(rig.arms[s].elbow, "the " + side + " elbow");
    check_point(rig.arms[s].wrist, "the " + side + " wrist");
    check_point(rig.arms[s].hand_tip, "the " + side + " hand's tip");
    check_point(rig.legs[s].hip, "the " + side + " hip");
    check_point(rig.legs[s].knee, "the " + side + " knee");
    check_point(rig.legs[s].ankle, "the " + side + " ankle");
    check_point(rig.legs[s].toe_tip, "the " + side + " toes' tip");
  }

  // The body's axes at rest: up along the spine, right from the left hip to the right one.
  const Vector3d pelvis = at(rig.spine.front());
  up = normalized_or(at(rig.spine.back()) - pelvis, Vector3d::UnitZ());
  right = at(rig.legs[0].hip) - at(rig.legs[1].hip);
  right = right - right.dot(up) * up;
  if (right.norm() < 1e-6) throw ValidationError("skin: the right and left hips coincide");
  right.normalize();
  forward = up.cross(right);

  const double hip_h = 0.5 * (at(rig.legs[0].hip) + at(rig.legs[1].hip)).dot(up);
  const double thigh = 0.5 * ((at(rig.legs[0].hip) - at(rig.legs[0].knee)).norm() +
                              (at(rig.legs[1].hip) - at(rig.legs[1].knee)).norm());
  const double crotch_h = hip_h - 0.25 * thigh;
  const Vector3d crotch = pelvis + (crotch_h - pelvis.dot(up)) * up;

  // ---- the torso: crotch, spine, head top ------------------------------------------------------
  Tube torso;
  torso.name = "torso";
  torso.rays = 2 * params.rays;
  std::vector<GroupMask> seg_groups;
  torso.chain.points.push_back(local_point(rest, rig.spine.front().frame, crotch));
  torso.chain.points.push_back(rig.spine.front());
  seg_groups.push_back(rig.crotch_groups);
  for (size_t k = 1; k < rig.spine.size(); ++k) {
    if ((at(rig.spine[k]) - at(torso.chain.points.back())).norm() < 1.0) continue;  // same place (pelvis = vl1)
    torso.chain.points.push_back(rig.spine[k]);
    seg_groups.push_back(rig.spine_groups[k - 1]);
  }
  torso.chain.points.push_back(rig.head_top);
  seg_groups.push_back(rig.head_groups);
  const ChainRest tc = chain_rest(torso.chain);
  for (size_t k = 0; k < tc.L.size(); ++k)
    if (tc.L[k] < 1.0) throw ValidationError("skin: two torso landmarks coincide (segment " + std::to_string(k + 1) + ")");
  set_references(torso.chain, tc, forward);
  const double torso_len = tc.s.back();
  if (nt_too_small(params.torso_sections)) throw ValidationError("skin: Torso Sections must exceed the head's " +
                                                                  std::to_string(kCapRows) + " dome rows by 4");

  // Arm holes: heights on the torso and the lateral angle, from the shoulders at rest.
  struct Hole { double s_lo, s_hi, theta; Vector3d lateral, centre_axis; double radius; };
  Hole holes[2];
  const auto arc_at_height = [&](double h) {  // first torso arc length whose axis point reaches height h
    for (size_t k = 0; k + 1 < tc.P.size(); ++k) {
      const double h0 = tc.P[k].dot(up), h1 = tc.P[k + 1].dot(up);
      if ((h >= h0 && h <= h1) || k + 2 == tc.P.size()) {
        const double w = h1 > h0 ? std::clamp((h - h0) / (h1 - h0), 0.0, 1.0) : 0.0;
        return tc.s[k] + w * tc.L[k];
      }
    }
    return 0.0;
  };
  const auto axis_at = [&](double s, Vector3d& n, Vector3d& ref) {
    int seg;
    double f;
    locate(tc, s, seg, f);
    n = tc.a[seg];
    ref = in_plane(rest.rotation(torso.chain.points[seg].frame) * torso.chain.ref_local[seg], n);
    return Vector3d(tc.P[seg] + f * tc.L[seg] * tc.a[seg]);
  };
  for (int s = 0; s < 2; ++s) {
    const Vector3d S = at(rig.arms[s].shoulder), E = at(rig.arms[s].elbow);
    const double upper = (S - E).norm();
    const double hS = S.dot(up);
    Hole& h = holes[s];
    h.s_lo = arc_at_height(hS - 0.30 * upper);
    h.s_hi = arc_at_height(hS + 0.12 * upper);
    Vector3d n, ref;
    const Vector3d A = axis_at(arc_at_height(hS), n, ref);
    const Vector3d lat = in_plane(S - A, n);
    h.lateral = lat;
    h.centre_axis = A;
    h.radius = (S - A).norm();
    h.theta = std::atan2(lat.dot(n.cross(ref)), lat.dot(ref));
    if (h.theta < 0) h.theta += 2 * M_PI;
  }

  // Torso rows, evenly along the chain from the crotch to the middle of the head, then the head's
  // dome (cap rows from there).
  const int nt = params.torso_sections;
  std::vector<double> torso_arc;
  const double pelvis_s = tc.s[1];
  const double waist_s = pelvis_s + 0.5 * (tc.s[std::min<size_t>(2, tc.s.size() - 1)] - pelvis_s);
  const double head_s = tc.s[tc.s.size() - 2];
  const double cap_s = head_s + kCapAt * (torso_len - head_s);
  for (int i = 0; i < nt - kCapRows; ++i) {
    const double s = cap_s * i / (nt - kCapRows - 1);
    Row row;
    locate(tc, s, row.segment, row.fraction);
    row.groups = seg_groups[row.segment] | group_bit(kRoot);
    row.piece = s <= waist_s ? Piece::Hip : (s >= head_s ? Piece::Head : Piece::FrontTorso);
    torso.rows.push_back(row);
    torso_arc.push_back(s);
  }
  add_cap(torso, torso_arc, cap_s, torso_len);
  for (int j = 0; j < torso.rays; ++j) torso.ray_angle.push_back(2 * M_PI * j / torso.rays);
  torso.first_sample = next_sample;
  next_sample += nt * torso.rays;
  torso.pole_sample = next_sample++;
  tessellation(torso, nt);
  const int TR = torso.tess_rows, TC = torso.tess_cols;

  // Hole rectangles in the torso's tessellated grid.
  struct Rect { int r0, r1, c0, c1; };
  Rect rect[2];
  for (int s = 0; s < 2; ++s) {
    Rect& r = rect[s];
    r.r0 = -1;
    r.r1 = -1;
    for (int i = 0; i < TR; ++i) {
      const double a = tess_arc(torso_arc, i);
      if (a >= holes[s].s_lo && r.r0 < 0) r.r0 = i;
      if (a <= holes[s].s_hi) r.r1 = i;
    }
    // Sides in whole B-spline spans (multiples of the tessellation), so that the hole's edge has
    // exactly as many vertices as the arm's rings: the arm's first ring is the edge itself.
    const int tess = params.tessellation;
    r.r0 = std::max(r.r0, 2);
    const int spans_h = std::max(1, static_cast<int>(std::lround(static_cast<double>(std::max(r.r1 - r.r0, 1)) / tess)));
    r.r1 = r.r0 + spans_h * tess;
    if (r.r1 > TR - 4) throw ValidationError("skin: the torso is too short for the arms to join it; raise Torso Sections");
    const double dth = 2 * M_PI / TC, half = 30.0 * M_PI / 180.0;
    const int mid = static_cast<int>(std::lround(holes[s].theta / dth));
    const int spans_w = std::max(1, static_cast<int>(std::lround(2 * half / dth / tess)));
    r.c0 = mid - spans_w * tess / 2;
    r.c1 = r.c0 + spans_w * tess;
    if (r.c0 < 1 || r.c1 >= TC || (r.c0 <= TC / 2 && r.c1 >= TC / 2))
      throw ValidationError("skin: an arm joins the torso at its front or back, not its side (shoulders not "
                            "left and right of the spine?)");
  }
  const auto in_hole = [&](int i, int j, bool interior) {
    for (const Rect& r : rect) {
      if (interior ? (i > r.r0 && i < r.r1 && j > r.c0 && j < r.c1) : (i >= r.r0 && i < r.r1 && j >= r.c0 && j < r.c1))
        return true;
    }
    return false;
  };
  torso.vertex.assign(TR * TC, -1);
  for (int i = 0; i < TR; ++i)
    for (int j = 0; j < TC; ++j)
      if (!in_hole(i, j, true)) torso.vertex[i * TC + j] = next_vertex++;
  torso.pole_vertex = next_vertex++;
  std::set<std::pair<int, int>> torso_edges;  // directed edges of the torso's faces
  const auto V = [&](int i, int j) { return torso.vertex[i * TC + ((j % TC) + TC) % TC]; };
  for (int i = 0; i + 1 < TR; ++i) {
    const Row& row = torso.rows[control_row_of(torso, i)];
    for (int j = 0; j < TC; ++j) {
      if (in_hole(i, j, false)) continue;
      Piece p = row.piece;
      if (p == Piece::FrontTorso) {
        const double th = 2 * M_PI * (j + 0.5) / TC;
        p = (th < M_PI / 2 || th >= 3 * M_PI / 2) ? Piece::FrontTorso : Piece::BackTorso;
      }
      const int a = V(i, j), b = V(i, j + 1), c = V(i + 1, j + 1), d = V(i + 1, j);
      add_tri(a, b, c, p);
      add_tri(a, c, d, p);
      for (auto e : {std::pair{a, b}, std::pair{b, c}, std::pair{c, a}, std::pair{a, c}, std::pair{c, d}, std::pair{d, a}})
        torso_edges.insert(e);
    }
  }
  for (int j = 0; j < TC; ++j) add_tri(V(TR - 1, j), V(TR - 1, j + 1), torso.pole_vertex, Piece::Head);

  // Idealized rest positions of torso vertices (on a cylinder through the shoulders), for ordering
  // and aligning the junction loops.
  const auto torso_vertex_rest = [&](int i, int j, double radius) {
    Vector3d n, ref;
    const Vector3d A = axis_at(tess_arc(torso_arc, i), n, ref);
    const double th = 2 * M_PI * j / TC;
    return Vector3d(A + radius * (std::cos(th) * ref + std::sin(th) * n.cross(ref)));
  };

  // ---- limbs ----------------------------------------------------------------------------------
  const int m = params.transitions, ns = params.sections;
  if (ns < 3) throw ValidationError("skin: Sections per Link must be at least 3");
  const int tess = params.tessellation;
  // The crotch seam's rays, from the pelvis turning front to back through down in the midplane.
  const int K = std::max(4, params.rays / 4 + 2);
  Tube limbs[4];
  const char* names[4] = {"right arm", "left arm", "right leg", "left leg"};
  for (int l = 0; l < 4; ++l) {
    Tube& t = limbs[l];
    const bool arm = l < 2;
    const int s = l % 2;
    t.name = names[l];
    // As many rays as the junction loop has spans: an arm's hole edge, a leg's half ring and seam.
    t.rays = arm ? 2 * ((rect[s].r1 - rect[s].r0) + (rect[s].c1 - rect[s].c0)) / tess : params.rays + K - 1;
    if (arm) {
      const auto& A = rig.arms[s];
      t.chain.points = {A.shoulder, A.elbow, A.wrist, A.hand_tip};
      t.root = A.shoulder;
    } else {
      const auto& G = rig.legs[s];
      t.chain.points = {G.hip, G.knee, G.ankle, G.toe_tip};
      t.root = G.hip;
    }
    const ChainRest c = chain_rest(t.chain);
    for (size_t k = 0; k < c.L.size(); ++k)
      if (c.L[k] < 1.0) throw ValidationError("skin: the " + t.name + "'s landmarks " + std::to_string(k + 1) +
                                              " and " + std::to_string(k + 2) + " coincide");
    set_references(t.chain, c, forward);
    // The first contour: below the armpit, or below the crotch.
    double f0;
    const double drop = (c.P[0] - c.P[1]).dot(up);
    if (arm) {
      Vector3d n_, r_;
      const double hole_bottom_h = axis_at(holes[s].s_lo, n_, r_).dot(up);
      f0 = drop > 1e-6 ? (c.P[0].dot(up) - (hole_bottom_h - 0.06 * c.L[0])) / drop : 0.3;
    } else {
      f0 = drop > 1e-6 ? (c.P[0].dot(up) - (crotch_h - 0.08 * c.L[0])) / drop : 0.3;
    }
    f0 = std::clamp(f0, 0.1, 0.7);
    const Piece limb_piece = arm ? (s == 0 ? Piece::RightArm : Piece::LeftArm) : (s == 0 ? Piece::RightLeg : Piece::LeftLeg);
    const Piece end_piece = arm ? (s == 0 ? Piece::RightHand : Piece::LeftHand) : (s == 0 ? Piece::RightFoot : Piece::LeftFoot);
    GroupMask g_seg[3];
    GroupMask g_transition;
    if (arm) {
      g_seg[0] = rig.arms[s].upper;
      g_seg[1] = rig.arms[s].lower;
      g_seg[2] = rig.arms[s].lower;
      g_transition = rig.arms[s].shoulder_groups | rig.arms[s].upper;
    } else {
      g_seg[0] = rig.legs[s].upper;
      g_seg[1] = rig.legs[s].lower;
      g_seg[2] = rig.legs[s].foot;
      g_transition = (rig.crotch_groups & ~rig.legs[1 - s].upper) | rig.legs[s].upper;
    }
    Row loop_row;
    loop_row.kind = Row::Kind::Loop;
    loop_row.piece = limb_piece;
    t.rows.push_back(loop_row);
    for (int i = 1; i <= m; ++i) {
      Row r;
      r.kind = Row::Kind::Transition;
      r.blend = static_cast<double>(i) / (m + 1);
      r.groups = g_transition | group_bit(kRoot);
      r.piece = limb_piece;
      t.rows.push_back(r);
    }
    std::vector<double> arc;  // (only for the dome's bookkeeping)
    for (int k = 0; k < 3; ++k)
      for (int i = 0; i < ns; ++i) {
        Row r;
        r.segment = k;
        if (k == 0) r.fraction = f0 + (1.0 - f0) * i / ns;
        else if (k == 1) r.fraction = static_cast<double>(i) / ns;
        else r.fraction = kCapAt * i / (ns - 1);  // the hand and foot: to the dome's centre
        r.groups = g_seg[k] | group_bit(kRoot);
        if (i == 0 && k > 0) r.groups |= g_seg[k - 1];  // a contour at a joint samples both links
        r.piece = k == 2 ? end_piece : limb_piece;
        t.rows.push_back(r);
        arc.push_back(c.s[k] + r.fraction * c.L[k]);
      }
    add_cap(t, arc, arc.back(), c.s.back());
    // Walls: the thighs meet at the body's midplane and never cross it; an arm and the torso's
    // side below the armpit meet at a plane between them.
    if (arm) {
      const Vector3d A = c.P[0] + f0 * c.L[0] * c.a[0];  // the arm's axis below the armpit
      Vector3d n_, r_;
      const double sa = arc_at_height(A.dot(up));
      const Vector3d T = axis_at(sa, n_, r_);
      int seg;
      double f;
      locate(tc, sa, seg, f);
      const int frame = torso.chain.points[seg].frame;
      const Vector3d lat = in_plane(A - T, n_);
      const Vector3d P = T + 0.85 * (A - T).dot(lat) * lat;
      Wall arm_side, torso_side;
      arm_side.point = torso_side.point = local_point(rest, frame, P);
      arm_side.normal_local = rest.rotation(frame).transpose() * lat;
      torso_side.normal_local = -arm_side.normal_local;
      out.walls.push_back(arm_side);
      const unsigned arm_bit = 1u << (out.walls.size() - 1);
      out.walls.push_back(torso_side);
      const unsigned torso_bit = 1u << (out.walls.size() - 1);
      for (Row& r : t.rows)
        if (r.kind != Row::Kind::Loop) r.walls |= arm_bit;
      for (size_t r = 0; r < torso.rows.size(); ++r)
        if (torso_arc[r] > waist_s && torso_arc[r] <= holes[s].s_hi) torso.rows[r].walls |= torso_bit;
    } else {
      Wall w;
      w.point = local_point(rest, rig.spine.front().frame, pelvis);
      w.normal_local = rest.rotation(rig.spine.front().frame).transpose() * (s == 0 ? right : Vector3d(-right));
      out.walls.push_back(w);
      const unsigned bit = 1u << (out.walls.size() - 1);
      for (Row& r : t.rows)
        if (r.kind != Row::Kind::Loop) r.walls |= bit;
    }
    t.first_sample = next_sample;
    next_sample += static_cast<int>(t.rows.size()) * t.rays;
    t.pole_sample = next_sample++;
    tessellation(t, static_cast<int>(t.rows.size()));
  }

  out.seam_origin = local_point(rest, rig.spine.front().frame, crotch + 0.3 * (pelvis - crotch));
  out.seam_frame = rig.spine.front().frame;
  for (int k = 1; k <= K; ++k) {
    const double phi = M_PI * k / (K + 1);
    const Vector3d d = std::cos(phi) * forward - std::sin(phi) * up;
    out.seam_dir_local.push_back(rest.rotation(out.seam_frame).transpose() * d);
  }
  out.seam_up_local = rest.rotation(out.seam_frame).transpose() * up;
  out.seam_groups = (rig.crotch_groups & ~(rig.legs[0].upper | rig.legs[1].upper)) | group_bit(kRoot);  // not the thighs: no web between them
  out.seam_first_sample = next_sample;
  next_sample += K;
  out.seam_front_vertex = V(0, 0);
  out.seam_back_vertex = V(0, TC / 2);
  const int seam_interior = (K - 1) * tess - 1;
  for (int q = 1; q <= seam_interior; ++q) {
    out.seam_vertex.push_back(next_vertex++);
    int idx[4];
    double w[4];
    clamped_basis(K + 2, static_cast<double>(q) / tess, idx, w);
    for (int k = 0; k < 4; ++k) {
      out.seam_control.push_back(idx[k]);
      out.seam_weight.push_back(w[k]);
    }
  }

  // Junction loops: the arm holes' edges, and each leg's half of the torso's bottom ring closed by
  // the crotch seam. Each runs opposite to the torso's faces along it (so the limb continues the
  // surface's orientation) and starts where the limb's ray 0 points; it is the limb's first ring.
  for (int l = 0; l < 4; ++l) {
    Tube& t = limbs[l];
    const bool arm = l < 2;
    const int s = l % 2;
    const ChainRest c = chain_rest(t.chain);
    const Row& first = t.rows[1 + m];
    Vector3d o, n, ref;
    contour_at_rest(t, c, first, o, n, ref);
    std::vector<int> loop;
    std::vector<Vector3d> pos;
    if (arm) {
      const Rect& r = rect[s];
      for (int j = r.c0; j < r.c1; ++j) loop.push_back(V(r.r0, j));
      for (int i = r.r0; i < r.r1; ++i) loop.push_back(V(i, r.c1));
      for (int j = r.c1; j > r.c0; --j) loop.push_back(V(r.r1, j));
      for (int i = r.r1; i > r.r0; --i) loop.push_back(V(i, r.c0));
      for (int j = r.c0; j < r.c1; ++j) pos.push_back(torso_vertex_rest(r.r0, j, holes[s].radius));
      for (int i = r.r0; i < r.r1; ++i) pos.push_back(torso_vertex_rest(i, r.c1, holes[s].radius));
      for (int j = r.c1; j > r.c0; --j) pos.push_back(torso_vertex_rest(r.r1, j, holes[s].radius));
      for (int i = r.r1; i > r.r0; --i) pos.push_back(torso_vertex_rest(i, r.c0, holes[s].radius));
    } else {
      const double radius = 0.5 * (at(rig.legs[0].hip) - at(rig.legs[1].hip)).norm() * 1.6;
      // The left leg takes the bottom ring's left half (rays 0..TC/2 turn from the front through the left).
      if (s == 1)
        for (int j = 0; j <= TC / 2; ++j) {
          loop.push_back(V(0, j));
          pos.push_back(torso_vertex_rest(0, j, radius));
        }
      else
        for (int j = TC / 2; j <= TC; ++j) {
          loop.push_back(V(0, j));
          pos.push_back(torso_vertex_rest(0, j, radius));
        }
      // The ring runs front -> back (left) or back -> front (right); the seam closes it.
      std::vector<int> seam = out.seam_vertex;
      std::vector<Vector3d> seam_pos;
      const Vector3d F = torso_vertex_rest(0, 0, radius), B = torso_vertex_rest(0, TC / 2, radius);
      for (size_t q = 0; q < seam.size(); ++q) {
        const double w = (q + 1.0) / (seam.size() + 1.0);
        seam_pos.push_back(F + w * (B - F) - 0.1 * radius * std::sin(M_PI * w) * up);
      }
      if (s == 1) {
        std::reverse(seam.begin(), seam.end());
        std::reverse(seam_pos.begin(), seam_pos.end());
      }
      loop.insert(loop.end(), seam.begin(), seam.end());
      pos.insert(pos.end(), seam_pos.begin(), seam_pos.end());
    }
    if (static_cast<int>(loop.size()) != t.rays * tess)
      throw ValidationError("skin: internal: the " + t.name + "'s junction has " + std::to_string(loop.size()) +
                            " vertices for " + std::to_string(t.rays * tess));
    bool along = false;
    for (size_t k = 0; k + 1 < loop.size(); ++k)
      if (torso_edges.count({loop[k], loop[k + 1]})) along = true;
    if (along) {
      std::reverse(loop.begin(), loop.end());
      std::reverse(pos.begin(), pos.end());
    }
    // Start where the limb's ray 0 points: the loop seen along its own normal (an arm's hole faces
    // sideways, a leg's opening down), the ray turned from the first contour's normal to it; on a
    // vertex where a span starts, so that the loop's knots are the limb's control columns.
    const Vector3d facing = arm ? holes[s].lateral : Vector3d(-up);
    Vector3d centre = Vector3d::Zero();
    for (const Vector3d& q : pos) centre += q / static_cast<double>(pos.size());
    const Vector3d dir = Eigen::Quaterniond::FromTwoVectors(n, facing) * ref;
    int best = 0;
    double score = -1e300;
    for (size_t k = 0; k < loop.size(); k += tess) {
      const Vector3d u = in_plane(pos[k] - centre, facing);
      if (u.dot(dir) > score) {
        score = u.dot(dir);
        best = static_cast<int>(k);
      }
    }
    std::rotate(loop.begin(), loop.begin() + best, loop.end());
    std::rotate(pos.begin(), pos.begin() + best, pos.end());
    t.loop = loop;
    for (int j = 0; j < t.rays; ++j) t.ray_angle.push_back(2 * M_PI * j / t.rays);
    // The limb's vertices: its first ring is the loop; the rest are its own.
    t.vertex.assign(t.tess_rows * t.tess_cols, -1);
    for (int j = 0; j < t.tess_cols; ++j) t.vertex[j] = t.loop[j];
    for (int i = 1; i < t.tess_rows; ++i)
      for (int j = 0; j < t.tess_cols; ++j) t.vertex[i * t.tess_cols + j] = next_vertex++;
    t.pole_vertex = next_vertex++;
    for (int i = 0; i + 1 < t.tess_rows; ++i) {
      const Piece p = t.rows[control_row_of(t, i)].piece;
      for (int j = 0; j < t.tess_cols; ++j) {
        const int jn = (j + 1) % t.tess_cols;
        const int a = t.vertex[i * t.tess_cols + j], b = t.vertex[i * t.tess_cols + jn];
        const int cc = t.vertex[(i + 1) * t.tess_cols + jn], d = t.vertex[(i + 1) * t.tess_cols + j];
        add_tri(a, b, cc, p);
        add_tri(a, cc, d, p);
      }
    }
    const Piece endp = t.rows.back().piece;
    for (int j = 0; j < t.tess_cols; ++j)
      add_tri(t.vertex[(t.tess_rows - 1) * t.tess_cols + j], t.vertex[(t.tess_rows - 1) * t.tess_cols + (j + 1) % t.tess_cols],
              t.pole_vertex, endp);
  }

  out.tubes.push_back(torso);
  for (Tube& t : limbs) out.tubes.push_back(t);
  out.sample_count = next_sample;
  out.vertex_count = next_vertex;
  smoothing_band();
  return out;
}

}  // namespace

SkinLayout build_layout(const SkinRig& rig, const FrameSet& rest, const SkinParams& params) {
  Builder b(rig, rest, params);
  return b.build();
}

}  // namespace musclerig::skin
