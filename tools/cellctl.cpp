// cellctl: talk to a running cell-controller over its local control socket.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <nlohmann/json.hpp>
#include <string>

#include "common/cli.h"
#include "controller/config_loader.h"
#include "controller/control_socket.h"

namespace {

const char* kCommands[] = {"status", "pause", "resume", "stop", "new-bin", "ack-gripper"};

std::string str(const nlohmann::json& j, const char* key, const char* def = "?") {
  if (!j.contains(key)) return def;
  return j[key].is_string() ? j[key].get<std::string>() : j[key].dump();
}

/// The status for a person: one fact per line.
void printStatus(const nlohmann::json& s) {
  std::printf("state:     %s%s\n", str(s, "state").c_str(), s.contains("pause") ? (" (" + str(s, "pause") + ")").c_str() : "");
  std::printf("why:       %s\n", str(s, "why", "").c_str());
  const int total = s.contains("objects") && s["objects"].is_number() ? s["objects"].get<int>() : -1;
  if (total >= 0) std::printf("picked:    %s of %d\n", str(s, "picked", "0").c_str(), total);
  else std::printf("picked:    %s\n", str(s, "picked", "0").c_str());  // a real bin: how many it holds is not known
  if (s.contains("rsi"))
    std::printf("robot:     link %s, %s packets answered\n", s["rsi"].value("link_up", false) ? "up" : "DOWN",
                str(s["rsi"], "packets", "0").c_str());
  if (s.contains("journal")) std::printf("journal:   %s\n", str(s, "journal").c_str());
  if (s.value("part_on_gripper", false))
    std::printf("ATTENTION: a part may be on the gripper: clear it, then run 'cellctl ack-gripper'\n");
}

int ctlMain(int argc, char** argv) {
  cell::cli::Command cmd("cellctl", "Talk to a running cell-controller over its control socket.");
  cmd.withConfig();
  std::string socket_path, command;
  bool json = false;
  cmd.path("--socket", socket_path, "the control socket (default: the config's controller.control_socket)",
           cell::cli::PathKind::Any);
  cmd.flag("--json", json, "print the daemon's answer as JSON");
  cmd.positional("COMMAND", command,
                 "status | pause | resume | stop | new-bin (the next start begins a fresh journal) | "
                 "ack-gripper (the part left on the gripper was cleared)",
                 cell::cli::PathKind::Any);
  cmd.parse(argc, argv);
  bool known = false;
  for (const char* c : kCommands) known = known || command == c;
  if (!known) cmd.fail("unknown command '" + command + "' (status, pause, resume, stop, new-bin, ack-gripper)");
  if (!cmd.given("--socket")) {
    const cell::CommonArgs common = cmd.common();
    if (common.config_file.empty()) cmd.fail("give --socket PATH or --config FILE (its controller.control_socket)");
    socket_path = cell::loadConfigOrExit(common, "cellctl").controller.control_socket;
    if (socket_path.empty()) cmd.fail(common.config_file + ": controller.control_socket is empty (no control socket)");
  }
  if (socket_path.size() >= 108) throw cell::cli::UsageError(socket_path + ": socket path too long");
  const std::string resp = cell::controlRequest(socket_path, command);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(resp);
  } catch (const std::exception&) {
    throw std::runtime_error(socket_path + ": not a JSON answer: " + resp.substr(0, 200));
  }
  const bool ok = j.value("ok", false);
  if (json) std::printf("%s\n", j.dump().c_str());
  else if (!ok) std::fprintf(stderr, "cellctl: %s: %s\n", command.c_str(), str(j, "error", "refused").c_str());
  else if (command == "status") printStatus(j);
  else std::printf("%s: %s\n", command.c_str(), str(j, "message", "ok").c_str());
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return cell::cli::runMain("cellctl", [&] { return ctlMain(argc, argv); });
}
