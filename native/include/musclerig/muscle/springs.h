// Springs of the surface mass-spring model (thesis section 4.5), as flat arrays, and stateless
// force kernels: positions in, forces added out. Positions and forces are [n*3] (mm, force units).
//
// Elastic spring i-j with stiffness k and rest length L0:  f_i = -k (|x_i - x_j| - L0) u_ji, f_j = -f_i.
// Angular spring c-(a,b): a spring from x_c to the midpoint m = (x_a + x_b)/2 with rest length L0,
//   f_c = -k (|x_c - m| - L0) u_mc, and -f_c split equally onto a and b.
#pragma once

#include <vector>

namespace musclerig::muscle {

struct SpringSet {
  std::vector<int> i, j;        // [count] node indices
  std::vector<double> k;        // [count] stiffness
  std::vector<double> rest;     // [count] rest length (mm)
  int size() const { return static_cast<int>(i.size()); }
  void add(int a, int b, double stiffness) {
    i.push_back(a);
    j.push_back(b);
    k.push_back(stiffness);
    rest.push_back(0.0);
  }
};

struct AngularSpringSet {
  std::vector<int> c, a, b;     // [count] centre node and its two opposite neighbours
  std::vector<double> k;
  std::vector<double> rest;     // |x_c - (x_a + x_b)/2| at rest
  int size() const { return static_cast<int>(c.size()); }
  void add(int centre, int left, int right, double stiffness) {
    c.push_back(centre);
    a.push_back(left);
    b.push_back(right);
    k.push_back(stiffness);
    rest.push_back(0.0);
  }
};

// Rest lengths from a shape x [n*3].
void set_rest_lengths(SpringSet& s, const double* x);
void set_rest_lengths(AngularSpringSet& s, const double* x);

// f += spring forces at x. Springs whose length is (numerically) zero contribute nothing.
void add_forces(const SpringSet& s, const double* x, double* f);
void add_forces(const AngularSpringSet& s, const double* x, double* f);

}  // namespace musclerig::muscle
