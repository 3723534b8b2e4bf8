// The offline tools with nothing but moura_tools linked: `ctest -R tools.alone` runs one of them.
#include <CLI/CLI.hpp>

#include "service/cli/command.hpp"

int main(int argc, char** argv) {
  CLI::App app{"the offline tools of moura, linked alone"};
  int exit_code = moura::cli::kOk;
  moura::cli::add_tool_commands(app, exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return exit_code;
}
