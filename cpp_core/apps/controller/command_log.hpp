// ubot-controller: the CSV of every command sent (--log).
#pragma once

#include <cstdio>
#include <string>

namespace ctl {

// Appends each row and flushes it; fsync at most once a second, so a crash loses at most
// the last second. An existing file is refused (UsageError) unless `force`.
class CommandLog {
 public:
  // Refuses (UsageError) an existing `path` unless `force`, creating nothing: for checking
  // before any other work. The constructor checks again when it creates the file.
  static void check(const std::string& path, bool force);
  CommandLog(const std::string& path, bool force);
  ~CommandLog();
  CommandLog(const CommandLog&) = delete;
  CommandLog& operator=(const CommandLog&) = delete;
  void row(double t, double alpha, double f, double gamma, double vx, double vy, double solve_us, const char* status);

 private:
  std::FILE* f_ = nullptr;
  double last_sync_ = 0.0;
};

}  // namespace ctl
