// Stateless SIMD kernels of the grid RK4 integrator (grid_rk4.h): float32 positions in, forces and
// integrated state out. One implementation, compiled once per instruction set (generic C++, and on
// x86-64 AVX2+FMA and AVX-512), and picked at run time for the CPU.
//
// Layout (all arrays float32, entry-indexed): a muscle of `points` nodes per ring and `slices` rings
// is stored as points + 2 rows of R = slices + 2 entries. Row r = 1..points holds ring node r-1 of
// every slice: column 0 is a copy of the first extremity, columns 1..slices the ring node of each
// slice, column slices+1 a copy of the last extremity. Rows 0 and points+1 are ghosts, copies of
// rows `points` and 1, so the ring's wrap-around is a plain offset of +-R. Vertical springs (along
// the line) are offsets of +-1 and include the extremity copies; horizontal ones (around the ring)
// are offsets of +-R. A 3-vector array is three blocks (x, y, z) `stride` floats apart.
//
// Kernels work on the entry range [lo, hi) in chunks of the kernel's width and may read and write
// up to 2 * width entries past hi, so every array carries that much zeroed slack after its last row.
#pragma once

namespace musclerig::muscle {

enum GridFamily { kElasticH = 0, kElasticV = 1, kAngularH = 2, kAngularV = 3, kGridFamilies = 4 };

// The springs: family f at entry e is the spring leaving e (elastic: e -> e + R for H, e -> e + 1
// for V) or the angular spring centred on e (to the midpoint of e -+ R or e -+ 1). Stiffness 0
// (pads, end columns) means no spring. Force on e: k (L0 / |d| - 1) d, d = x_e - (other end).
struct GridView {
  int row = 0;       // R: entries per row
  int stride = 0;    // floats between the x, y and z blocks of a 3-vector array
  bool on[kGridFamilies] = {false, false, false, false};  // families present (k > 0)
  const float* rest[kGridFamilies] = {};   // [entry] rest length, mm
  const float* stiff[kGridFamilies] = {};  // [entry] stiffness, 0 = no spring
  const float* free = nullptr;             // [entry] 1 = simulated, 0 = prescribed (extremities)
  float* force[kGridFamilies] = {};        // [3][stride] scratch: the force each family's spring puts on its entry
  float* ext = nullptr;                    // [3][stride] fibre and goal forces, or nullptr
};

// Optional forces beyond the springs, summed into GridView::ext.
struct ExternalView {
  float fiber_k = 0;              // fibre stiffness (integrators.h), 0 = none
  const float* frac = nullptr;    // [entry] rest fraction of the belly length
  const float* goal_k = nullptr;  // [entry] goal stiffness, or nullptr
  const float* goal = nullptr;    // [3][stride] goal positions at the step's start, mm
  const float* goal_d = nullptr;  // [3][stride] their change over the step: goal + goal_t * goal_d
  float goal_t = 0;
  // Inertia of a moving frame: f += mass (acc + alpha x (x - centre)) on every entry; off if !inertial.
  bool inertial = false;
  float mass = 0, acc[3] = {0, 0, 0}, alpha[3] = {0, 0, 0}, centre[3] = {0, 0, 0};
};

// One RK4 stage: a = free (F - gamma v_in) / m from the forces already in GridView, then
// stage 0..2: acc_x (=|+=) w v_in, acc_v (=|+=) w a, x_out = x0 + c v_in, v_out = v0 + c a
//             (w = 1 at stage 0, 2 at stages 1 and 2; c = h/2, h/2, h);
// stage 3:    x_out = x0 + c (acc_x + v_in), v_out = v0 + c (acc_v + a) (c = h/6).
// v_in may alias v_out, and x_out may alias x0 (each entry reads before it writes).
struct StageView {
  const float* x0 = nullptr;  // [3][stride] step start
  const float* v0 = nullptr;
  const float* v_in = nullptr;  // this stage's velocities
  float* x_out = nullptr;
  float* v_out = nullptr;
  float* acc_x = nullptr;  // RK4 sums
  float* acc_v = nullptr;
  float c = 0, inv_mass = 1, gamma = 0;
};

struct GridKernels {
  const char* isa;  // "generic", "avx2", "avx512"
  int width;        // entries per chunk
  // GridView::force[f] for every family that is on, from positions x [3][stride].
  void (*forces)(const GridView& g, const float* x, int lo, int hi);
  // GridView::ext = fibre + goal forces; the belly axis runs from entry e0 to entry e1 of x.
  void (*external)(const GridView& g, const ExternalView& e, const float* x, int e0, int e1, int lo, int hi);
  void (*stage)(const GridView& g, const StageView& s, int stage, int lo, int hi);
  // a = free (F - gamma v) / m, without integrating (for tests and force display).
  void (*acceleration)(const GridView& g, const float* v, float inv_mass, float gamma, float* a, int lo, int hi);
  // True if every x and v in [lo, hi) is finite and every x within sqrt(r2) of c. Reads no slack.
  bool (*healthy)(const float* x, const float* v, int stride, int lo, int hi, const float* c, float r2);
};

const GridKernels& generic_grid_kernels();
const GridKernels* avx2_grid_kernels();    // nullptr where not built or not supported by this CPU
const GridKernels* avx512_grid_kernels();  // likewise
const GridKernels& best_grid_kernels();    // the widest this CPU runs

}  // namespace musclerig::muscle
