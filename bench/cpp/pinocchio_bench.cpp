// pinocchio_bench.cpp -- time Pinocchio's C++ algorithms and the workbench's generated C
// side by side, in one process, on the same model and the same states.
//
// Built by bench/bench_pinocchio_cpp.py against the pin wheel (cmeel.prefix include/lib,
// libpinocchio_default, libpinocchio_parsers). The generated C bundle is a shared library
// loaded with dlopen.
//
// usage: pinocchio_bench URDF BUNDLE.so STATES.txt REPS [LOCKED_JOINT ...]
//   STATES.txt: "N nq nv" then N lines "q(nq) v(nv) a(nv) tau(nv)".
// Prints one JSON object on stdout: per pair, ns per call of both sides (median over REPS
// sweeps of the N states, the two sides interleaved) and the largest absolute and
// relative difference of their outputs.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <dlfcn.h>

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

typedef long long int cint;
typedef int (*eval_t)(const double**, double**, cint*, double*, int);
typedef int (*work_t)(cint*, cint*, cint*, cint*);
typedef const cint* (*sp_t)(cint);
typedef cint (*n_t)(void);

struct Generated {
  std::string name;
  eval_t eval;
  std::vector<const double*> arg;
  std::vector<double*> res;
  std::vector<cint> iw;
  std::vector<double> w;
  std::vector<std::vector<double>> out;   // nonzeros of each output
  std::vector<const cint*> sp;            // sparsity of each output
  Generated(void* lib, const std::string& n) : name(n) {
    eval = (eval_t)dlsym(lib, n.c_str());
    work_t work = (work_t)dlsym(lib, (n + "_work").c_str());
    sp_t spo = (sp_t)dlsym(lib, (n + "_sparsity_out").c_str());
    n_t nout = (n_t)dlsym(lib, (n + "_n_out").c_str());
    if (!eval || !work || !spo || !nout) {
      std::fprintf(stderr, "pinocchio_bench: %s not found in the bundle\n", n.c_str());
      std::exit(2);
    }
    cint sz_arg, sz_res, sz_iw, sz_w;
    work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg.resize(std::max<cint>(sz_arg, 1));
    res.resize(std::max<cint>(sz_res, 1));
    iw.resize(std::max<cint>(sz_iw, 1));
    w.resize(std::max<cint>(sz_w, 1));
    for (cint i = 0; i < nout(); ++i) {
      const cint* s = spo(i);
      cint nnz = s[2] == 1 ? s[0] * s[1] : s[2 + s[1]];
      sp.push_back(s);
      out.emplace_back(std::max<cint>(nnz, 1));
    }
    for (size_t i = 0; i < out.size(); ++i) res[i] = out[i].data();
  }
  void call(const double* a0, const double* a1, const double* a2) {
    arg[0] = a0; arg[1] = a1; arg[2] = a2;
    eval(arg.data(), res.data(), iw.data(), w.data(), 0);
  }
  // output i as a dense column-major matrix
  Eigen::MatrixXd dense(size_t i) const {
    const cint* s = sp[i];
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(s[0], s[1]);
    if (s[2] == 1) {  // CasADi writes a dense pattern as {nrow, ncol, 1}; otherwise colind, row follow
      for (cint c = 0; c < s[1]; ++c)
        for (cint r = 0; r < s[0]; ++r) M(r, c) = out[i][c * s[0] + r];
      return M;
    }
    const cint* colind = s + 2;
    const cint* row = s + 3 + s[1];
    for (cint c = 0; c < s[1]; ++c)
      for (cint k = colind[c]; k < colind[c + 1]; ++k) M(row[k], c) = out[i][k];
    return M;
  }
};

static double now_ns() {
  return (double)std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch()).count();
}

static double median(std::vector<double> x) {
  std::sort(x.begin(), x.end());
  return x[x.size() / 2];
}

struct Diff {
  double abs = 0, rel = 0;
  void add(const Eigen::MatrixXd& got, const Eigen::MatrixXd& ref) {
    double d = (got - ref).cwiseAbs().maxCoeff();
    abs = std::max(abs, d);
    rel = std::max(rel, d / std::max(1.0, ref.cwiseAbs().maxCoeff()));
  }
};

static Eigen::MatrixXd upper(const Eigen::MatrixXd& M) {
  Eigen::MatrixXd U = M.triangularView<Eigen::Upper>();
  Eigen::MatrixXd S = U + U.transpose();
  S.diagonal() = M.diagonal();
  return S;
}

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: pinocchio_bench URDF BUNDLE.so STATES.txt REPS [LOCKED_JOINT ...]\n");
    return 2;
  }
  pinocchio::Model full, model;
  pinocchio::urdf::buildModel(argv[1], full);
  if (argc > 5) {
    std::vector<pinocchio::JointIndex> lock;
    for (int k = 5; k < argc; ++k) lock.push_back(full.getJointId(argv[k]));
    model = pinocchio::buildReducedModel(full, lock, pinocchio::neutral(full));
  } else {
    model = full;
  }
  pinocchio::Data data(model);
  void* lib = dlopen(argv[2], RTLD_NOW | RTLD_LOCAL);
  if (!lib) {
    std::fprintf(stderr, "pinocchio_bench: %s\n", dlerror());
    return 2;
  }
  std::ifstream in(argv[3]);
  int N, nq, nv;
  in >> N >> nq >> nv;
  if (nq != model.nq || nv != model.nv) {
    std::fprintf(stderr, "pinocchio_bench: states have nq=%d nv=%d, model nq=%d nv=%d\n", nq, nv, model.nq, model.nv);
    return 2;
  }
  std::vector<Eigen::VectorXd> Q(N, Eigen::VectorXd(nq)), V(N, Eigen::VectorXd(nv)), A(N, Eigen::VectorXd(nv)),
      T(N, Eigen::VectorXd(nv));
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < nq; ++i) in >> Q[k][i];
    for (int i = 0; i < nv; ++i) in >> V[k][i];
    for (int i = 0; i < nv; ++i) in >> A[k][i];
    for (int i = 0; i < nv; ++i) in >> T[k][i];
  }
  const int reps = std::atoi(argv[4]);
  Generated M(lib, "mass_matrix"), h(lib, "nonlinear_effects"), fd(lib, "forward_dynamics"),
      rd(lib, "rnea_derivatives"), ad(lib, "aba_derivatives");
  const char* names[5] = {"mass_matrix", "nonlinear_effects", "forward_dynamics", "rnea_derivatives", "aba_derivatives"};
  const char* pnames[5] = {"crba", "nonLinearEffects", "aba", "computeRNEADerivatives", "computeABADerivatives"};
  Generated* gens[5] = {&M, &h, &fd, &rd, &ad};
  volatile double sink = 0;

  auto run_pin = [&](int f, int k) {
    switch (f) {
      case 0: pinocchio::crba(model, data, Q[k]); sink = sink + data.M(0, 0); break;
      case 1: pinocchio::nonLinearEffects(model, data, Q[k], V[k]); sink = sink + data.nle[0]; break;
      case 2: pinocchio::aba(model, data, Q[k], V[k], T[k]); sink = sink + data.ddq[0]; break;
      case 3: pinocchio::computeRNEADerivatives(model, data, Q[k], V[k], A[k]); sink = sink + data.dtau_dq(0, 0); break;
      case 4: pinocchio::computeABADerivatives(model, data, Q[k], V[k], T[k]); sink = sink + data.ddq_dq(0, 0); break;
    }
  };
  auto run_gen = [&](int f, int k) {
    Generated* g = gens[f];
    const double* third = (f == 3) ? A[k].data() : T[k].data();
    g->call(Q[k].data(), V[k].data(), third);
    sink = sink + g->out[0][0];
  };

  std::printf("{\"nq\": %d, \"nv\": %d, \"states\": %d, \"reps\": %d, \"pairs\": [", nq, nv, N, reps);
  for (int f = 0; f < 5; ++f) {
    // agreement
    Diff diff[3];
    for (int k = 0; k < N; ++k) {
      run_pin(f, k);
      run_gen(f, k);
      Generated* g = gens[f];
      switch (f) {
        case 0: diff[0].add(g->dense(0), upper(data.M)); break;
        case 1: diff[0].add(g->dense(0), data.nle); break;
        case 2: diff[0].add(g->dense(0), data.ddq); break;
        case 3:
          diff[0].add(g->dense(0), data.dtau_dq);
          diff[1].add(g->dense(1), data.dtau_dv);
          diff[2].add(g->dense(2), upper(data.M));
          break;
        case 4:
          diff[0].add(g->dense(0), data.ddq_dq);
          diff[1].add(g->dense(1), data.ddq_dv);
          diff[2].add(g->dense(2), upper(data.Minv));
          break;
      }
    }
    // timing: sweeps over the N states, the two sides interleaved
    std::vector<double> tp, tg;
    for (int r = 0; r < reps; ++r) {
      double t0 = now_ns();
      for (int k = 0; k < N; ++k) run_pin(f, k);
      double t1 = now_ns();
      for (int k = 0; k < N; ++k) run_gen(f, k);
      double t2 = now_ns();
      tp.push_back((t1 - t0) / N);
      tg.push_back((t2 - t1) / N);
    }
    double ea = std::max(diff[0].abs, std::max(diff[1].abs, diff[2].abs));
    double er = std::max(diff[0].rel, std::max(diff[1].rel, diff[2].rel));
    std::printf("%s{\"generated\": \"%s\", \"pinocchio\": \"%s\", \"ns_generated\": %.1f, \"ns_pinocchio\": %.1f, "
                "\"max_abs_diff\": %.3e, \"max_rel_diff\": %.3e}",
                f ? ", " : "", names[f], pnames[f], median(tg), median(tp), ea, er);
  }
  std::printf("], \"sink\": %.3e}\n", (double)sink);
  return 0;
}
