// ubot-controller: reads a reference velocity trajectory, solves the heading (and
// optionally the frequency) of eq. 14 for each step with the C++ core, and sends each
// command to the coil firmware (its binary protocol, docs/protocol.md) or prints it as a
// JSON line.  Every command is logged.  The coils are turned off on exit, on SIGINT/SIGTERM
// and on any error; if this process dies, the firmware's command watchdog does it.
//
//   ubot-controller --model M --reference REF.csv (--port DEV [--baud B] | --stdout)
//                   [--rate HZ] [--log OUT.csv] [--f F] [--free-f [--f-min A] [--f-max B]]
//                   [--path exact|fast] [--amplitude A] [--bench]
#include <fcntl.h>
#include <signal.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "ubot/heading_solver.hpp"

#include "cobs.h"
#include "crc16.h"
#include "protocol_defs.h"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

struct Args {
  std::string model, reference, port, log;
  bool to_stdout = false, free_f = false, bench = false;
  int baud = 115200;
  double rate_hz = 0.0, f_hz = 0.0, f_min = -1, f_max = -1, amplitude = 1.0;
  std::string path = "exact";
};

[[noreturn]] void usage_error(const std::string& msg) {
  throw std::runtime_error(msg + " (see ubot-controller --help)");
}

const char* kHelp =
    "usage: ubot-controller --model M --reference REF.csv (--port DEV [--baud B] | --stdout)\n"
    "                       [--rate HZ] [--log OUT.csv] [--f F] [--free-f [--f-min A] [--f-max B]]\n"
    "                       [--path exact|fast] [--amplitude A] [--bench]\n\n"
    "Solve eq. 14 for each row of REF.csv (t s, vx_des, vy_des µm/s[, f Hz]) and send the\n"
    "field command to the coil firmware (--port) or print it as JSON lines (--stdout).\n"
    "  --rate HZ     pace the steps at HZ (default: the reference's own times)\n"
    "  --log OUT     CSV of every command sent (flushed per row, fsync each second)\n"
    "  --f F         rolling frequency, Hz (default: the reference's f column, else the model's)\n"
    "  --free-f      solve (alpha, f) jointly in [f-min, f-max] (model with f as input)\n"
    "  --path P      exact GP sums (default) or the Fourier fast path\n"
    "  --amplitude A field amplitude, 0..1 of full scale (default 1)\n"
    "  --bench       time the solves only (no port), print latency percentiles\n";

double parse_number(const std::string& s, const std::string& what) {
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(v)) usage_error(what + ": not a finite number ('" + s + "')");
  return v;
}

Args parse_args(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string k = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) usage_error(k + " needs a value");
      return argv[++i];
    };
    if (k == "-h" || k == "--help") {
      std::fputs(kHelp, stdout);
      std::exit(0);
    } else if (k == "--model") a.model = val();
    else if (k == "--reference") a.reference = val();
    else if (k == "--port") a.port = val();
    else if (k == "--baud") a.baud = static_cast<int>(parse_number(val(), "--baud"));
    else if (k == "--stdout") a.to_stdout = true;
    else if (k == "--rate") a.rate_hz = parse_number(val(), "--rate");
    else if (k == "--log") a.log = val();
    else if (k == "--f") a.f_hz = parse_number(val(), "--f");
    else if (k == "--free-f") a.free_f = true;
    else if (k == "--f-min") a.f_min = parse_number(val(), "--f-min");
    else if (k == "--f-max") a.f_max = parse_number(val(), "--f-max");
    else if (k == "--path") a.path = val();
    else if (k == "--amplitude") a.amplitude = parse_number(val(), "--amplitude");
    else if (k == "--bench") a.bench = true;
    else usage_error("unknown option " + k);
  }
  if (a.model.empty() || a.reference.empty()) usage_error("--model and --reference are required");
  if (!a.bench && (a.to_stdout == !a.port.empty())) usage_error("give exactly one of --port DEV or --stdout");
  if (a.path != "exact" && a.path != "fast") usage_error("--path must be exact or fast");
  if (!(a.amplitude >= 0 && a.amplitude <= 1)) usage_error("--amplitude must be in [0, 1]");
  if (a.rate_hz < 0) usage_error("--rate must be positive");
  return a;
}

struct Reference {
  std::vector<double> t, vx, vy, f;
  bool has_f = false;
};

Reference read_reference(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open reference");
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(path + ": row 1: empty file, expected t,vx_des,vy_des[,f]");
  std::vector<std::string> head;
  {
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) {
      c.erase(std::remove_if(c.begin(), c.end(), [](char ch) { return ch == '\r' || ch == ' '; }), c.end());
      head.push_back(c);
    }
  }
  auto col = [&](const char* name) -> int {
    auto it = std::find(head.begin(), head.end(), name);
    return it == head.end() ? -1 : static_cast<int>(it - head.begin());
  };
  const int ct = col("t"), cx = col("vx_des"), cy = col("vy_des"), cf = col("f");
  if (ct < 0 || cx < 0 || cy < 0) throw std::runtime_error(path + ": row 1: missing column(s): need t,vx_des,vy_des");
  Reference r;
  r.has_f = cf >= 0;
  int row = 1;
  while (std::getline(in, line)) {
    ++row;
    if (line.empty() || line == "\r") continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    if (cells.size() != head.size()) {
      throw std::runtime_error(path + ": row " + std::to_string(row) + ": has " + std::to_string(cells.size()) +
                               " fields, header has " + std::to_string(head.size()));
    }
    auto num = [&](int i, const char* name) {
      std::string s = cells[static_cast<size_t>(i)];
      s.erase(std::remove_if(s.begin(), s.end(), [](char ch) { return ch == '\r' || ch == ' '; }), s.end());
      char* end = nullptr;
      const double v = std::strtod(s.c_str(), &end);
      if (s.empty() || *end != '\0' || !std::isfinite(v)) {
        throw std::runtime_error(path + ": row " + std::to_string(row) + ": column '" + name + "' is not a finite number ('" + s + "')");
      }
      return v;
    };
    r.t.push_back(num(ct, "t"));
    r.vx.push_back(num(cx, "vx_des"));
    r.vy.push_back(num(cy, "vy_des"));
    if (r.has_f) {
      r.f.push_back(num(cf, "f"));
      if (!(r.f.back() > 0)) throw std::runtime_error(path + ": row " + std::to_string(row) + ": column 'f' must be > 0 Hz");
    }
    if (r.t.size() > 1 && !(r.t.back() > r.t[r.t.size() - 2])) {
      throw std::runtime_error(path + ": row " + std::to_string(row) + ": time does not increase");
    }
  }
  if (r.t.empty()) throw std::runtime_error(path + ": no data rows");
  return r;
}

// The firmware link: SET_FIELD / OFF frames, one reply each.
class Link {
 public:
  virtual ~Link() = default;
  virtual void set_field(double alpha, double gamma, double f, double amplitude) = 0;
  virtual void off() = 0;
};

class StdoutLink : public Link {
 public:
  explicit StdoutLink(double t0) : t0_(t0) {}
  double now_t = 0;
  void set_field(double alpha, double gamma, double f, double amplitude) override {
    std::printf("{\"t\": %.6f, \"cmd\": \"set_field\", \"alpha_rad\": %.9f, \"gamma_rad\": %.9f, \"f_hz\": %.6f, \"amplitude\": %.6f}\n",
                now_t - t0_, alpha, gamma, f, amplitude);
    std::fflush(stdout);
  }
  void off() override {
    std::printf("{\"cmd\": \"off\"}\n");
    std::fflush(stdout);
  }

 private:
  double t0_;
};

speed_t baud_constant(int baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 500000: return B500000;
    case 1000000: return B1000000;
    default: throw std::runtime_error("--baud " + std::to_string(baud) + ": unsupported rate");
  }
}

class SerialLink : public Link {
 public:
  SerialLink(const std::string& dev, int baud) : dev_(dev) {
    fd_ = ::open(dev.c_str(), O_RDWR | O_NOCTTY);
    if (fd_ < 0) throw std::runtime_error(dev + ": cannot open serial port (" + std::strerror(errno) + ")");
    termios tio{};
    if (tcgetattr(fd_, &tio) == 0) {
      cfmakeraw(&tio);
      cfsetispeed(&tio, baud_constant(baud));
      cfsetospeed(&tio, baud_constant(baud));
      tio.c_cc[VMIN] = 0;
      tio.c_cc[VTIME] = 0;
      tcsetattr(fd_, TCSANOW, &tio);
    }
  }
  ~SerialLink() override {
    if (fd_ >= 0) ::close(fd_);
  }
  void set_field(double alpha, double gamma, double f, double amplitude) override {
    uint8_t p[UBOT_MSG_SET_FIELD_BYTES];
    put_i32(p, static_cast<int32_t>(std::lround(wrap(alpha) * 1e6)));
    put_i32(p + 4, static_cast<int32_t>(std::lround(wrap(gamma) * 1e6)));
    put_i32(p + 8, static_cast<int32_t>(std::lround(f * 1e3)));
    const long amp = std::lround(amplitude * 32768.0);
    p[12] = static_cast<uint8_t>(amp & 0xff);
    p[13] = static_cast<uint8_t>((amp >> 8) & 0xff);
    request(UBOT_MSG_SET_FIELD, p, sizeof p);
  }
  void off() override { request(UBOT_MSG_OFF, nullptr, 0); }

 private:
  std::string dev_;
  int fd_ = -1;
  uint8_t seq_ = 0;

  static double wrap(double a) { return std::remainder(a, 2 * M_PI); }
  static void put_i32(uint8_t* p, int32_t v) {
    const uint32_t u = static_cast<uint32_t>(v);
    for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>((u >> (8 * i)) & 0xff);
  }

  void request(uint8_t type, const uint8_t* payload, uint8_t n) {
    for (int attempt = 0; attempt < 3; ++attempt) {
      const uint8_t seq = ++seq_;
      uint8_t raw[UBOT_FRAME_MAX], enc[UBOT_FRAME_ENCODED_MAX + 1];
      raw[0] = type;
      raw[1] = seq;
      if (n) std::memcpy(raw + 2, payload, n);
      const uint16_t crc = crc16_compute(raw, static_cast<uint8_t>(2 + n));
      raw[2 + n] = static_cast<uint8_t>(crc & 0xff);
      raw[3 + n] = static_cast<uint8_t>(crc >> 8);
      const uint8_t len = cobs_encode(raw, static_cast<uint8_t>(4 + n), enc);
      enc[len] = UBOT_FRAME_DELIMITER;
      if (::write(fd_, enc, len + 1u) != static_cast<ssize_t>(len + 1u)) {
        throw std::runtime_error(dev_ + ": write failed (" + std::strerror(errno) + ")");
      }
      int err = 0;
      if (read_reply(type, seq, err)) return;
      if (err == UBOT_ERR_RANGE || err == UBOT_ERR_BAD_LENGTH || err == UBOT_ERR_UNKNOWN_MSG) {
        throw std::runtime_error(dev_ + ": firmware refused the command (error code " + std::to_string(err) + ")");
      }
    }
    throw std::runtime_error(dev_ + ": no valid reply from the firmware after 3 tries");
  }

  // True on ACK for (type, seq); false on timeout or a retryable NAK (err set).
  bool read_reply(uint8_t type, uint8_t seq, int& err) {
    uint8_t buf[UBOT_FRAME_ENCODED_MAX + 8];
    size_t n = 0;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
    while (std::chrono::steady_clock::now() < deadline) {
      uint8_t b;
      const ssize_t got = ::read(fd_, &b, 1);
      if (got <= 0) {
        usleep(100);
        continue;
      }
      if (b != UBOT_FRAME_DELIMITER) {
        if (n < sizeof buf) buf[n++] = b;
        continue;
      }
      uint8_t dec[sizeof buf];
      const int16_t m = n ? cobs_decode(buf, static_cast<uint8_t>(std::min<size_t>(n, 255)), dec) : -1;
      n = 0;
      if (m < 4) continue;
      const uint16_t crc = static_cast<uint16_t>(dec[m - 2] | (dec[m - 1] << 8));
      if (crc16_compute(dec, static_cast<uint8_t>(m - 2)) != crc || dec[1] != seq) continue;
      if (dec[0] == UBOT_REPLY_ACK && m >= 2 + UBOT_ACK_HEADER_BYTES + 2 && dec[2] == type) return true;
      if (dec[0] == UBOT_REPLY_NAK && m >= 2 + UBOT_NAK_BYTES + 2) {
        err = dec[3];
        return false;
      }
    }
    return false;
  }
};

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Appends each row and flushes it; fsync at most once a second, so a crash loses at most
// the last second.
class CommandLog {
 public:
  explicit CommandLog(const std::string& path) {
    if (path.empty()) return;
    f_ = std::fopen(path.c_str(), "w");
    if (!f_) throw std::runtime_error(path + ": cannot write log (" + std::strerror(errno) + ")");
    std::fputs("t,alpha,f,gamma,phase,vx_des,vy_des,solve_us,status\n", f_);
  }
  ~CommandLog() {
    if (f_) {
      std::fflush(f_);
      fsync(fileno(f_));
      std::fclose(f_);
    }
  }
  void row(double t, double alpha, double f, double gamma, double vx, double vy, double solve_us, const char* status) {
    if (!f_) return;
    std::fprintf(f_, "%.6f,%.9f,%.6f,%.9f,run,%.6f,%.6f,%.3f,%s\n", t, alpha, f, gamma, vx, vy, solve_us, status);
    std::fflush(f_);
    const double now = now_s();
    if (now - last_sync_ >= 1.0) {
      fsync(fileno(f_));
      last_sync_ = now;
    }
  }

 private:
  std::FILE* f_ = nullptr;
  double last_sync_ = 0.0;
};

void sleep_until(double t_abs) {
  for (;;) {
    const double dt = t_abs - now_s();
    if (dt <= 0 || g_stop) return;
    timespec ts{static_cast<time_t>(dt), static_cast<long>((dt - std::floor(dt)) * 1e9)};
    nanosleep(&ts, nullptr);
  }
}

int run(const Args& a) {
  ubot::MismatchModel model = ubot::load_model_file(a.model);
  const Reference ref = read_reference(a.reference);
  const auto path = a.path == "fast" ? ubot::HeadingSolver::Path::kFast : ubot::HeadingSolver::Path::kExact;
  std::unique_ptr<ubot::FreeFrequencySolver> free_solver;
  if (a.free_f) {
    const double lo = a.f_min >= 0 ? a.f_min : model.f_train_min_hz, hi = a.f_max >= 0 ? a.f_max : model.f_train_max_hz;
    free_solver = std::make_unique<ubot::FreeFrequencySolver>(model, lo, hi);
  }
  std::vector<std::unique_ptr<ubot::HeadingSolver>> solvers;  // one per distinct f
  auto solver_for = [&](double f) -> const ubot::HeadingSolver& {
    for (auto& s : solvers) {
      if (s->f_hz() == f) return *s;
    }
    solvers.push_back(std::make_unique<ubot::HeadingSolver>(model, f, 0.0, path));
    return *solvers.back();
  };
  auto f_of = [&](size_t i) { return a.f_hz > 0 ? a.f_hz : (ref.has_f ? ref.f[i] : model.f_fixed_hz()); };
  auto solve = [&](size_t i) {
    return free_solver ? free_solver->solve(ref.vx[i], ref.vy[i]) : solver_for(f_of(i)).solve(ref.vx[i], ref.vy[i]);
  };

  if (a.bench) {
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

  std::unique_ptr<Link> link;
  StdoutLink* out = nullptr;
  const double t_start = now_s();
  if (a.to_stdout) {
    auto s = std::make_unique<StdoutLink>(t_start);
    out = s.get();
    link = std::move(s);
  } else {
    link = std::make_unique<SerialLink>(a.port, a.baud);
  }
  CommandLog log(a.log);
  int rc = 0;
  try {
    for (size_t i = 0; i < ref.t.size() && !g_stop; ++i) {
      const double t_rel = a.rate_hz > 0 ? static_cast<double>(i) / a.rate_hz : ref.t[i] - ref.t[0];
      sleep_until(t_start + t_rel);
      if (g_stop) break;
      const auto t0 = std::chrono::steady_clock::now();
      const ubot::SolveResult r = solve(i);
      const double solve_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
      if (r.status != ubot::SolveStatus::kOk) throw std::runtime_error(a.reference + ": step " + std::to_string(i) + ": solve failed (" + ubot::solve_status_name(r.status) + ")");
      if (out) out->now_t = now_s();
      link->set_field(r.alpha_rad, model.gamma_rad, r.f_hz, a.amplitude);
      log.row(t_rel, r.alpha_rad, r.f_hz, model.gamma_rad, ref.vx[i], ref.vy[i], solve_us, "ok");
    }
  } catch (...) {
    try { link->off(); } catch (...) {}
    throw;
  }
  if (g_stop) rc = 130;
  link->off();
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  struct sigaction sa{};
  sa.sa_handler = on_signal;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  try {
    return run(parse_args(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ubot-controller: error: %s\n", e.what());
    return 2;
  }
}
