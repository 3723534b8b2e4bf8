// The offline tools, in the order `moura --help` lists them: what moura_tools holds, and the frame of the
// `moura` app that the front end (service/main.cpp) and the module (cli/daemon/module.cpp) share.
#include <string>

#include "service/cli/command.hpp"
#include "service/version.hpp"

namespace moura::cli {

void add_tool_commands(CLI::App& app, int& exit_code) {
  add_iaga_commands(app, exit_code);
  add_filter_command(app, exit_code);
  add_storms_command(app, exit_code);
  add_compare_command(app, exit_code);
  add_instrument_commands(app, exit_code);
}

void configure_moura_app(CLI::App& app) {
  app.description("moura: the MOURA magnetometer and gradiometer field-station service and its tools");
  app.name("moura");
  app.set_version_flag("--version", std::string("moura ") + moura::kVersion);
  app.require_subcommand(1);
}

int run_moura_app(CLI::App& app, int argc, char** argv, const int& exit_code) {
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
    return kBadInput;
  }
  return exit_code;
}

}  // namespace moura::cli
