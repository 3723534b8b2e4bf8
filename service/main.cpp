// moura: one executable, git-style subcommands (docs/architecture.md §2).
#include <cstdio>

#include <fmt/format.h>
#include <CLI/CLI.hpp>

#include "service/cli/command.hpp"
#include "service/version.hpp"

int main(int argc, char** argv) {
  CLI::App app{"moura: the MOURA magnetometer and gradiometer field-station service and its tools"};
  app.name("moura");
  app.set_version_flag("--version", std::string("moura ") + moura::kVersion);
  app.require_subcommand(1);
  int exit_code = moura::cli::kOk;
  moura::cli::add_tool_commands(app, exit_code);
  moura::cli::add_monitor_command(app, exit_code);
  moura::cli::add_report_command(app, exit_code);
  moura::cli::add_export_command(app, exit_code);
  moura::cli::add_hapi_command(app, exit_code);
  moura::cli::add_serve_command(app, exit_code);
  moura::cli::add_demo_command(app, exit_code);
  moura::cli::add_reprocess_command(app, exit_code);
  moura::cli::add_store_commands(app, exit_code);
  moura::cli::add_network_summary_command(app, exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);
    return moura::cli::kBadInput;
  }
  return exit_code;
}
