// The compiled rollout backend's inner loop (hdc_pin/rollout/compiled.py).
//
// The same adaptive RK4 as hdc_pin/rollout/rk4.py (PathIntegrator._advance and
// end_state), and the same rate function as hdc_pin/primitives.py
// (make_rate_function), in C++ on Pinocchio's header-only templates: the
// Python floor costs about three bare computeCentroidalMap calls per rate
// evaluation, this about one.
//
// Rate of a signed primitive at actuated joint values x (m_b + 1 of them):
//   H^a   = rows `rows` x columns `v_idx` of the centroidal map A_g(q(x))
//   n_i   = (-1)^i det(H^a without column i)           (signed maximal minors)
//   unit:  qdot^a = s n / |n|        paper: qdot^a = n (n . (s xi)) / |n|^2
// singular when |n|^2 <= singular_below2.
//
// A plain C interface (loaded with ctypes); the module init only lets Python
// import the file to find it. Model building copies a pinocchio::Model joint by
// joint (types, parents, placements, inertias), checked against the Python
// model's centroidal map by the caller.

#include <Python.h>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/centroidal.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

namespace {

using Vector = Eigen::VectorXd;

struct Slot {  // one actuated or planned joint: its configuration index and whether it is continuous
  int q;
  int v;
  bool continuous;
};

struct Engine {
  pinocchio::Model model;
  pinocchio::Data data;
  std::vector<int> rows;        // controlled rows of A_g (m_b of them)
  std::vector<Slot> planned;    // the n planned joints
  std::vector<std::vector<int>> primitives;  // joint indices (into planned) of each primitive
  Vector q_reference;           // locked joints, base at the origin
  bool unit = true;
  std::vector<double> xi;       // paper mode
  double singular_below2 = 0.0;
};

enum Status { OK = 0, SINGULAR = 1, NODES_FULL = 2, BAD_INPUT = 3 };

// Write actuated values x into q (a continuous joint takes cos, sin).
inline void put(const std::vector<Slot>& slots, const std::vector<int>& joints, const double* x, double* q) {
  for (size_t i = 0; i < joints.size(); ++i) {
    const Slot& s = slots[joints[i]];
    if (s.continuous) {
      q[s.q] = std::cos(x[i]);
      q[s.q + 1] = std::sin(x[i]);
    } else {
      q[s.q] = x[i];
    }
  }
}

// Rate of signed primitive (index p, sign s) at x; false if singular there.
bool rate(Engine& e, int p, double s, const double* x, double* q, double* out) {
  const std::vector<int>& joints = e.primitives[p];
  put(e.planned, joints, x, q);
  Eigen::Map<Vector> qmap(q, e.model.nq);
  const auto& A = pinocchio::computeCentroidalMap(e.model, e.data, qmap);
  const int m = static_cast<int>(e.rows.size());
  double H[3][4];
  for (int r = 0; r < m; ++r)
    for (int c = 0; c <= m; ++c) H[r][c] = A(e.rows[r], e.planned[joints[c]].v);
  double n[4];
  if (m == 1) {
    n[0] = H[0][1];
    n[1] = -H[0][0];
  } else if (m == 2) {
    n[0] = H[0][1] * H[1][2] - H[0][2] * H[1][1];
    n[1] = -(H[0][0] * H[1][2] - H[0][2] * H[1][0]);
    n[2] = H[0][0] * H[1][1] - H[0][1] * H[1][0];
  } else {  // m == 3: 2x2 minors of rows 1, 2, then Laplace expansion along row 0 (as primitives.py)
    const double* a = H[0];
    const double* b = H[1];
    const double* c = H[2];
    const double p01 = b[0] * c[1] - b[1] * c[0], p02 = b[0] * c[2] - b[2] * c[0];
    const double p03 = b[0] * c[3] - b[3] * c[0], p12 = b[1] * c[2] - b[2] * c[1];
    const double p13 = b[1] * c[3] - b[3] * c[1], p23 = b[2] * c[3] - b[3] * c[2];
    n[0] = a[1] * p23 - a[2] * p13 + a[3] * p12;
    n[1] = a[2] * p03 - a[0] * p23 - a[3] * p02;
    n[2] = a[0] * p13 - a[1] * p03 + a[3] * p01;
    n[3] = a[1] * p02 - a[0] * p12 - a[2] * p01;
  }
  double norm2 = 0.0;
  for (int i = 0; i <= m; ++i) norm2 += n[i] * n[i];
  if (norm2 <= e.singular_below2) return false;
  double f;
  if (e.unit) {
    f = s / std::sqrt(norm2);
  } else {
    double dot = 0.0;
    for (int i = 0; i <= m; ++i) dot += n[i] * s * e.xi[i];
    f = dot / norm2;
  }
  for (int i = 0; i <= m; ++i) out[i] = n[i] * f;
  return true;
}

// Adaptive RK4 over `length` (PathIntegrator._advance). y, k1: in/out (dim values);
// have_k1: whether k1 holds the rate at y. lo/hi (optional): running extremes of the
// actuated values. nodes (optional): (t, y..., k...) rows, up to node_cap of them.
// On SINGULAR, where holds the joints where it became singular.
int advance(Engine& e, int p, double s, double* q, double* y, double* k1, bool have_k1, double length, double h_max,
            double tol, double* lo, double* hi, double* nodes, int node_cap, int* node_count, long* evaluations,
            double* where) {
  const int dim = static_cast<int>(e.primitives[p].size());
  double k2[4], k3[4], k4[4], k5[4], x[4], y4[4];
  if (!have_k1) {
    if (!rate(e, p, s, y, q, k1)) {
      std::copy(y, y + dim, where);
      return SINGULAR;
    }
    ++*evaluations;
  }
  double t = 0.0, h = h_max;
  const double h_min = 1e-9 * h_max;
  auto stage = [&](const double* k, double c, double* out) -> bool {
    for (int i = 0; i < dim; ++i) x[i] = y[i] + c * k[i];
    if (!rate(e, p, s, x, q, out)) {
      std::copy(x, x + dim, where);
      return false;
    }
    return true;
  };
  while (t < length) {
    const bool last = h >= length - t;
    if (last) h = length - t;
    const double half = 0.5 * h;
    if (!stage(k1, half, k2) || !stage(k2, half, k3) || !stage(k3, h, k4)) return SINGULAR;
    const double sixth = h / 6.0;
    for (int i = 0; i < dim; ++i) y4[i] = y[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    if (!rate(e, p, s, y4, q, k5)) {
      std::copy(y4, y4 + dim, where);
      return SINGULAR;
    }
    *evaluations += 4;
    double err = 0.0;
    for (int i = 0; i < dim; ++i) err = std::max(err, std::abs(k4[i] - k5[i]));
    err *= sixth;
    if (err <= tol) {
      if (e.unit) {
        double d2 = 0.0, d5 = 0.0;
        for (int i = 0; i < dim; ++i) {
          d2 += k1[i] * k2[i];
          d5 += k1[i] * k5[i];
        }
        if (d2 < 0.0 || d5 < 0.0) {  // +n/|n| reversed within the step: n passed through zero
          std::copy(y, y + dim, where);
          return SINGULAR;
        }
      }
      t = last ? length : t + h;
      std::copy(y4, y4 + dim, y);
      std::copy(k5, k5 + dim, k1);
      if (nodes != nullptr) {
        if (*node_count >= node_cap) return NODES_FULL;
        double* row = nodes + static_cast<long>(*node_count) * (1 + 2 * dim);
        row[0] = t;
        std::copy(y, y + dim, row + 1);
        std::copy(k1, k1 + dim, row + 1 + dim);
        ++*node_count;
      }
      if (lo != nullptr) {
        for (int i = 0; i < dim; ++i) {
          lo[i] = std::min(lo[i], y[i]);
          hi[i] = std::max(hi[i], y[i]);
        }
      }
      if (err < 0.0625 * tol) {  // (1/16)^(1/4) = 1/2: the step may double
        h = std::min(h_max, 2.0 * h);
        continue;
      }
    } else if (h <= h_min) {
      std::copy(y, y + dim, where);
      return SINGULAR;
    }
    h = std::min(h_max, h * std::max(0.2, 0.9 * std::sqrt(std::sqrt(tol / err))));
  }
  return OK;
}

}  // namespace

#define HDC_EXPORT __attribute__((visibility("default")))

extern "C" {

// Joint types (the Python side maps Pinocchio's shortnames to these).
enum JointType { FREE_FLYER = 0, RX, RY, RZ, R_UNALIGNED, RUBX, RUBY, RUBZ, RUB_UNALIGNED, PX, PY, PZ, P_UNALIGNED };

// placements: njoints x 12 (rotation row-major, then translation); axes: njoints x 3;
// inertias: njoints x 13 (mass, lever[3], inertia row-major[9]). Joint 0 (the universe) is skipped.
HDC_EXPORT void* hdc_engine_new(int njoints, const int* types, const int* parents, const double* placements, const double* axes,
                     const double* inertias) {
  auto* e = new Engine();
  try {
    for (int j = 1; j < njoints; ++j) {
      const double* P = placements + 12 * j;
      Eigen::Matrix3d R;
      R << P[0], P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[8];
      const pinocchio::SE3 placement(R, Eigen::Vector3d(P[9], P[10], P[11]));
      const Eigen::Vector3d axis(axes[3 * j], axes[3 * j + 1], axes[3 * j + 2]);
      const std::string name = "j" + std::to_string(j);
      const auto parent = static_cast<pinocchio::JointIndex>(parents[j]);
      pinocchio::JointIndex id;
      switch (types[j]) {
        case FREE_FLYER: id = e->model.addJoint(parent, pinocchio::JointModelFreeFlyer(), placement, name); break;
        case RX: id = e->model.addJoint(parent, pinocchio::JointModelRX(), placement, name); break;
        case RY: id = e->model.addJoint(parent, pinocchio::JointModelRY(), placement, name); break;
        case RZ: id = e->model.addJoint(parent, pinocchio::JointModelRZ(), placement, name); break;
        case R_UNALIGNED: id = e->model.addJoint(parent, pinocchio::JointModelRevoluteUnaligned(axis), placement, name); break;
        case RUBX: id = e->model.addJoint(parent, pinocchio::JointModelRUBX(), placement, name); break;
        case RUBY: id = e->model.addJoint(parent, pinocchio::JointModelRUBY(), placement, name); break;
        case RUBZ: id = e->model.addJoint(parent, pinocchio::JointModelRUBZ(), placement, name); break;
        case RUB_UNALIGNED:
          id = e->model.addJoint(parent, pinocchio::JointModelRevoluteUnboundedUnaligned(axis), placement, name);
          break;
        case PX: id = e->model.addJoint(parent, pinocchio::JointModelPX(), placement, name); break;
        case PY: id = e->model.addJoint(parent, pinocchio::JointModelPY(), placement, name); break;
        case PZ: id = e->model.addJoint(parent, pinocchio::JointModelPZ(), placement, name); break;
        case P_UNALIGNED: id = e->model.addJoint(parent, pinocchio::JointModelPrismaticUnaligned(axis), placement, name); break;
        default: delete e; return nullptr;
      }
      const double* I = inertias + 13 * j;
      Eigen::Matrix3d rot_inertia;
      rot_inertia << I[4], I[5], I[6], I[7], I[8], I[9], I[10], I[11], I[12];
      e->model.inertias[id] = pinocchio::Inertia(I[0], Eigen::Vector3d(I[1], I[2], I[3]), rot_inertia);
    }
    e->data = pinocchio::Data(e->model);
  } catch (...) {
    delete e;
    return nullptr;
  }
  return e;
}

HDC_EXPORT void hdc_engine_free(void* handle) { delete static_cast<Engine*>(handle); }

HDC_EXPORT int hdc_engine_nq(void* handle) { return static_cast<Engine*>(handle)->model.nq; }
HDC_EXPORT int hdc_engine_nv(void* handle) { return static_cast<Engine*>(handle)->model.nv; }

// The arm: controlled rows (m_b), planned joints (n: q index, v index, continuous flag),
// primitives (z of them, m_b + 1 planned-joint indices each), the reference configuration
// (nq), the rate mode (unit = 1, else paper with xi[m_b + 1]) and the singularity bound.
HDC_EXPORT int hdc_engine_set_arm(void* handle, int m, const int* rows, int n, const int* q_idx, const int* v_idx,
                       const int* continuous, int z, const int* primitive_joints, const double* q_reference, int unit,
                       const double* xi, double singular_below2) {
  auto* e = static_cast<Engine*>(handle);
  if (m < 1 || m > 3) return BAD_INPUT;
  e->rows.assign(rows, rows + m);
  e->planned.clear();
  for (int j = 0; j < n; ++j) e->planned.push_back({q_idx[j], v_idx[j], continuous[j] != 0});
  e->primitives.assign(z, std::vector<int>());
  for (int p = 0; p < z; ++p) e->primitives[p].assign(primitive_joints + p * (m + 1), primitive_joints + (p + 1) * (m + 1));
  e->q_reference = Eigen::Map<const Vector>(q_reference, e->model.nq);
  e->unit = unit != 0;
  e->xi.assign(xi, xi + (unit ? 0 : m + 1));
  e->singular_below2 = singular_below2;
  return OK;
}

// The 6 x nv centroidal map at q, row-major into out (for the equivalence check).
HDC_EXPORT void hdc_centroidal_map(void* handle, const double* q, double* out) {
  auto* e = static_cast<Engine*>(handle);
  const auto& A = pinocchio::computeCentroidalMap(e->model, e->data, Eigen::Map<const Vector>(q, e->model.nq));
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < e->model.nv; ++c) out[r * e->model.nv + c] = A(r, c);
}

// One primitive over `length` from y (PathIntegrator._advance); q holds the locked joints.
// signed_primitive: +-(index + 1). Returns a Status; on SINGULAR, `where` holds the joints.
HDC_EXPORT int hdc_advance(void* handle, int signed_primitive, double* q, double* y, double* k1, int have_k1, double length,
                double h_max, double tol, double* lo, double* hi, double* nodes, int node_cap, int* node_count,
                long* evaluations, double* where) {
  auto* e = static_cast<Engine*>(handle);
  const int p = std::abs(signed_primitive) - 1;
  if (p < 0 || p >= static_cast<int>(e->primitives.size())) return BAD_INPUT;
  return advance(*e, p, signed_primitive > 0 ? 1.0 : -1.0, q, y, k1, have_k1 != 0, length, h_max, tol, lo, hi, nodes,
                 node_cap, node_count, evaluations, where);
}

// A whole sequence from phi (PathIntegrator.end_state without the end-effector position):
// phi (n) in/out, lo/hi (n) in/out running extremes of every planned joint; *singular gets
// the signed primitive that became singular (the path stops there), else 0.
HDC_EXPORT int hdc_end_state(void* handle, int count, const int* codes, const double* durations, double* phi, double* lo,
                  double* hi, double h_max, double tol, int* singular, long* evaluations) {
  auto* e = static_cast<Engine*>(handle);
  Vector q = e->q_reference;
  *singular = 0;
  double y[4], k1[4], ylo[4], yhi[4], where[4];
  const std::vector<int> all = [&] {
    std::vector<int> v(e->planned.size());
    for (size_t j = 0; j < v.size(); ++j) v[j] = static_cast<int>(j);
    return v;
  }();
  for (int k = 0; k < count; ++k) {
    if (codes[k] == 0 || durations[k] == 0.0) continue;
    const int p = std::abs(codes[k]) - 1;
    if (p >= static_cast<int>(e->primitives.size())) return BAD_INPUT;
    const std::vector<int>& joints = e->primitives[p];
    const int dim = static_cast<int>(joints.size());
    put(e->planned, all, phi, q.data());  // locked joints at their current values
    for (int i = 0; i < dim; ++i) {
      y[i] = phi[joints[i]];
      ylo[i] = lo[joints[i]];
      yhi[i] = hi[joints[i]];
    }
    const int status = advance(*e, p, codes[k] > 0 ? 1.0 : -1.0, q.data(), y, k1, false, durations[k], h_max, tol, ylo,
                               yhi, nullptr, 0, nullptr, evaluations, where);
    if (status == SINGULAR) {
      *singular = codes[k];
      std::copy(where, where + dim, y);
    } else if (status != OK) {
      return status;
    }
    for (int i = 0; i < dim; ++i) {
      phi[joints[i]] = y[i];
      lo[joints[i]] = ylo[i];
      hi[joints[i]] = yhi[i];
    }
    if (*singular != 0) break;
  }
  return OK;
}

}  // extern "C"

static PyModuleDef compiled_module = {PyModuleDef_HEAD_INIT, "_compiled_rk4",
                                      "C interface of the compiled rollout backend (loaded with ctypes).", -1, nullptr};

PyMODINIT_FUNC PyInit__compiled_rk4(void) { return PyModule_Create(&compiled_module); }
