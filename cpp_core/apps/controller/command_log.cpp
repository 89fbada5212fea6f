// ubot-controller: see command_log.hpp.
#include "command_log.hpp"

#include <errno.h>
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <stdexcept>

#include "args.hpp"

namespace ctl {

namespace {
double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

void CommandLog::check(const std::string& path, bool force) {
  if (!path.empty() && !force && ::access(path.c_str(), F_OK) == 0) {
    throw UsageError("--log " + path + ": exists (give --force to replace it)");
  }
}

CommandLog::CommandLog(const std::string& path, bool force) {
  if (path.empty()) return;
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC | (force ? O_TRUNC : O_EXCL), 0644);
  if (fd < 0 && errno == EEXIST) throw UsageError("--log " + path + ": exists (give --force to replace it)");
  if (fd < 0) throw std::runtime_error(path + ": cannot write log (" + std::strerror(errno) + ")");
  f_ = fdopen(fd, "w");
  if (!f_) {
    ::close(fd);
    throw std::runtime_error(path + ": cannot write log (" + std::strerror(errno) + ")");
  }
  std::fputs("t,alpha,f,gamma,phase,vx_des,vy_des,solve_us,status\n", f_);
}

CommandLog::~CommandLog() {
  if (f_) {
    std::fflush(f_);
    fsync(fileno(f_));
    std::fclose(f_);
  }
}

void CommandLog::row(double t, double alpha, double f, double gamma, double vx, double vy, double solve_us,
                     const char* status) {
  if (!f_) return;
  std::fprintf(f_, "%.6f,%.9f,%.6f,%.9f,run,%.6f,%.6f,%.3f,%s\n", t, alpha, f, gamma, vx, vy, solve_us, status);
  std::fflush(f_);
  const double now = now_s();
  if (now - last_sync_ >= 1.0) {
    fsync(fileno(f_));
    last_sync_ = now;
  }
}

}  // namespace ctl
