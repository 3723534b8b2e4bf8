// moura-daemon.so: the whole of `moura`, every subcommand in the order `moura --help` lists them, called
// by the front end (service/main.cpp) for the subcommands it does not run itself
// (service/cli/daemon_module.hpp).
#include <type_traits>

#include <CLI/CLI.hpp>

#include "service/cli/command.hpp"
#include "service/cli/daemon_module.hpp"

extern "C" int moura_daemon_main(int argc, char** argv) {
  static_assert(std::is_same_v<decltype(&moura_daemon_main), moura::cli::DaemonModuleEntry>);
  CLI::App app;
  moura::cli::configure_moura_app(app);
  int exit_code = moura::cli::kOk;
  moura::cli::add_tool_commands(app, exit_code);
  moura::cli::add_fetch_command(app, exit_code);
  moura::cli::add_monitor_command(app, exit_code);
  moura::cli::add_report_command(app, exit_code);
  moura::cli::add_export_command(app, exit_code);
  moura::cli::add_hapi_command(app, exit_code);
  moura::cli::add_serve_command(app, exit_code);
  moura::cli::add_demo_command(app, exit_code);
  moura::cli::add_reprocess_command(app, exit_code);
  moura::cli::add_store_commands(app, exit_code);
  moura::cli::add_network_summary_command(app, exit_code);
  return moura::cli::run_moura_app(app, argc, argv, exit_code);
}
