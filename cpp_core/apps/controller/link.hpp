// ubot-controller: where the commands go. The firmware link speaks the protocol of
// docs/protocol.md through the ubot_wire library (firmware/ubot_fw/src/wire): one request, one
// reply, retries on damaged frames and timeouts, replies to other seqs ignored.
#pragma once

#include <memory>
#include <string>

namespace ctl {

class Link {
 public:
  virtual ~Link() = default;
  virtual void set_field(double alpha_rad, double gamma_rad, double f_hz, double amplitude) = 0;
  virtual void off() = 0;
  // Called while waiting for the next step: keeps the firmware's command watchdog fed.
  virtual void keepalive() {}
};

// JSON lines on stdout; `now_s` gives the time printed with each command.
std::unique_ptr<Link> make_stdout_link(double (*now_s)(), double t0);

// Checks a --port value without opening or writing anything: a device path must name a
// character device (serial port, pty); socket://HOST:PORT is taken; other pyserial URL
// schemes are refused. Throws UsageError naming the port and the problem.
void check_port(const std::string& port);
// Opens the port (check_port first) for the firmware protocol.
std::unique_ptr<Link> make_firmware_link(const std::string& port, int baud);

}  // namespace ctl
