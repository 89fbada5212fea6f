// ubot-controller: see link.hpp.
#include "link.hpp"

#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <sstream>
#include <stdexcept>

#include "args.hpp"
#include "bytes.h"
#include "frame.h"
#include "protocol_defs.h"

namespace ctl {

namespace {

using Clock = std::chrono::steady_clock;

class StdoutLink : public Link {
 public:
  StdoutLink(double (*now_s)(), double t0) : now_s_(now_s), t0_(t0) {}
  void set_field(double alpha, double gamma, double f, double amplitude) override {
    std::printf("{\"t\": %.6f, \"cmd\": \"set_field\", \"alpha_rad\": %.9f, \"gamma_rad\": %.9f, \"f_hz\": %.6f, \"amplitude\": %.6f}\n",
                now_s_() - t0_, alpha, gamma, f, amplitude);
    std::fflush(stdout);
  }
  void off() override {
    std::printf("{\"cmd\": \"off\"}\n");
    std::fflush(stdout);
  }

 private:
  double (*now_s_)();
  double t0_;
};

const char* error_name(int code) {
  switch (code) {
#define UBOT_X_ERR_NAME(name, c, transport) case c: return #name;
    UBOT_ERROR_TABLE(UBOT_X_ERR_NAME)
#undef UBOT_X_ERR_NAME
    default: return "unknown error";
  }
}

const char* request_name(int code) {
  switch (code) {
#define UBOT_X_REQ_NAME(name, c, layout, size, body, fields) case c: return #name;
    UBOT_REQUEST_TABLE(UBOT_X_REQ_NAME)
#undef UBOT_X_REQ_NAME
    default: return "request";
  }
}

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
    default: throw UsageError("--baud " + std::to_string(baud) + ": unsupported rate");
  }
}

// "socket://HOST:PORT[?logging=LEVEL]" (pyserial's form; logging is pyserial's own and is
// ignored here) -> host, port; false if not that scheme.
bool socket_url(const std::string& url, std::string& host, std::string& port) {
  const std::string scheme = "socket://";
  if (url.compare(0, scheme.size(), scheme) != 0) return false;
  std::string rest = url.substr(scheme.size());
  const size_t q = rest.find('?');
  if (q != std::string::npos) {
    const std::string opts = rest.substr(q + 1);
    rest.erase(q);
    std::stringstream ss(opts);
    std::string opt;
    while (std::getline(ss, opt, '&')) {
      if (opt.compare(0, 8, "logging=") != 0) {
        throw UsageError("--port " + url + ": unknown socket:// option '" + opt + "' (pyserial knows logging=)");
      }
    }
  }
  const size_t colon = rest.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == rest.size()) {
    throw UsageError("--port " + url + ": want socket://HOST:PORT");
  }
  host = rest.substr(0, colon);
  port = rest.substr(colon + 1);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  return true;
}

int open_socket(const std::string& url, const std::string& host, const std::string& port) {
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  if (int e = getaddrinfo(host.c_str(), port.c_str(), &hints, &res)) {
    throw std::runtime_error(url + ": cannot resolve (" + gai_strerror(e) + ")");
  }
  int fd = -1;
  std::string why = "no address";
  for (addrinfo* ai = res; ai && fd < 0; ai = ai->ai_next) {
    fd = ::socket(ai->ai_family, ai->ai_socktype | SOCK_NONBLOCK, ai->ai_protocol);
    if (fd < 0) continue;
    if (::connect(fd, ai->ai_addr, ai->ai_addrlen) == 0) break;
    if (errno == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      int err = 0;
      socklen_t len = sizeof err;
      if (::poll(&p, 1, 3000) == 1 && getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) == 0 && err == 0) break;
      why = err ? std::strerror(err) : "connect timed out";
    } else {
      why = std::strerror(errno);
    }
    ::close(fd);
    fd = -1;
  }
  freeaddrinfo(res);
  if (fd < 0) throw std::runtime_error(url + ": cannot connect (" + why + ")");
  const int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return fd;
}

// The firmware protocol over a file descriptor (serial device, pty, TCP socket).
class FirmwareLink : public Link {
 public:
  FirmwareLink(std::string name, int fd) : name_(std::move(name)), fd_(fd) { frame_decoder_init(&rx_); }
  ~FirmwareLink() override { ::close(fd_); }

  void set_field(double alpha, double gamma, double f, double amplitude) override {
    uint8_t p[UBOT_MSG_SET_FIELD_BYTES];
    uint8_t* q = p;
    q = bytes_put_u32(q, static_cast<uint32_t>(scaled(std::remainder(alpha, 2 * M_PI), UBOT_URAD_PER_RAD)));
    q = bytes_put_u32(q, static_cast<uint32_t>(scaled(gamma, UBOT_URAD_PER_RAD)));
    q = bytes_put_u32(q, static_cast<uint32_t>(scaled(f, UBOT_MHZ_PER_HZ)));
    bytes_put_u16(q, static_cast<uint16_t>(std::lround(std::min(amplitude, 1.0) * UBOT_Q15_ONE)));
    request(UBOT_MSG_SET_FIELD, p, sizeof p);
  }
  void off() override { request(UBOT_MSG_OFF, nullptr, 0); }
  void keepalive() override {
    if (Clock::now() - last_request_ > std::chrono::milliseconds(kKeepaliveMs)) request(UBOT_MSG_PING, nullptr, 0);
  }

 private:
  static constexpr int kTimeoutMs = 500, kAttempts = 3;
  // Well inside the firmware's shortest command watchdog that hosts leave at its default.
  static constexpr int kKeepaliveMs = 100;
  std::string name_;
  int fd_;
  uint8_t seq_ = 0;
  frame_decoder_t rx_;
  Clock::time_point last_request_ = Clock::now();

  int32_t scaled(double v, double scale) const {
    const double s = std::round(v * scale);
    if (!(std::fabs(s) <= 2147483647.0)) throw std::runtime_error(name_ + ": value out of the wire's range");
    return static_cast<int32_t>(s);
  }

  void write_all(const uint8_t* p, size_t n) {
    const auto deadline = Clock::now() + std::chrono::milliseconds(kTimeoutMs);
    while (n) {
      const ssize_t w = ::write(fd_, p, n);
      if (w > 0) {
        p += w;
        n -= static_cast<size_t>(w);
        continue;
      }
      if (w < 0 && errno != EAGAIN && errno != EINTR) {
        throw std::runtime_error(name_ + ": write failed (" + std::strerror(errno) + ")");
      }
      if (Clock::now() > deadline) throw std::runtime_error(name_ + ": write timed out");
      pollfd pf{fd_, POLLOUT, 0};
      ::poll(&pf, 1, 10);
    }
  }

  void request(uint8_t type, const uint8_t* payload, uint8_t n) {
    std::string last = "no reply";
    for (int attempt = 0; attempt < kAttempts; ++attempt) {
      const uint8_t seq = ++seq_;
      uint8_t wire[1 + FRAME_WIRE_MAX];
      wire[0] = UBOT_FRAME_DELIMITER;  // ends any partial frame left on the line
      const uint8_t m = frame_encode(type, seq, payload, n, wire + 1);
      write_all(wire, 1u + m);
      last_request_ = Clock::now();
      const int err = await_reply(type, seq);
      if (err == UBOT_ERR_NONE) return;
      if (err > 0 && !ubot_error_is_transport(static_cast<uint8_t>(err))) {
        throw std::runtime_error(name_ + ": the firmware refused " + request_name(type) + " (" + error_name(err) + ")");
      }
      last = err > 0 ? std::string("damaged frame (") + error_name(err) + ")" : "timeout";
    }
    throw std::runtime_error(name_ + ": no valid reply from the firmware after " + std::to_string(kAttempts) +
                             " tries (" + last + ")");
  }

  // UBOT_ERR_NONE on the ACK for (type, seq), the NAK's error code for it, -1 on timeout.
  // Replies to other sequence numbers are ignored.
  int await_reply(uint8_t type, uint8_t seq) {
    const auto deadline = Clock::now() + std::chrono::milliseconds(kTimeoutMs);
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) return -1;
      pollfd pf{fd_, POLLIN, 0};
      if (::poll(&pf, 1, static_cast<int>(left)) <= 0) continue;
      uint8_t buf[256];
      const ssize_t got = ::read(fd_, buf, sizeof buf);
      if (got == 0) throw std::runtime_error(name_ + ": the port closed");
      if (got < 0) {
        if (errno == EAGAIN || errno == EINTR) continue;
        throw std::runtime_error(name_ + ": read failed (" + std::strerror(errno) + ")");
      }
      for (ssize_t i = 0; i < got; ++i) {
        frame_t f;
        if (frame_decoder_feed(&rx_, buf[i], &f) != UBOT_ERR_NONE || f.seq != seq) continue;
        if (f.type == UBOT_REPLY_ACK && f.n >= UBOT_ACK_HEADER_BYTES && f.payload[0] == type) return UBOT_ERR_NONE;
        if (f.type == UBOT_REPLY_NAK && f.n == UBOT_NAK_BYTES) return f.payload[1];
      }
    }
  }
};

}  // namespace

std::unique_ptr<Link> make_stdout_link(double (*now_s)(), double t0) {
  return std::unique_ptr<Link>(new StdoutLink(now_s, t0));
}

void check_port(const std::string& port) {
  std::string host, service;
  if (socket_url(port, host, service)) return;
  const size_t sep = port.find("://");
  if (sep != std::string::npos) {
    throw UsageError("--port " + port + ": the pyserial URL scheme '" + port.substr(0, sep) +
                     "' is not supported here (use a device path or socket://HOST:PORT)");
  }
  struct stat st{};
  if (::stat(port.c_str(), &st) != 0) throw UsageError("--port " + port + ": " + std::strerror(errno));
  if (!S_ISCHR(st.st_mode)) throw UsageError("--port " + port + ": not a serial device or pty (refused, nothing written)");
}

std::unique_ptr<Link> make_firmware_link(const std::string& port, int baud) {
  check_port(port);
  std::string host, service;
  if (socket_url(port, host, service)) {
    return std::unique_ptr<Link>(new FirmwareLink(port, open_socket(port, host, service)));
  }
  const speed_t speed = baud_constant(baud ? baud : UBOT_BAUD);
  const int fd = ::open(port.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(port + ": cannot open serial port (" + std::strerror(errno) + ")");
  struct stat st{};
  if (::fstat(fd, &st) != 0 || !S_ISCHR(st.st_mode)) {  // replaced since check_port
    ::close(fd);
    throw UsageError("--port " + port + ": not a serial device or pty (refused, nothing written)");
  }
  termios tio{};
  if (tcgetattr(fd, &tio) == 0) {
    cfmakeraw(&tio);
    cfsetispeed(&tio, speed);
    cfsetospeed(&tio, speed);
    tio.c_cflag |= CLOCAL | CREAD;
    tio.c_cc[VMIN] = 0;
    tio.c_cc[VTIME] = 0;
    tcsetattr(fd, TCSANOW, &tio);
  }
  return std::unique_ptr<Link>(new FirmwareLink(port, fd));
}

}  // namespace ctl
