// ubot-controller: reads a reference velocity trajectory, solves the heading (and
// optionally the frequency) of eq. 14 for each step with the C++ core, and sends each
// command to the coil firmware (its binary protocol, docs/protocol.md, through the
// ubot_wire library) or prints it as a JSON line. Every command is logged. The coils are
// turned off on exit, on SIGINT/SIGTERM and on any error; if this process dies, the
// firmware's command watchdog does it.
//
//   ubot-controller --model M --reference REF.csv (--port PORT [--baud B] | --stdout)
//                   [--rate HZ] [--log OUT.csv [--force]] [--f F] [--free-f [--f-min A] [--f-max B]]
//                   [--path exact|fast] [--amplitude A] [--bench] [--version]
#include <signal.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "controller/args.hpp"
#include "controller/command_log.hpp"
#include "controller/link.hpp"
#include "controller/reference.hpp"
#include "ubot/heading_solver.hpp"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Sleep until t_abs, keeping the link's watchdog fed; returns early on a stop signal.
void sleep_until(double t_abs, ctl::Link* link) {
  for (;;) {
    const double dt = std::min(t_abs - now_s(), 0.05);
    if (dt <= 0 || g_stop) return;
    timespec ts{0, static_cast<long>(dt * 1e9)};
    nanosleep(&ts, nullptr);
    if (link) link->keepalive();
  }
}

// The fastest the learned model moves the bot at f (fixed f) or anywhere in [lo, hi]
// (free f): max over headings of |v(alpha, f)|, um/s.
double reach_um_s(const ubot::MismatchModel& m, double lo, double hi) {
  const int na = 720, nf = hi > lo ? 24 : 1;
  double best = 0.0;
  for (int j = 0; j < nf; ++j) {
    const double f = nf == 1 ? lo : lo + (hi - lo) * j / (nf - 1);
    for (int i = 0; i < na; ++i) best = std::max(best, m.velocity(-M_PI + 2 * M_PI * i / na, f).norm());
  }
  return best;
}

std::string show(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

int run(const ctl::Args& a) {
  // Everything that can be refused is checked before anything is written or sent.
  if (!a.to_stdout && !a.bench) ctl::check_port(a.port);
  if (!a.bench) ctl::CommandLog::check(a.log, a.force);
  ubot::MismatchModel model = ubot::load_model_file(a.model);
  if (a.kappa > 0 && !model.has_std()) model.prepare_std();
  ctl::Reference ref = ctl::read_reference(a.reference);
  const auto path = a.path == "fast" ? ubot::HeadingSolver::Path::kFast : ubot::HeadingSolver::Path::kExact;
  std::unique_ptr<ubot::FreeFrequencySolver> free_solver;
  double f_lo = 0, f_hi = 0;
  if (a.free_f) {
    f_lo = a.f_min > 0 ? a.f_min : model.f_train_min_hz;
    f_hi = a.f_max > 0 ? a.f_max : model.f_train_max_hz;
    free_solver = std::make_unique<ubot::FreeFrequencySolver>(model, f_lo, f_hi, a.kappa);
  }
  struct PerF {
    std::unique_ptr<ubot::HeadingSolver> solver;
    double reach;
  };
  std::vector<PerF> solvers;  // one per distinct f
  auto solver_for = [&](double f) -> const PerF& {
    for (auto& s : solvers) {
      if (s.solver->f_hz() == f) return s;
    }
    solvers.push_back(PerF{std::make_unique<ubot::HeadingSolver>(model, f, a.kappa, path), reach_um_s(model, f, f)});
    return solvers.back();
  };
  const double free_reach = a.free_f ? reach_um_s(model, f_lo, f_hi) : 0.0;
  auto f_of = [&](size_t i) { return a.f_hz > 0 ? a.f_hz : (ref.has_f ? ref.f[i] : model.f_fixed_hz()); };

  // A desired speed beyond the model's reach is clipped to it, with one warning (printed
  // once the port is open: a refused port stays a one-line error).
  std::string warning;
  std::vector<bool> clipped(ref.t.size(), false);
  for (size_t i = 0; i < ref.t.size(); ++i) {
    const double reach = a.free_f ? free_reach : solver_for(f_of(i)).reach;
    const double speed = std::hypot(ref.vx[i], ref.vy[i]);
    if (!(speed > reach)) continue;
    const double k = reach / speed;
    ref.vx[i] *= k;
    ref.vy[i] *= k;
    clipped[i] = true;
    if (warning.empty()) {
      warning = a.reference + ": row " + std::to_string(ref.row[i]) + ": desired speed " + show(speed) +
                " um/s is beyond the model's reach (" + show(reach) + " um/s" +
                (a.free_f ? std::string() : " at " + show(f_of(i)) + " Hz") + "): clipped to it there and at every such row";
    }
  }
  auto solve = [&](size_t i) {
    return free_solver ? free_solver->solve(ref.vx[i], ref.vy[i])
                       : solver_for(f_of(i)).solver->solve(ref.vx[i], ref.vy[i]);
  };

  auto warn = [&]() {
    if (!warning.empty()) std::fprintf(stderr, "ubot-controller: warning: %s\n", warning.c_str());
  };
  if (a.bench) {
    warn();
    for (size_t i = 0; i < ref.t.size(); ++i) solve(i);  // build solvers, warm caches
    std::vector<double> us;
    const int reps = std::max<int>(1, static_cast<int>(20000 / ref.t.size()));
    for (int r = 0; r < reps; ++r) {
      for (size_t i = 0; i < ref.t.size(); ++i) {
        const auto t0 = std::chrono::steady_clock::now();
        volatile double sink = solve(i).alpha_rad;
        (void)sink;
        us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
      }
    }
    std::sort(us.begin(), us.end());
    auto pct = [&](double p) { return us[std::min(us.size() - 1, static_cast<size_t>(p * us.size()))]; };
    std::printf("{\"solves\": %zu, \"path\": \"%s\", \"free_f\": %s, \"p50_us\": %.3f, \"p90_us\": %.3f, \"p99_us\": %.3f, \"max_us\": %.3f}\n",
                us.size(), a.path.c_str(), a.free_f ? "true" : "false", pct(0.5), pct(0.9), pct(0.99), us.back());
    return 0;
  }

  const double t_start = now_s();
  std::unique_ptr<ctl::Link> link = a.to_stdout ? ctl::make_stdout_link(now_s, t_start) : ctl::make_firmware_link(a.port, a.baud);
  ctl::CommandLog log(a.log, a.force);  // after the port: a refused port leaves no log behind
  warn();
  try {
    for (size_t i = 0; i < ref.t.size() && !g_stop; ++i) {
      const double t_rel = a.rate_hz > 0 ? static_cast<double>(i) / a.rate_hz : ref.t[i] - ref.t[0];
      sleep_until(t_start + t_rel, i ? link.get() : nullptr);
      if (g_stop) break;
      const auto t0 = std::chrono::steady_clock::now();
      const ubot::SolveResult r = solve(i);
      const double solve_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      if (r.status != ubot::SolveStatus::kOk) {
        throw std::runtime_error(a.reference + ": row " + std::to_string(ref.row[i]) + ": solve failed (" +
                                 ubot::solve_status_name(r.status) + ")");
      }
      link->set_field(r.alpha_rad, model.gamma_rad, r.f_hz, a.amplitude);
      log.row(t_rel, r.alpha_rad, r.f_hz, model.gamma_rad, ref.vx[i], ref.vy[i], solve_us, clipped[i] ? "clipped" : "ok");
    }
  } catch (...) {
    try { link->off(); } catch (...) {}
    throw;
  }
  link->off();
  return g_stop ? 130 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  try {
    return run(ctl::parse_args(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ubot-controller: error: %s\n", e.what());
    return 2;
  }
}
