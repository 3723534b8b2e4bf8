// The offline tools, in the order `moura --help` lists them: what moura_tools holds.
#include "service/cli/command.hpp"

namespace moura::cli {

void add_tool_commands(CLI::App& app, int& exit_code) {
  add_iaga_commands(app, exit_code);
  add_filter_command(app, exit_code);
  add_storms_command(app, exit_code);
  add_compare_command(app, exit_code);
  add_instrument_commands(app, exit_code);
  add_fetch_command(app, exit_code);
}

}  // namespace moura::cli
