// cellctl: talk to a running cell-controller over its local control socket.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <string>

int main(int argc, char** argv) {
  std::string path = "/run/bincell/control.sock";
  std::string cmd;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--socket" && i + 1 < argc) path = argv[++i];
    else if (a == "-h" || a == "--help") {
      std::puts("usage: cellctl [--socket PATH] status|pause|resume|stop");
      return 0;
    } else cmd = a;
  }
  if (cmd != "status" && cmd != "pause" && cmd != "resume" && cmd != "stop") {
    std::fprintf(stderr, "usage: cellctl [--socket PATH] status|pause|resume|stop\n");
    return 2;
  }
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    std::fprintf(stderr, "cellctl: cannot connect to %s: %s\n", path.c_str(), std::strerror(errno));
    return 1;
  }
  const std::string line = cmd + "\n";
  (void)!::write(fd, line.data(), line.size());
  std::string resp;
  char buf[4096];
  pollfd p{fd, POLLIN, 0};
  while (::poll(&p, 1, 2000) > 0) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) break;
    resp.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  std::fputs(resp.c_str(), stdout);
  return resp.find("\"ok\":false") != std::string::npos ? 1 : 0;
}
