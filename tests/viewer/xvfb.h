#pragma once
// A private X server for window tests: starts Xvfb on a free display number and points DISPLAY at
// it, so `ctest` needs no wrapper; stops it again (the process this started, by its id).

#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>

namespace gwsim::test {

class Xvfb {
 public:
  /// Starts `Xvfb :N -screen 0 WxHx24`; ok() is false (with why()) when it cannot.
  explicit Xvfb(int width = 1600, int height = 1200) {
    std::string binary;
    for (const char* dir : {"/usr/bin", "/usr/local/bin", "/bin"})
      if (std::filesystem::exists(std::string(dir) + "/Xvfb")) binary = std::string(dir) + "/Xvfb";
    if (binary.empty()) {
      why_ = "Xvfb is not installed (Debian package xvfb)";
      return;
    }
    for (int n = 97; n < 400 && pid_ <= 0; n += 3) {
      if (std::filesystem::exists("/tmp/.X" + std::to_string(n) + "-lock") ||
          std::filesystem::exists("/tmp/.X11-unix/X" + std::to_string(n)))
        continue;
      const std::string display = ":" + std::to_string(n);
      const std::string screen = std::to_string(width) + "x" + std::to_string(height) + "x24";
      const pid_t pid = fork();
      if (pid == 0) {
        // Quiet child: the server's own log is of no use to the test output.
        freopen("/dev/null", "w", stdout);
        freopen("/dev/null", "w", stderr);
        execl(binary.c_str(), "Xvfb", display.c_str(), "-screen", "0", screen.c_str(), "-nolisten", "tcp",
              static_cast<char*>(nullptr));
        _exit(127);
      }
      if (pid < 0) break;
      const auto socket = "/tmp/.X11-unix/X" + std::to_string(n);
      const auto t0 = std::chrono::steady_clock::now();
      bool up = false;
      while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10)) {
        int status = 0;
        if (waitpid(pid, &status, WNOHANG) == pid) break;  // exited: display taken meanwhile, try the next
        if (std::filesystem::exists(socket)) {
          up = true;
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
      if (!up) {
        kill(pid, SIGTERM);
        waitpid(pid, nullptr, 0);
        continue;
      }
      pid_ = pid;
      display_ = display;
      if (const char* old = std::getenv("DISPLAY")) old_display_ = old, had_display_ = true;
      setenv("DISPLAY", display.c_str(), 1);
    }
    if (pid_ <= 0 && why_.empty()) why_ = "Xvfb did not start on any free display";
  }
  ~Xvfb() {
    if (pid_ <= 0) return;
    if (had_display_) setenv("DISPLAY", old_display_.c_str(), 1);
    else unsetenv("DISPLAY");
    kill(pid_, SIGTERM);
    waitpid(pid_, nullptr, 0);
  }
  Xvfb(const Xvfb&) = delete;
  Xvfb& operator=(const Xvfb&) = delete;

  bool ok() const { return pid_ > 0; }
  const std::string& why() const { return why_; }
  const std::string& display() const { return display_; }

 private:
  pid_t pid_ = -1;
  std::string display_, why_, old_display_;
  bool had_display_ = false;
};

}  // namespace gwsim::test
