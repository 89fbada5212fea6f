// ubot-controller: command line (parsing and validation: one line naming the
// option and the problem, exit status 2).
#pragma once

#include <stdexcept>
#include <string>

namespace ctl {

// A user error: reported as one line "ubot-controller: error: <what>", exit status 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Args {
  std::string model, reference, port, log;
  bool to_stdout = false, free_f = false, bench = false, force = false;
  int baud = 0;                // 0: the firmware's UBOT_BAUD
  double rate_hz = 0.0;        // 0: the reference's own times
  double f_hz = 0.0;           // 0: the reference's f column, else the model's
  double f_min = 0.0, f_max = 0.0;  // 0: the model's training range
  double amplitude = 1.0;
  double kappa = 0.0;          // eq. 14's weight of the model's variance
  std::string path = "exact";
};

// A finite decimal number, the whole of s (as Python's float() reads a CSV cell, so no
// hexadecimal, no "inf"/"nan", no surrounding text); false otherwise.
bool parse_decimal(const std::string& s, double* out);

extern const char* const kHelp;
// Parses and checks argv; --help and --version print and exit 0.
Args parse_args(int argc, char** argv);

}  // namespace ctl
