// FCD emulator: the firmware core on the host, serving the real protocol on a
// pseudo-terminal.
//
//   fcd_emulator [--hil] [--link PATH] [--ctl PATH] [--seed N] [--noise N]
//                [--distance M] [--dist-amp M] [--dist-period S] [--speed X]
//
// Standalone: the plant model owns the rope and the device clock follows the
// wall clock times --speed. HIL: an external simulator owns the rope and the
// clock; it steps the emulator in lockstep over the control socket.
//
// Control socket (Unix stream, one client, text lines):
//   x <tension_N> <dt_s>  -> "<reel_m> <t_us>"   HIL: advance dt at this tension
//   estop <0|1>           -> "ok"                 press / release the e-stop
//   plant                 -> "<t_us> <tension_N> <reel_m> <distance_m>"
// On start it prints "pty <slave>", "ctl <path>" (if any) and "ready".
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <termios.h>
#include <unistd.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "rig.h"

namespace {

volatile sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

struct Options {
  bool hil = false;
  std::string link, ctl;
  uint32_t seed = 0;
  double speed = 1.0;
  fcd::PlantParams plant;
};

[[noreturn]] void usage(const char* why) {
  std::fprintf(stderr, "fcd_emulator: %s\n", why);
  std::fprintf(stderr,
               "usage: fcd_emulator [--hil] [--link PATH] [--ctl PATH] [--seed N] [--noise N]\n"
               "                    [--distance M] [--dist-amp M] [--dist-period S] [--speed X]\n");
  std::exit(2);
}

double number(const char* flag, const char* text) {
  char* end = nullptr;
  double v = std::strtod(text, &end);
  if (end == text || *end != '\0') usage((std::string("bad number for ") + flag).c_str());
  return v;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a == "--hil") { o.hil = true; continue; }
    if (i + 1 >= argc) usage(("missing value for " + a).c_str());
    const char* v = argv[++i];
    if (a == "--link") o.link = v;
    else if (a == "--ctl") o.ctl = v;
    else if (a == "--seed") o.seed = static_cast<uint32_t>(number("--seed", v));
    else if (a == "--noise") o.plant.noise = number("--noise", v);
    else if (a == "--distance") o.plant.distance = number("--distance", v);
    else if (a == "--dist-amp") o.plant.dist_amp = number("--dist-amp", v);
    else if (a == "--dist-period") o.plant.dist_period = number("--dist-period", v);
    else if (a == "--speed") o.speed = number("--speed", v);
    else usage(("unknown option " + a).c_str());
  }
  if (o.speed <= 0.0) usage("--speed must be > 0");
  if (o.plant.noise < 0.0) usage("--noise must be >= 0");
  if (o.plant.dist_period <= 0.0) usage("--dist-period must be > 0");
  return o;
}

class Emulator {
 public:
  Emulator(const Options& o, int master)
      : opt_(o), rig_(config(), o.plant, o.seed), master_(master) {}

  static fcd::Config config() { return fcd::Config(); }

  // Feeds pending host bytes into the core.
  void read_serial() {
    uint8_t buf[512];
    for (;;) {
      ssize_t n = ::read(master_, buf, sizeof(buf));
      if (n > 0) {
        rig_.core.receive(buf, static_cast<size_t>(n));
        continue;
      }
      return;  // EAGAIN, or EIO while no one has the slave open
    }
  }

  // Advances the device clock, serving the link every millisecond.
  void advance(uint64_t us) {
    while (us > 0) {
      uint32_t h = us < fcd::Rig::kStepUs ? static_cast<uint32_t>(us) : fcd::Rig::kStepUs;
      us -= h;
      read_serial();
      rig_.advance(h);
      flush_tx();
      device_us_ += h;
    }
  }

  std::string command(const std::string& line) {
    char word[16] = {0};
    double a = 0.0, b = 0.0;
    int n = std::sscanf(line.c_str(), "%15s %lf %lf", word, &a, &b);
    std::string w = n >= 1 ? word : "";
    char out[128];
    if (w == "x" && n == 3) {
      if (!opt_.hil) return "err x needs --hil";
      if (!(b >= 0.0 && b <= 1.0) || !(a >= 0.0 && a < 1e4)) return "err bad tension or dt";
      rig_.plant.set_external_tension(a);
      advance(static_cast<uint64_t>(b * 1e6 + 0.5));
      std::snprintf(out, sizeof(out), "%.6f %u", rig_.core.reel(), rig_.now_us);
      return out;
    }
    if (w == "estop" && n == 2) {
      rig_.estop = a != 0.0;
      return "ok";
    }
    if (w == "plant" && n == 1) {
      std::snprintf(out, sizeof(out), "%u %.4f %.6f %.4f", rig_.now_us, rig_.plant.tension(),
                    rig_.plant.reel(), rig_.plant.distance());
      return out;
    }
    return "err unknown command: " + line;
  }

  uint64_t device_us() const { return device_us_; }

 private:
  void flush_tx() {
    size_t n = rig_.core.tx_len();
    if (n == 0) return;
    // A full pty buffer (nobody reading) drops telemetry, as a real UART would.
    ssize_t w = ::write(master_, rig_.core.tx_data(), n);
    rig_.core.tx_consume(w > 0 ? static_cast<size_t>(w) : n);
  }

  Options opt_;
  fcd::Rig rig_;
  int master_;
  uint64_t device_us_ = 0;
};

int listen_unix(const std::string& path) {
  int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr;
  std::memset(&addr, 0, sizeof(addr));
  addr.sun_family = AF_UNIX;
  if (fd < 0 || path.size() >= sizeof(addr.sun_path)) return -1;
  std::strcpy(addr.sun_path, path.c_str());
  ::unlink(path.c_str());
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 || ::listen(fd, 1) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt = parse(argc, argv);
#ifdef __linux__
  prctl(PR_SET_PDEATHSIG, SIGTERM);  // do not outlive the launcher
#endif
  ::signal(SIGINT, on_signal);
  ::signal(SIGTERM, on_signal);
  ::signal(SIGPIPE, SIG_IGN);

  int master = -1, slave = -1;
  char slave_name[128];
  if (openpty(&master, &slave, slave_name, nullptr, nullptr) != 0) {
    std::perror("fcd_emulator: openpty");
    return 1;
  }
  // Raw slave: no echo or newline mangling before a client sets its own mode.
  // The emulator keeps the slave open so the master never sees a hang-up.
  termios tio;
  tcgetattr(slave, &tio);
  cfmakeraw(&tio);
  tcsetattr(slave, TCSANOW, &tio);
  fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);

  if (!opt.link.empty()) {
    struct stat st;
    if (lstat(opt.link.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) ::unlink(opt.link.c_str());
    if (symlink(slave_name, opt.link.c_str()) != 0) {
      std::perror("fcd_emulator: symlink --link");
      return 1;
    }
  }
  int listener = -1, client = -1;
  if (!opt.ctl.empty()) {
    listener = listen_unix(opt.ctl);
    if (listener < 0) {
      std::perror("fcd_emulator: --ctl socket");
      return 1;
    }
  }
  std::printf("pty %s\n", slave_name);
  if (listener >= 0) std::printf("ctl %s\n", opt.ctl.c_str());
  std::printf("ready\n");
  std::fflush(stdout);

  Emulator emu(opt, master);
  std::string line_buf;
  auto t0 = std::chrono::steady_clock::now();
  while (!g_stop) {
    pollfd fds[2];
    int nfds = 0;
    int ctl_fd = client >= 0 ? client : listener;
    if (ctl_fd >= 0) fds[nfds++] = {ctl_fd, POLLIN, 0};
    if (opt.hil) fds[nfds++] = {master, POLLIN, 0};
    ::poll(fds, static_cast<nfds_t>(nfds), 1);

    if (opt.hil) {
      emu.read_serial();  // commands between exchanges act at the current time
    } else {
      double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      uint64_t target = static_cast<uint64_t>(wall * opt.speed * 1e6);
      if (target > emu.device_us()) emu.advance(target - emu.device_us());
    }

    if (ctl_fd >= 0 && nfds > 0 && (fds[0].revents & (POLLIN | POLLHUP))) {
      if (client < 0) {
        client = ::accept(listener, nullptr, nullptr);
        continue;
      }
      char buf[256];
      ssize_t n = ::read(client, buf, sizeof(buf));
      if (n <= 0) {
        ::close(client);
        client = -1;
        line_buf.clear();
        continue;
      }
      line_buf.append(buf, static_cast<size_t>(n));
      size_t nl;
      while ((nl = line_buf.find('\n')) != std::string::npos) {
        std::string reply = emu.command(line_buf.substr(0, nl)) + "\n";
        line_buf.erase(0, nl + 1);
        if (::write(client, reply.data(), reply.size()) < 0) break;
      }
    }
  }
  if (!opt.link.empty()) ::unlink(opt.link.c_str());
  if (!opt.ctl.empty()) ::unlink(opt.ctl.c_str());
  ::close(slave);
  ::close(master);
  return 0;
}
