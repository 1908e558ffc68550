// OpenSim models, evaluated natively: the functions of coordinates, the joints' mobilizers, body
// frames, couplers, muscle paths (path, conditional and moving points) and the four wrap kinds, by
// OpenSim 4's rules (the reader is Python: python/musclerig/osim.py builds this model; the rules are
// documented there and in docs/opensim.md). Units: metres and radians, as the model file.
//
// Model apart from state: an OsimModel is built once and read-only; an evaluation takes the
// coordinate values and writes into caller buffers (frames, lengths), allocating nothing but the
// polylines it is asked for.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "musclerig/osim/wrap_ellipsoid.h"

namespace musclerig::osim {

enum class FunctionKind { Constant, Linear, Spline, PiecewiseLinear, PiecewiseConstant, Multiplier, Sine, Polynomial, Step };

// One function of one coordinate. Spline: y + dx (b + dx (c + dx d)) per knot interval, extended
// linearly beyond the ends with the end slopes (OpenSim's SimmSpline, coefficients as the reader
// computed them). Multiplier: scale x functions[inner](v). Sine: a sin(b v + c) + d. Polynomial:
// x holds the coefficients from the highest power down. Step: c before a, d after b, between them
// OpenSim's smooth step c + (d - c) t^3 (10 - 15 t + 6 t^2), t = (v - a) / (b - a).
struct Function {
  FunctionKind kind = FunctionKind::Constant;
  double a = 0.0, b = 0.0;                  // Constant: a; Linear: a v + b; Multiplier: scale a
  double c = 0.0, d = 0.0;                  // Sine: phase c, offset d; Step: the values c and d
  std::vector<double> x, y, cb, cc, cd;     // [k] knots and (Spline) coefficients
  int inner = -1;                           // Multiplier: the function multiplied
};

// One axis of a joint's mobilizer: a rotation about it (applied after the ones before it, about
// the axis as they left it) or a translation along it (in the parent offset frame F).
struct Axis {
  bool rotation = true;
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  // unit
  int coordinate = -1;  // -1: none (the function at 0)
  int function = -1;    // -1: the coordinate itself
};

// The joint that places body b (bodies in parents-first order, 0 = ground).
struct Joint {
  int parent = 0;
  Eigen::Matrix4d X_PF = Eigen::Matrix4d::Identity();      // parent offset frame in the parent body
  Eigen::Matrix4d X_MB = Eigen::Matrix4d::Identity();      // the body in the child offset frame (inverse of X_BM)
  std::vector<Axis> axes;
};

struct Coupler {
  int dependent = 0, independent = 0, function = 0;  // applied in this order (dependencies first)
};

struct PathPoint {
  int body = 0;
  Eigen::Vector3d local = Eigen::Vector3d::Zero();  // metres in the body (fixed points)
  int condition = -1;                               // conditional: its coordinate (-1: always active)
  double lo = 0.0, hi = 0.0;                        // active for lo - 1e-5 <= q <= hi + 1e-5
  bool moving = false;                              // moving: each coordinate a function
  int moving_coordinate[3] = {-1, -1, -1};
  int moving_function[3] = {-1, -1, -1};
};

enum class WrapKind { Sphere, Cylinder, Torus, Ellipsoid };

struct WrapObject {
  WrapKind kind = WrapKind::Sphere;
  int body = 0;
  Eigen::Matrix4d X = Eigen::Matrix4d::Identity();  // the wrap frame in its body
  int axis = 0, sign = 0;                           // quadrant (sign 0: all)
  bool active = true;
  double radius = 0.0, length = 1.0, inner = 0.0, outer = 0.0;
  Eigen::Vector3d dims = Eigen::Vector3d::Zero();
};

struct PathWrap {
  int object = 0;
  int start = -1, end = -1;  // 1-based path point indices (-1: the path's ends)
  WrapMethod method = WrapMethod::Hybrid;
};

struct Muscle {
  std::string name;
  std::vector<PathPoint> points;
  std::vector<PathWrap> wraps;
};

struct OsimModel {
  int body_count = 1;                 // ground included
  std::vector<Joint> joints;          // [body_count]: joints[b] places body b (joints[0] unused)
  std::vector<Function> functions;
  std::vector<Coupler> couplers;
  std::vector<double> defaults;       // [coordinates]
  std::vector<Muscle> muscles;
  std::vector<WrapObject> wraps;
  // Throws ValidationError naming what is out of range (indices, parents after children).
  void validate() const;
};

double evaluate(const OsimModel& m, int function, double v);

// The couplers' dependent coordinates from their independents, in place ([coordinates]).
void resolve(const OsimModel& m, double* q);

// Every body's frame in ground ([body_count] 4x4), at resolved coordinates q.
void body_frames(const OsimModel& m, const double* q, std::vector<Eigen::Matrix4d>& X);

// A muscle's path length (metres) at these frames and coordinates; `polyline` (if not null) gets
// the path in ground: its active points and over each engaged wrap its tangent points with `arc`
// points between them along the surface path, pushed off the chord so that the polyline is exactly
// as long as the surface path.
double path_length(const OsimModel& m, int muscle, const std::vector<Eigen::Matrix4d>& X, const double* q,
                   std::vector<Eigen::Vector3d>* polyline = nullptr, int arc = 0);

// Where each of a muscle's path points is shown, in ground ([points]): an active point at its
// place; an inactive conditional point on the previous active one (the next when none is before
// it), so that a line through all of them is as long as the path without wraps.
void shown_points(const OsimModel& m, int muscle, const std::vector<Eigen::Matrix4d>& X, const double* q,
                  std::vector<Eigen::Vector3d>& out);

// Every muscle's moment arm about a coordinate, r = -dL/dq (metres per unit), by central
// differences of `step` with the couplers followed; q [coordinates] as given (not resolved), out
// [muscles]. This is OpenSim's own -dL/dq; its computeMomentArm differs from it over an ellipsoid
// and on paths with several wraps (see docs/opensim.md).
void moment_arms(const OsimModel& m, const double* q, int coordinate, double step, double* out);

}  // namespace musclerig::osim
