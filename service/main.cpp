// moura: one executable, git-style subcommands (docs/architecture.md §2). This is its front end: it runs
// the offline tools (moura_tools: core, fusion, IAGA-2002, config) itself, and links nothing more, so that
// `moura iaga info` starts as fast as a small program does. Every other subcommand (the daemon's, fetch),
// no subcommand and the help of `moura` itself go to the module moura-daemon.so, loaded on demand, which
// has them all (service/cli/daemon_module.hpp).
#include <dlfcn.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <string_view>
#include <system_error>

#include <CLI/CLI.hpp>

#include "service/cli/command.hpp"
#include "service/cli/daemon_module.hpp"

namespace {

namespace fs = std::filesystem;

// Whether the front end runs this command line: --version, or one of the offline tools by name.
bool runs_here(CLI::App& tools, int argc, char** argv) {
  if (argc < 2) return false;
  const std::string first = argv[1];
  if (first == "--version") return true;
  if (first.empty() || first.front() == '-') return false;
  for (const CLI::App* sub : tools.get_subcommands([](CLI::App*) { return true; }))
    if (sub->check_name(first)) return true;
  return false;
}

// Loads the module and runs `moura` in it; a module that cannot be loaded is one line and exit 1.
int run_in_module(int argc, char** argv) {
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (ec) {
    std::fprintf(stderr, "moura: cannot find the executable's path (/proc/self/exe: %s), hence not %s\n",
                 ec.message().c_str(), moura::cli::kDaemonModuleFile);
    return moura::cli::kFailure;
  }
  const fs::path beside = exe.parent_path() / moura::cli::kDaemonModuleFile;
  const fs::path installed =
      (exe.parent_path() / moura::cli::kDaemonModuleInstalledDir / moura::cli::kDaemonModuleFile)
          .lexically_normal();
  const bool is_beside = fs::exists(beside, ec);
  const fs::path& path = is_beside ? beside : installed;
  void* module = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);  // never closed: it runs until the exit
  void* entry = module ? dlsym(module, moura::cli::kDaemonModuleEntry) : nullptr;
  if (!entry) {
    // The loader's reason, without the path it often starts with (the line names it once).
    const char* reason = dlerror();
    std::string why = reason ? reason : "no reason given";
    if (why.starts_with(path.string() + ": ")) why.erase(0, path.string().size() + 2);
    const std::string elsewhere =
        is_beside ? "" : " (nor is it beside the executable: " + beside.string() + ")";
    std::fprintf(stderr,
                 "moura: cannot load the module of the daemon subcommands, fetch and the help, %s: %s%s\n",
                 path.c_str(), why.c_str(), elsewhere.c_str());
    return moura::cli::kFailure;
  }
  return reinterpret_cast<moura::cli::DaemonModuleEntry>(entry)(argc, argv);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app;
  moura::cli::configure_moura_app(app);
  int exit_code = moura::cli::kOk;
  moura::cli::add_tool_commands(app, exit_code);
  if (!runs_here(app, argc, argv)) return run_in_module(argc, argv);
  return moura::cli::run_moura_app(app, argc, argv, exit_code);
}
