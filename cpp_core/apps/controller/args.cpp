// ubot-controller: see args.hpp.
#include "args.hpp"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "protocol_defs.h"

#ifndef UBOT_VERSION
#define UBOT_VERSION "unknown"
#endif
#ifndef UBOT_GIT_COMMIT
#define UBOT_GIT_COMMIT "unknown"
#endif

namespace ctl {

const char* const kHelp =
    "usage: ubot-controller --model M --reference REF.csv (--port PORT [--baud B] | --stdout)\n"
    "                       [--rate HZ] [--log OUT.csv [--force]] [--f F] [--free-f [--f-min A] [--f-max B]]\n"
    "                       [--kappa K] [--path exact|fast] [--amplitude A] [--bench] [--version]\n\n"
    "Solve eq. 14 for each row of REF.csv (t s, vx_des, vy_des um/s[, f Hz]) and send the\n"
    "field command to the coil firmware (--port) or print it as JSON lines (--stdout).\n"
    "  --port PORT   a serial device or pty (/dev/ttyACM0, /dev/pts/3) or socket://HOST:PORT\n"
    "  --baud B      line rate of a serial device (default: the firmware's, 115200)\n"
    "  --rate HZ     pace the steps at HZ (default: the reference's own times)\n"
    "  --log OUT     CSV of every command sent (flushed per row, fsync each second);\n"
    "                an existing OUT is refused unless --force\n"
    "  --f F         rolling frequency, Hz (default: the reference's f column, else the model's)\n"
    "  --free-f      solve (alpha, f) jointly in [f-min, f-max] (model with f as input)\n"
    "  --kappa K     weight of the model's variance (um/s)^2 against the velocity error^2\n"
    "                (eq. 14's kappa; default 0, the paper's)\n"
    "  --path P      exact GP sums (default) or the Fourier fast path\n"
    "  --amplitude A field amplitude, 0..1 of full scale (default 1)\n"
    "  --bench       time the solves only (no port), print latency percentiles\n"
    "A desired speed the model cannot reach is clipped to the fastest it can (one warning).\n";

bool parse_decimal(const std::string& s, double* out) {
  if (s.empty() || s.find_first_not_of("0123456789+-.eE") != std::string::npos) return false;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (*end != '\0' || !std::isfinite(v)) return false;
  *out = v;
  return true;
}

namespace {

std::string show(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

double parse_number(const std::string& s, const std::string& what) {
  double v = 0;
  if (!parse_decimal(s, &v)) throw UsageError(what + ": not a finite number ('" + s + "')");
  return v;
}

double positive(const std::string& s, const std::string& what, const char* unit) {
  const double v = parse_number(s, what);
  if (!(v > 0)) throw UsageError(what + ": must be > 0 " + unit + " (got " + s + ")");
  return v;
}

}  // namespace

Args parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) throw UsageError(k + " needs a value");
      return argv[++i];
    };
    if (k == "-h" || k == "--help") {
      std::fputs(kHelp, stdout);
      std::exit(0);
    } else if (k == "--version") {
      std::printf("ubot-controller %s (commit %s, protocol %d)\n", UBOT_VERSION, UBOT_GIT_COMMIT, UBOT_PROTOCOL_VERSION);
      std::exit(0);
    } else if (k == "--model") a.model = val();
    else if (k == "--reference") a.reference = val();
    else if (k == "--port") a.port = val();
    else if (k == "--baud") {
      const std::string s = val();
      const double b = positive(s, "--baud", "baud");
      if (b != std::floor(b) || b > 4e6) throw UsageError("--baud: not a line rate (got " + s + ")");
      a.baud = static_cast<int>(b);
    } else if (k == "--stdout") a.to_stdout = true;
    else if (k == "--rate") a.rate_hz = positive(val(), "--rate", "Hz");
    else if (k == "--log") a.log = val();
    else if (k == "--force") a.force = true;
    else if (k == "--f") a.f_hz = positive(val(), "--f", "Hz");
    else if (k == "--free-f") a.free_f = true;
    else if (k == "--f-min") a.f_min = positive(val(), "--f-min", "Hz");
    else if (k == "--f-max") a.f_max = positive(val(), "--f-max", "Hz");
    else if (k == "--path") a.path = val();
    else if (k == "--kappa") {
      const std::string s = val();
      a.kappa = parse_number(s, "--kappa");
      if (a.kappa < 0) throw UsageError("--kappa: must be >= 0 (got " + s + ")");
    }
    else if (k == "--amplitude") a.amplitude = parse_number(val(), "--amplitude");
    else if (k == "--bench") a.bench = true;
    else throw UsageError("unknown option " + k + " (see ubot-controller --help)");
  }
  if (a.model.empty() || a.reference.empty()) throw UsageError("--model and --reference are required");
  if (!a.bench && (a.to_stdout == !a.port.empty())) throw UsageError("give exactly one of --port DEV or --stdout");
  if (a.path != "exact" && a.path != "fast") throw UsageError("--path must be exact or fast (got " + a.path + ")");
  if (!(a.amplitude >= 0 && a.amplitude <= 1)) throw UsageError("--amplitude: must be in [0, 1] (got " + show(a.amplitude) + ")");
  if (a.f_hz * UBOT_MHZ_PER_HZ > UBOT_F_MAX_ABS_MHZ) {
    throw UsageError("--f: " + show(a.f_hz) + " Hz is above the firmware's ceiling of " +
                     show(UBOT_F_MAX_ABS_MHZ / double(UBOT_MHZ_PER_HZ)) + " Hz");
  }
  if (a.f_min > 0 && a.f_max > 0 && !(a.f_min < a.f_max)) {
    throw UsageError("--f-min " + show(a.f_min) + " must be below --f-max " + show(a.f_max));
  }
  if ((a.f_min > 0 || a.f_max > 0) && !a.free_f) throw UsageError("--f-min/--f-max need --free-f");
  if (a.force && a.log.empty()) throw UsageError("--force only applies to --log");
  return a;
}

}  // namespace ctl
