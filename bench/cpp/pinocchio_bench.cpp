// pinocchio_bench.cpp -- time Pinocchio's C++ algorithms and the workbench's generated C
// side by side, in one process, on the same model and the same states.
//
// Built by bench/bench_pinocchio_cpp.py in two ways from this one source:
//   * header-compiled (the default): Pinocchio's header-only templates compiled into this
//     program, as Pinocchio's C++ users build it (-O3 -DNDEBUG, with or without -march=native);
//   * -DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: calls into the pin wheel's precompiled
//     libpinocchio_default.
// The model is read from a text file written from the Python side (the same pinocchio.Model
// the workbench loads, locked joints already removed), so no URDF parser is linked.
// The generated C bundle is a shared library loaded with dlopen.
//
// usage: pinocchio_bench MODEL.txt BUNDLE.so STATES.txt REPS CHUNK LOOPS
//   MODEL.txt: "nj gx gy gz", then per joint "shortname parent ax ay az R(9, row-major) p(3)
//              mass lever(3) I_com(9, row-major)".
//   STATES.txt: "N nq nv" then N lines "q(nq) v(nv) a(nv) tau(nv)".
// Timing, both methods on the thread's CPU clock, the two sides interleaved:
//   sweeps: REPS sweeps, sweep r over the CHUNK states starting at (r * CHUNK) mod N, the
//     side that goes first alternating; ns per call of every sweep is printed;
//   loops: LOOPS loops over all N states per side, alternating; the best loop of each side.
// Prints one JSON object on stdout.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include <dlfcn.h>
#include <time.h>

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>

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

// The clock of both methods: the CPU time of this thread (CLOCK_THREAD_CPUTIME_ID), so that time
// the scheduler gives to other processes on a shared machine is not counted against either side.
static double now_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

static double quantile(std::vector<double> x, double p) {
  std::sort(x.begin(), x.end());
  double pos = p * (x.size() - 1);
  size_t lo = (size_t)std::floor(pos), hi = std::min(lo + 1, x.size() - 1);
  return x[lo] + (pos - lo) * (x[hi] - x[lo]);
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

static pinocchio::JointModel joint_of(const std::string& s, const Eigen::Vector3d& axis) {
  using namespace pinocchio;
  if (s == "JointModelRX") return JointModelRX();
  if (s == "JointModelRY") return JointModelRY();
  if (s == "JointModelRZ") return JointModelRZ();
  if (s == "JointModelRevoluteUnaligned") return JointModelRevoluteUnaligned(axis);
  if (s == "JointModelRUBX") return JointModelRUBX();
  if (s == "JointModelRUBY") return JointModelRUBY();
  if (s == "JointModelRUBZ") return JointModelRUBZ();
  if (s == "JointModelRevoluteUnboundedUnaligned") return JointModelRevoluteUnboundedUnaligned(axis);
  if (s == "JointModelPX") return JointModelPX();
  if (s == "JointModelPY") return JointModelPY();
  if (s == "JointModelPZ") return JointModelPZ();
  if (s == "JointModelPrismaticUnaligned") return JointModelPrismaticUnaligned(axis);
  std::fprintf(stderr, "pinocchio_bench: unsupported joint type %s\n", s.c_str());
  std::exit(2);
}

static pinocchio::Model read_model(const char* path) {
  std::ifstream in(path);
  int nj;
  Eigen::Vector3d g;
  if (!(in >> nj >> g[0] >> g[1] >> g[2])) {
    std::fprintf(stderr, "pinocchio_bench: cannot read %s\n", path);
    std::exit(2);
  }
  pinocchio::Model model;
  for (int k = 0; k < nj; ++k) {
    std::string type;
    int parent;
    Eigen::Vector3d axis, p, lever;
    Eigen::Matrix3d R, I;
    double mass;
    in >> type >> parent >> axis[0] >> axis[1] >> axis[2];
    for (int r = 0; r < 9; ++r) in >> R(r / 3, r % 3);
    in >> p[0] >> p[1] >> p[2] >> mass >> lever[0] >> lever[1] >> lever[2];
    for (int r = 0; r < 9; ++r) in >> I(r / 3, r % 3);
    pinocchio::JointIndex id =
        model.addJoint((pinocchio::JointIndex)parent, joint_of(type, axis), pinocchio::SE3(R, p), "j" + std::to_string(k + 1));
    model.appendBodyToJoint(id, pinocchio::Inertia(mass, lever, I), pinocchio::SE3::Identity());
  }
  model.gravity.linear(g);
  return model;
}

int main(int argc, char** argv) {
  if (argc != 7) {
    std::fprintf(stderr, "usage: pinocchio_bench MODEL.txt BUNDLE.so STATES.txt REPS CHUNK LOOPS\n");
    return 2;
  }
  pinocchio::Model model = read_model(argv[1]);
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
  const int reps = std::atoi(argv[4]), chunk = std::min(std::atoi(argv[5]), N), loops = std::atoi(argv[6]);
  Generated M(lib, "mass_matrix"), h(lib, "nonlinear_effects"), fd(lib, "forward_dynamics"),
      mi(lib, "inverse_mass_matrix"), rd(lib, "rnea_derivatives"), ad(lib, "aba_derivatives");
  const int NF = 6;
  const char* names[NF] = {"mass_matrix", "nonlinear_effects", "forward_dynamics", "inverse_mass_matrix",
                           "rnea_derivatives", "aba_derivatives"};
  const char* pnames[NF] = {"crba", "nonLinearEffects", "aba", "computeMinverse", "computeRNEADerivatives",
                            "computeABADerivatives"};
  Generated* gens[NF] = {&M, &h, &fd, &mi, &rd, &ad};
  volatile double sink = 0;

#ifdef PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
  // The wheel's library instantiates the algorithms for Eigen::Ref<const VectorXd> arguments:
  // pass those, so that the calls resolve to libpinocchio_default (an algorithm the library does
  // not instantiate for them is compiled here from the headers; the benchmark lists which ones
  // resolved to the library from this program's undefined symbols).
  typedef Eigen::Ref<const Eigen::VectorXd> Arg;
#else
  typedef const Eigen::VectorXd& Arg;
#endif
  auto run_pin = [&](int f, int k) {
    Arg q(Q[k]), v(V[k]), a(A[k]), t(T[k]);
    switch (f) {
      case 0: pinocchio::crba(model, data, q); sink = sink + data.M(0, 0); break;
      case 1: pinocchio::nonLinearEffects(model, data, q, v); sink = sink + data.nle[0]; break;
      case 2: pinocchio::aba(model, data, q, v, t); sink = sink + data.ddq[0]; break;
      case 3: pinocchio::computeMinverse(model, data, q); sink = sink + data.Minv(0, 0); break;
      case 4: pinocchio::computeRNEADerivatives(model, data, q, v, a); sink = sink + data.dtau_dq(0, 0); break;
      case 5: pinocchio::computeABADerivatives(model, data, q, v, t); sink = sink + data.ddq_dq(0, 0); break;
    }
  };
  auto run_gen = [&](int f, int k) {
    Generated* g = gens[f];
    const double* third = (f == 4) ? A[k].data() : T[k].data();
    g->call(Q[k].data(), V[k].data(), third);
    sink = sink + g->out[0][0];
  };
  auto print_list = [](const std::vector<double>& x) {
    for (size_t i = 0; i < x.size(); ++i) std::printf("%s%.1f", i ? ", " : "", x[i]);
  };

  std::printf("{\"nq\": %d, \"nv\": %d, \"states\": %d, \"reps\": %d, \"chunk\": %d, \"loops\": %d, \"pairs\": [",
              nq, nv, N, reps, chunk, loops);
  for (int f = 0; f < NF; ++f) {
    // agreement over every state
    Diff diff[3];
    for (int k = 0; k < N; ++k) {
      run_pin(f, k);
      run_gen(f, k);
      Generated* g = gens[f];
      switch (f) {
        case 0: diff[0].add(g->dense(0), upper(data.M)); break;
        case 1: diff[0].add(g->dense(0), data.nle); break;
        case 2: diff[0].add(g->dense(0), data.ddq); break;
        case 3: diff[0].add(g->dense(0), upper(data.Minv)); break;
        case 4:
          diff[0].add(g->dense(0), data.dtau_dq);
          diff[1].add(g->dense(1), data.dtau_dv);
          diff[2].add(g->dense(2), upper(data.M));
          break;
        case 5:
          diff[0].add(g->dense(0), data.ddq_dq);
          diff[1].add(g->dense(1), data.ddq_dv);
          diff[2].add(g->dense(2), upper(data.Minv));
          break;
      }
    }
    // method 1: sweeps of CHUNK states, the two sides interleaved, who goes first alternating
    std::vector<double> tp, tg;
    for (int r = 0; r < reps; ++r) {
      const int k0 = (int)(((long long)r * chunk) % N);
      double a = 0, b = 0;
      for (int side = 0; side < 2; ++side) {
        const bool pin_side = ((r + side) % 2) == 0;
        double t0 = now_ns();
        if (pin_side)
          for (int k = 0; k < chunk; ++k) run_pin(f, (k0 + k) % N);
        else
          for (int k = 0; k < chunk; ++k) run_gen(f, (k0 + k) % N);
        double dt = (now_ns() - t0) / chunk;
        (pin_side ? a : b) = dt;
      }
      tp.push_back(a);
      tg.push_back(b);
    }
    // method 2: best of LOOPS loops over all N states per side, alternating
    double bp = 1e300, bg = 1e300;
    for (int l = 0; l < loops; ++l) {
      double t0 = now_ns();
      for (int k = 0; k < N; ++k) run_pin(f, k);
      double t1 = now_ns();
      for (int k = 0; k < N; ++k) run_gen(f, k);
      double t2 = now_ns();
      bp = std::min(bp, (t1 - t0) / N);
      bg = std::min(bg, (t2 - t1) / N);
    }
    double ea = std::max(diff[0].abs, std::max(diff[1].abs, diff[2].abs));
    double er = std::max(diff[0].rel, std::max(diff[1].rel, diff[2].rel));
    std::printf("%s{\"generated\": \"%s\", \"pinocchio\": \"%s\", \"max_abs_diff\": %.3e, \"max_rel_diff\": %.3e, "
                "\"loops_best_ns_generated\": %.1f, \"loops_best_ns_pinocchio\": %.1f, \"sweeps_ns_generated\": [",
                f ? ", " : "", names[f], pnames[f], ea, er, bg, bp);
    print_list(tg);
    std::printf("], \"sweeps_ns_pinocchio\": [");
    print_list(tp);
    std::printf("]}");
  }
  std::printf("], \"sink\": %.3e}\n", (double)sink);
  return 0;
}
