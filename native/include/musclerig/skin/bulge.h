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
//
// Ride (mode 1, the default): at binding each anchor also keeps its rest gap g, the signed
// distance from the vertex to its nearest point on the muscle's surface (nearest point, not a ray:
// it is defined for every vertex within reach, and it is where the skin sits on the muscle).
// Each frame the vertex is placed where its own skinning (the mesh's weights and the bones' pose)
// puts it, p; its nearest point q on the muscle's surface as it is now (found by walking the
// grid's faces across their edges from the bind-time face: a function of the frame only) give the
// gap now; the
// vertex moves along its own normal (as skinned) until it stands at its rest gap over the surface
// (two Newton steps on the distance, whose slope along the normal is u.n, u the outward direction
// at q, kept >= 0.5), by strength x weight x that distance: so the thickness is corrected along
// the normal and tangential motion stays the armature's. Several muscles blend as in the push. The displacement is mapped
// back through the inverse of the vertex's skinning (the rest space of the shape key), then
// relaxed: `relax_iterations` Jacobi passes of Laplacian smoothing over the mesh's edges, only on
// the vertices some muscle can move (a vertex beyond the reach keeps exactly 0).
#pragma once

#include <array>
#include <map>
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
    "The displacement as a multiple of the muscle's bulge (1: by the bulge)")                                  \
  B(mode, Int, "Mode", "mode", 0, 1, 1, 1, "",                                                             \
    "0 Push: along the rest normal by the radial bulge of the muscle's nodes; 1 Ride: the skin kept at its "   \
    "rest thickness over the muscle's surface as it is now (it slides over the muscles as the armature "      \
    "moves it, and follows them in and out)")                                                                 \
  B(relax, Real, "Relax", "relax", 0, 1, 1, 0.5, "",                                                       \
    "Ride: how far each relax pass moves a vertex's displacement to its neighbours' mean (0: no relax)")     \
  B(relax_iterations, Int, "Relax Iterations", "relax_iterations", 0, 100, 20, 4, "",                      \
    "Ride: relax passes over the mesh's edges in the band the muscles move")                                 \
  B(fat, Real, "Fat", "fat", 0, 2, 1, 0, "",                                                               \
    "Ride: how much of the fat layer's lag behind the moving skin shows (0: no fat layer, every frame "       \
    "solved alone; above 0 the jiggle is simulated from the start frame, as a dynamic muscle is)")            \
  B(fat_frequency, Real, "Fat Frequency", "fat_frequency", 0.1, 30, 8, 3, "Hz",                            \
    "Fat: the stiffness of the spring that pulls the fat back to the skin, as its natural frequency")       \
  B(fat_damping, Real, "Fat Damping", "fat_damping", 0, 4, 1, 0.4, "",                                     \
    "Fat: the spring's damping ratio (1: critical, no overshoot; 0.4 settles within about a second at 3 Hz)") \
  B(fat_limit, Real, "Fat Limit", "fat_limit", 0.1, 1000, 50, 15, "mm",                                    \
    "Fat: the most the fat lags behind the skin (a cut in the animation cannot throw it further)")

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
  int face = -1;   // the grid face of the nearest point at binding
  double gap = 0;  // Ride: the signed distance to the surface at binding, mm (negative inside)
};

// The mesh's own linear skinning (Ride): per vertex its bones and normalized weights (CSR), and
// every bone's skinning matrix at binding (3x4 row-major, binding space mm: pose x rest^-1).
// Empty: the vertices do not move with a rig (the binding's space is the rest space).
struct BulgeSkinning {
  std::vector<int> start;      // [nv+1] (empty: no skinning)
  std::vector<int> bone;       // per entry
  std::vector<double> weight;  // per entry
  int bones = 0;
  std::vector<double> bind;    // [bones*12]
};

struct FaceFrame;  // bulge.cpp: a face of a muscle's surface this frame, ready for projections

// The fat layer's time (Ride with fat > 0): the integer frame, the chain's start frame and the
// frame's length in seconds.
struct FatTime {
  int frame = 1;
  int start = 1;
  double dt = 1.0 / 24.0;
  // World mm from binding-space mm (3x4 row-major): the fat feels the world's motion (a character
  // that walks and stops jiggles), not only the skinning's.
  double world[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
};

// How the fat layer made a frame, as FrameCache decides a dynamic muscle's (muscle/frame_cache.h):
// baked, kept (a frame shown again with the same inputs), seeded (the start frame, the fat at rest
// on the skin), stepped from the frame before, or none (a jump ahead of the chain, or no fat: no
// jiggle is invented, nothing is kept).
enum class FatDecision { Off, Baked, Cached, Seed, Step, Rest };
const char* fat_decision_name(FatDecision d);  // "off", "baked", "cached", "seed", "step", "rest"

// A kept fat frame: the state after it (per fat vertex: lag e, velocity v, target T, float32, a
// plain value) and what it was made with (its key: the settings, the frame's length and a digest of
// the targets).
struct FatFrame {
  std::vector<float> state;
  std::vector<double> key;
};

class BulgeBinding {
 public:
  // vertices and normals [nv*3] in the binding's space (mm; normals unit); throws ValidationError
  // (naming `who`) for bad sizes or settings.
  BulgeBinding(const std::string& who, const double* vertices, const double* normals, int nv,
               std::vector<BulgeMuscle> muscles, const BulgeParams& params, ThreadPool& pool,
               BulgeSkinning skinning = {}, const std::vector<int>& edges = {});

  ~BulgeBinding();
  BulgeBinding(BulgeBinding&&) = delete;
  int vertex_count() const { return nv_; }
  int muscle_count() const { return static_cast<int>(muscles_.size()); }
  int anchored_count() const;                              // vertices with at least one anchor
  const std::vector<BulgeAnchor>& anchors() const { return anchors_; }

  // local[m]: muscle m's nodes now in its rest frame ([n*3] mm). out[nv]: mm along the normal.
  void evaluate(const std::vector<const double*>& local, double* out) const;
  // Ride. nodes[m]: muscle m's nodes now in the binding's space ([n*3] mm); bones: every bone's
  // skinning matrix now ([bones*12], nullptr: as at binding). out[nv*3]: each vertex's
  // displacement in the rest space (the binding space's axes, mm), relaxed.
  void evaluate_ride(const std::vector<const double*>& nodes, const double* bones, double* out) const;
  // Ride with the fat layer: as above, then (fat > 0 and `time` given) each fat vertex's lag
  // behind its target (where Ride puts it, posed) added, the frame decided by the time rules.
  void evaluate_ride(const std::vector<const double*>& nodes, const double* bones, double* out,
                     const FatTime* time);
  int mode() const { return static_cast<int>(params_.mode); }
  int bone_count() const { return skin_.bones; }

  // Painted maps ([nv] each, in [0, 1]; nullptr: 1 everywhere). strength scales a vertex's whole
  // displacement (0: it does not move), thickness the fat's lag there. Drops the kept fat frames.
  void set_maps(const double* strength, const double* thickness);
  bool fat_on() const { return params_.fat > 0 && params_.mode == 1 && !fat_.empty(); }
  int fat_vertex_count() const { return static_cast<int>(fat_.size()); }
  int fat_state_size() const { return 9 * static_cast<int>(fat_.size()); }
  FatDecision fat_decision() const { return fat_decision_; }
  bool fat_stale() const { return fat_stale_; }  // the last frame was baked with other inputs
  const FatFrame* fat_frame(int frame) const;      // kept or baked, else nullptr
  const std::map<int, FatFrame>& fat_frames() const { return fat_live_; }
  // A bake: frames shown from it first (stale ones too, reported), the live chain continues after.
  void set_fat_bake(std::map<int, FatFrame> frames);
  void seed_fat(int frame, const FatFrame& f);  // a chain continued from a kept state (bake chunks)
  void clear_fat() { fat_live_.clear(); }

 private:
  void ride_core(const std::vector<const double*>& nodes, const double* bones, double* out) const;
  void apply_strength(double* out, int per_vertex) const;
  void fat_step(const FatTime& time, double* out);
  std::string who_;
  int nv_ = 0;
  BulgeParams params_;
  std::vector<BulgeMuscle> muscles_;
  std::vector<std::vector<double>> rest_radius_;  // per muscle [n]
  std::vector<int> start_;
  std::vector<BulgeAnchor> anchors_;
  mutable std::vector<std::vector<double>> bulge_;  // per muscle [n], scratch of evaluate
  // Ride
  BulgeSkinning skin_;
  std::vector<double> rest_, rest_normal_;        // [nv*3] each vertex (and normal) with its skinning at binding undone
  std::vector<std::vector<std::vector<int>>> node_nbrs_, node_faces_;  // per muscle, per node
  std::vector<std::vector<std::array<int, 3>>> face_nbrs_;  // per muscle, per face: across each edge
  std::vector<int> band_, adj_start_, adj_;       // vertices some muscle moves; their neighbours (CSR)
  mutable std::vector<double> relax_a_, relax_b_;
  mutable std::vector<std::vector<FaceFrame>> frame_faces_;  // per muscle: its faces this frame
  mutable std::vector<double> skin_now_;          // [nb*12] each band vertex's skinning now (3x4)
  ThreadPool* pool_ = nullptr;
  // Maps and the fat layer
  std::vector<double> strength_, thickness_;      // [nv] (empty: 1)
  std::vector<int> fat_;                          // band positions of the fat vertices
  std::map<int, FatFrame> fat_live_, fat_baked_;
  FatDecision fat_decision_ = FatDecision::Off;
  bool fat_stale_ = false;
  std::vector<double> fat_target_;                // [nf*3] scratch
  FatFrame fat_next_;                             // scratch: the frame being made
  double phi_[4] = {1, 0, 0, 1}, phi_for_[3] = {-1, -1, -1};  // the lag's propagator over dt
};

// Each node's distance from its slice's centre ([n]; the two extremities 0).
void slice_radii(int slices, int points, const double* x, double* out);

}  // namespace musclerig::skin
