// The module moura-daemon.so: every subcommand of `moura` (the offline tools too, for the full help),
// built from service/cli/daemon/module.cpp. The front end (service/main.cpp) loads it with dlopen when
// the subcommand is not one of the offline tools, and calls its one exported function (docs/architecture.md
// §2).
#pragma once

namespace moura::cli {

// The file's name: beside the executable in the build tree, in ../lib/moura/ from it when installed.
inline constexpr const char* kDaemonModuleFile = "moura-daemon.so";
inline constexpr const char* kDaemonModuleInstalledDir = "../lib/moura";
// The exported entry point: `moura` with these arguments; returns the exit status.
inline constexpr const char* kDaemonModuleEntry = "moura_daemon_main";
using DaemonModuleEntry = int (*)(int argc, char** argv);

}  // namespace moura::cli
