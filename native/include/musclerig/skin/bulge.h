// Bind to Muscles (beyond the thesis): an artist's character mesh, already deformed by its
// armature, pushed out where the muscles bulge. What the add-on writes is a rest-space
// displacement (a shape key under the Armature modifier), so the muscles add to the rig's own
// deformation instead of replacing it.
//
// Binding (once, with the mesh and the muscles in one space, mm): per vertex and per muscle whose
// surface lies within `reach`, its anchor: the nearest point of the muscle's grid surface (a
// triangle of grid nodes and barycentric weights) and a weight = depth x facing, where depth is 1
// up to half the reach above the surface and falls smoothly ((1 - s^2)^2) to 0 at the reach, and
// facing = max(0, the vertex normal . the surface's outward radial direction there).
//
// Frame: each grid node's bulge is its distance from its slice's centre now minus at rest (both
// in the muscle's rest frame, so the rig's motion is not a bulge); a vertex's displacement along
// its rest normal is strength x the sum over its anchors of weight x the bulge interpolated at the
// anchor, divided by the weights' sum where that exceeds 1. A vertex with no anchor moves by
// exactly nothing.
#pragma once

#include <string>
#include <vector>

#include "musclerig/core/thread_pool.h"
#include "musclerig/skin/params.h"

namespace musclerig::skin {

// B(field, kind, label, .M key, min, max, soft max, default, unit, doc): the binding's settings.
#define MUSCLERIG_BULGE_PARAMS(B)                                                                           \
  B(reach, Real, "Reach", "reach", 1, 1e4, 200, 40, "mm",                                                  \
    "How far above a muscle's surface a vertex follows its bulge: fully within half of it, not beyond it")  \
  B(strength, Real, "Strength", "strength", 0, 10, 2, 1, "",                                               \
    "The displacement as a multiple of the muscle's bulge (1: by the bulge)")

struct BulgeParams {
#define MUSCLERIG_BULGE_FIELD(field, kind, label, key, lo, hi, soft, def, unit, doc) double field = def;
  MUSCLERIG_BULGE_PARAMS(MUSCLERIG_BULGE_FIELD)
#undef MUSCLERIG_BULGE_FIELD
  void validate(const std::string& who) const;  // ValidationError naming `who` and the key
};

const std::vector<SkinParamInfo>& bulge_param_table();
double get_bulge_param(const BulgeParams& p, int i);
void set_bulge_param(BulgeParams& p, int i, double value);

// A muscle's surface as the binding sees it: its grid dimensions, triangles, rest nodes (rest
// frame, mm) and its nodes now in the binding's space (mm).
struct BulgeMuscle {
  std::string name;
  int slices = 0, points = 0;        // nodes: 2 + slices * points (see MuscleGrid)
  std::vector<int> faces;            // [m*3]
  std::vector<double> rest_local;    // [n*3] rest frame
  std::vector<double> bound;         // [n*3] the binding's space, at binding
};

struct BulgeAnchor {
  int muscle = 0;
  int node[3] = {0, 0, 0};
  double bary[3] = {1, 0, 0};
  double weight = 0;
};

class BulgeBinding {
 public:
  // vertices and normals [nv*3] in the binding's space (mm; normals unit); throws ValidationError
  // (naming `who`) for bad sizes or settings.
  BulgeBinding(const std::string& who, const double* vertices, const double* normals, int nv,
               std::vector<BulgeMuscle> muscles, const BulgeParams& params, ThreadPool& pool);

  int vertex_count() const { return nv_; }
  int muscle_count() const { return static_cast<int>(muscles_.size()); }
  int anchored_count() const;                              // vertices with at least one anchor
  const std::vector<BulgeAnchor>& anchors() const { return anchors_; }

  // local[m]: muscle m's nodes now in its rest frame ([n*3] mm). out[nv]: mm along the normal.
  void evaluate(const std::vector<const double*>& local, double* out) const;

 private:
  std::string who_;
  int nv_ = 0;
  BulgeParams params_;
  std::vector<BulgeMuscle> muscles_;
  std::vector<std::vector<double>> rest_radius_;  // per muscle [n]
  std::vector<int> start_;
  std::vector<BulgeAnchor> anchors_;
  mutable std::vector<std::vector<double>> bulge_;  // per muscle [n], scratch of evaluate
  ThreadPool* pool_ = nullptr;
};

// Each node's distance from its slice's centre ([n]; the two extremities 0).
void slice_radii(int slices, int points, const double* x, double* out);

}  // namespace musclerig::skin
