// step_bench.cpp -- time a design's generated controller_step (casadi codegen, C) against the
// same control law and observer update written by hand with Pinocchio's C++, in one process.
//
// Built by bench/bench_step.py: this file is compiled once against the pin wheel (cmeel.prefix
// include/lib, libpinocchio_default, libpinocchio_parsers) and linked with the bundle's
// controller_step.o (gcc -O2, as the bundle's Makefile), called through its generated C API:
// work sizes queried once, arg/res/iw/w allocated once, incref + checkout once.
//
// The law (PD + gravity fed by a Luenberger observer, explicit Euler over one period, revolute
// joints: nq == nv, e = y - qhat):
//   tau    = g(qhat) + Kp (qr - qhat) + Kd (qrd - qdhat)
//   e      = y - qhat,  c = L e  (L: 2n x n)
//   z_next = [qhat + dt (qdhat + c[0:n]);  qdhat + dt (aba(qhat, qdhat, tau) + c[n:2n])]
// by hand in two ways a Pinocchio user would write it:
//   "gravity_aba":          computeGeneralizedGravity + aba
//   "gravity_crba_nle_chol": computeGeneralizedGravity + crba + nonLinearEffects + cholesky::decompose/solve
//
// usage: step_bench URDF STATES.txt REPS [LOCKED_JOINT ...]
//   STATES.txt: "N nq nv np dt", then p (np), Kp (nv), Kd (nv), L (2n*n, column-major), then N lines
//               "t y(nq) yd(nv) qr(nq) qrd(nv) qrdd(nv) z(2nv)".
// Prints one JSON object on stdout: the per-sweep ns per call of each side (REPS sweeps of the N
// states, the sides interleaved, the order rotated every sweep; wall clock "ns" and this thread's
// CPU time "cpu_ns", which leaves out the time slices other processes get on shared cores), the
// largest differences of the hand-written sides' (tau, z_next) from controller_step's, and
// controller_step's outputs at the first states (for the Python side to compare with the CasADi VM).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <time.h>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

typedef long long int casadi_int;  // the bundle's casadi_int (workbench.codegen.step._CG_OPTIONS)
typedef double casadi_real;

// controller_step's generated C API (controller_step.h; declared here so that this program is
// compiled once and linked with each bundle's controller_step.o)
extern "C" {
int controller_step(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int controller_step_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);
casadi_int controller_step_n_in(void);
casadi_int controller_step_n_out(void);
const casadi_int* controller_step_sparsity_in(casadi_int i);
const casadi_int* controller_step_sparsity_out(casadi_int i);
void controller_step_incref(void);
void controller_step_decref(void);
int controller_step_checkout(void);
void controller_step_release(int mem);
}

static double now_ns() {
  return (double)std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch()).count();
}

// CPU time of this thread: on shared cores the time slices given to other processes are left out
static double cpu_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static casadi_int nnz(const casadi_int* s) { return s[2] == 1 ? s[0] * s[1] : s[2 + s[1]]; }

struct Diff {
  double abs = 0, rel = 0;
  void add(const double* got, const double* ref, int n) {
    double d = 0, m = 0;
    for (int i = 0; i < n; ++i) {
      d = std::max(d, std::fabs(got[i] - ref[i]));
      m = std::max(m, std::fabs(ref[i]));
    }
    abs = std::max(abs, d);
    rel = std::max(rel, d / std::max(m, 1e-300));  // relative to the reference's largest entry
  }
};

static void print_series(const char* name, const std::vector<double>& x, bool comma) {
  std::printf("\"%s\": [", name);
  for (size_t i = 0; i < x.size(); ++i) std::printf("%s%.2f", i ? ", " : "", x[i]);
  std::printf("]%s", comma ? ", " : "");
}

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: step_bench URDF STATES.txt REPS [LOCKED_JOINT ...]\n");
    return 2;
  }
  pinocchio::Model full, model;
  pinocchio::urdf::buildModel(argv[1], full);
  if (argc > 4) {
    std::vector<pinocchio::JointIndex> lock;
    for (int k = 4; k < argc; ++k) lock.push_back(full.getJointId(argv[k]));
    model = pinocchio::buildReducedModel(full, lock, pinocchio::neutral(full));
  } else {
    model = full;
  }
  pinocchio::Data data(model);
  const int n = model.nv;
  if (model.nq != n) {
    std::fprintf(stderr, "step_bench: the hand-written law assumes revolute joints (nq == nv), got nq=%d nv=%d\n",
                 model.nq, model.nv);
    return 2;
  }

  std::ifstream in(argv[2]);
  int N, nq, nv, np;
  double dt;
  in >> N >> nq >> nv >> np >> dt;
  if (!in || nq != model.nq || nv != model.nv) {
    std::fprintf(stderr, "step_bench: states have nq=%d nv=%d, model nq=%d nv=%d\n", nq, nv, model.nq, model.nv);
    return 2;
  }
  const int nz = 2 * n;
  std::vector<double> p(np);
  for (int i = 0; i < np; ++i) in >> p[i];
  Eigen::VectorXd Kp(n), Kd(n);
  Eigen::MatrixXd L(2 * n, n);
  for (int i = 0; i < n; ++i) in >> Kp[i];
  for (int i = 0; i < n; ++i) in >> Kd[i];
  for (int c = 0; c < n; ++c)
    for (int r = 0; r < 2 * n; ++r) in >> L(r, c);
  // one row per state: t y yd qr qrd qrdd z, contiguous (both sides read the same memory)
  const int row = 1 + nq + nv + nq + nv + nv + nz;
  std::vector<double> S((size_t)N * row);
  for (size_t i = 0; i < S.size(); ++i) in >> S[i];
  if (!in) {
    std::fprintf(stderr, "step_bench: %s is short\n", argv[2]);
    return 2;
  }
  const int o_t = 0, o_y = 1, o_yd = o_y + nq, o_qr = o_yd + nv, o_qrd = o_qr + nq, o_qrdd = o_qrd + nv,
            o_z = o_qrdd + nv;
  const int reps = std::atoi(argv[3]);

  // ---- the generated step: signature checked, work sizes queried once, buffers allocated once
  if (controller_step_n_in() != 9 || controller_step_n_out() != 2) {
    std::fprintf(stderr, "step_bench: controller_step has an unexpected signature\n");
    return 2;
  }
  const int want_in[9] = {1, 1, nq, nv, nq, nv, nv, nz, np};
  for (int i = 0; i < 9; ++i)
    if (nnz(controller_step_sparsity_in(i)) != want_in[i]) {
      std::fprintf(stderr, "step_bench: controller_step input %d has %lld entries, expected %d\n", i,
                   nnz(controller_step_sparsity_in(i)), want_in[i]);
      return 2;
    }
  if (nnz(controller_step_sparsity_out(0)) != nv || nnz(controller_step_sparsity_out(1)) != nz) {
    std::fprintf(stderr, "step_bench: controller_step outputs are not (tau[nv], z_next[2nv])\n");
    return 2;
  }
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  controller_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  std::vector<const casadi_real*> arg(std::max<casadi_int>(sz_arg, 1));
  std::vector<casadi_real*> res(std::max<casadi_int>(sz_res, 1));
  std::vector<casadi_int> iw(std::max<casadi_int>(sz_iw, 1));
  std::vector<casadi_real> w(std::max<casadi_int>(sz_w, 1));
  std::vector<double> tau_g(nv), zn_g(nz);
  controller_step_incref();
  const int mem = controller_step_checkout();
  arg[0] = &dt;
  arg[8] = p.data();
  res[0] = tau_g.data();
  res[1] = zn_g.data();
  volatile double sink = 0;
  int flag = 0;
  auto run_gen = [&](int k) {
    const double* s = &S[(size_t)k * row];
    arg[1] = s + o_t; arg[2] = s + o_y; arg[3] = s + o_yd; arg[4] = s + o_qr;
    arg[5] = s + o_qrd; arg[6] = s + o_qrdd; arg[7] = s + o_z;
    flag |= controller_step(arg.data(), res.data(), iw.data(), w.data(), mem);
    sink = sink + tau_g[0] + zn_g[0];
  };

  // ---- by hand with Pinocchio (everything sized once; no allocation in the loop)
  typedef Eigen::Map<const Eigen::VectorXd> CMap;
  Eigen::VectorXd tau_h(n), zn_h(nz), eo(n), corr(2 * n), rhs(n);
  auto run_aba = [&](int k) {
    const double* s = &S[(size_t)k * row];
    CMap y(s + o_y, n), qr(s + o_qr, n), qrd(s + o_qrd, n), qhat(s + o_z, n), qdhat(s + o_z + n, n);
    pinocchio::computeGeneralizedGravity(model, data, qhat);
    tau_h = data.g + Kp.cwiseProduct(qr - qhat) + Kd.cwiseProduct(qrd - qdhat);
    eo = y - qhat;
    corr.noalias() = L * eo;
    pinocchio::aba(model, data, qhat, qdhat, tau_h);
    zn_h.head(n) = qhat + dt * (qdhat + corr.head(n));
    zn_h.tail(n) = qdhat + dt * (data.ddq + corr.tail(n));
    sink = sink + tau_h[0] + zn_h[0];
  };
  auto run_chol = [&](int k) {
    const double* s = &S[(size_t)k * row];
    CMap y(s + o_y, n), qr(s + o_qr, n), qrd(s + o_qrd, n), qhat(s + o_z, n), qdhat(s + o_z + n, n);
    pinocchio::computeGeneralizedGravity(model, data, qhat);
    tau_h = data.g + Kp.cwiseProduct(qr - qhat) + Kd.cwiseProduct(qrd - qdhat);
    eo = y - qhat;
    corr.noalias() = L * eo;
    pinocchio::crba(model, data, qhat);  // upper triangle of M, which cholesky::decompose reads
    pinocchio::nonLinearEffects(model, data, qhat, qdhat);
    pinocchio::cholesky::decompose(model, data);
    rhs = tau_h - data.nle;
    pinocchio::cholesky::solve(model, data, rhs);  // rhs <- M^-1 (tau - h)
    zn_h.head(n) = qhat + dt * (qdhat + corr.head(n));
    zn_h.tail(n) = qdhat + dt * (rhs + corr.tail(n));
    sink = sink + tau_h[0] + zn_h[0];
  };

  // ---- agreement at every state, before any timing
  Diff d_aba_tau, d_aba_z, d_chol_tau, d_chol_z;
  const int show = std::min(N, 3);
  std::vector<double> shown;
  for (int k = 0; k < N; ++k) {
    run_gen(k);
    if (k < show) {
      shown.insert(shown.end(), tau_g.begin(), tau_g.end());
      shown.insert(shown.end(), zn_g.begin(), zn_g.end());
    }
    run_aba(k);
    d_aba_tau.add(tau_h.data(), tau_g.data(), nv);
    d_aba_z.add(zn_h.data(), zn_g.data(), nz);
    run_chol(k);
    d_chol_tau.add(tau_h.data(), tau_g.data(), nv);
    d_chol_z.add(zn_h.data(), zn_g.data(), nz);
  }
  if (flag) {
    std::fprintf(stderr, "step_bench: controller_step returned nonzero\n");
    return 1;
  }

  // ---- timing: sweeps over the N states, the three sides interleaved, their order rotated
  //         (wall clock and this thread's CPU time, per sweep)
  std::vector<double> tg, ta, tc, cg, ca, cc;
  for (int r = 0; r < reps; ++r) {
    for (int j = 0; j < 3; ++j) {
      const int side = (r + j) % 3;
      double c0 = cpu_ns(), t0 = now_ns();
      if (side == 0) for (int k = 0; k < N; ++k) run_gen(k);
      else if (side == 1) for (int k = 0; k < N; ++k) run_aba(k);
      else for (int k = 0; k < N; ++k) run_chol(k);
      double t1 = now_ns(), c1 = cpu_ns();
      (side == 0 ? tg : side == 1 ? ta : tc).push_back((t1 - t0) / N);
      (side == 0 ? cg : side == 1 ? ca : cc).push_back((c1 - c0) / N);
    }
  }
  controller_step_release(mem);
  controller_step_decref();

  std::printf("{\"nq\": %d, \"nv\": %d, \"states\": %d, \"reps\": %d, ", nq, nv, N, reps);
  std::printf("\"work\": {\"sz_arg\": %lld, \"sz_res\": %lld, \"sz_iw\": %lld, \"sz_w\": %lld}, ", sz_arg, sz_res,
              sz_iw, sz_w);
  std::printf("\"diff\": {\"gravity_aba\": {\"tau_abs\": %.3e, \"tau_rel\": %.3e, \"z_next_abs\": %.3e, "
              "\"z_next_rel\": %.3e}, \"gravity_crba_nle_chol\": {\"tau_abs\": %.3e, \"tau_rel\": %.3e, "
              "\"z_next_abs\": %.3e, \"z_next_rel\": %.3e}}, ",
              d_aba_tau.abs, d_aba_tau.rel, d_aba_z.abs, d_aba_z.rel, d_chol_tau.abs, d_chol_tau.rel, d_chol_z.abs,
              d_chol_z.rel);
  std::printf("\"ns\": {");
  print_series("controller_step", tg, true);
  print_series("gravity_aba", ta, true);
  print_series("gravity_crba_nle_chol", tc, false);
  std::printf("}, \"cpu_ns\": {");
  print_series("controller_step", cg, true);
  print_series("gravity_aba", ca, true);
  print_series("gravity_crba_nle_chol", cc, false);
  std::printf("}, \"generated_first_outputs\": [");
  for (size_t i = 0; i < shown.size(); ++i) std::printf("%s%.17g", i ? ", " : "", shown[i]);
  std::printf("], \"sink\": %.3e}\n", (double)sink);
  return 0;
}
