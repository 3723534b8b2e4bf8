// Subcommands of the one `moura` executable. Each group adds its subcommands to the app; the
// subcommand that runs stores its exit code: 0 ok, 1 runtime failure, 2 bad input or usage.
#pragma once

#include <CLI/CLI.hpp>

namespace moura::cli {

enum Exit : int { kOk = 0, kFailure = 1, kBadInput = 2 };

// The `moura` app before its subcommands: name, description, --version, one subcommand required. The
// front end (service/main.cpp) and the module (service/cli/daemon/module.cpp) both start so.
void configure_moura_app(CLI::App& app);
// Parses argv and runs the subcommand: its exit code, or CLI11's for help and version, or kBadInput.
int run_moura_app(CLI::App& app, int argc, char** argv, const int& exit_code);

// The offline tools (moura_tools: no network, DDS, SQLite or systemd), all of the following five; the
// `moura` front end runs them itself.
void add_tool_commands(CLI::App& app, int& exit_code);
void add_iaga_commands(CLI::App& app, int& exit_code);
void add_filter_command(CLI::App& app, int& exit_code);       // filter (one-second to one-minute)
void add_storms_command(CLI::App& app, int& exit_code);       // storms (storm flags from H)
void add_compare_command(CLI::App& app, int& exit_code);      // compare (batch comparison)
void add_instrument_commands(CLI::App& app, int& exit_code);  // config check, simulate, calibrate
// fetch (INTERMAGNET, libcurl: moura_fetch), listed after the tools; run by the module.
void add_fetch_command(CLI::App& app, int& exit_code);
// The subcommands that run or read the service (service/cli/daemon/), run by the module.
void add_monitor_command(CLI::App& app, int& exit_code);    // monitor (DDS)
void add_report_command(CLI::App& app, int& exit_code);     // report (the nightly report of one day)
void add_export_command(CLI::App& app, int& exit_code);     // export (IAGA-2002 day files of the station)
void add_hapi_command(CLI::App& app, int& exit_code);       // hapi (the HAPI server alone, over a store)
void add_serve_command(CLI::App& app, int& exit_code);      // serve (the live service)
void add_demo_command(CLI::App& app, int& exit_code);       // demo (the service on a simulated station)
void add_reprocess_command(CLI::App& app, int& exit_code);  // reprocess (a journal through the service again)
void add_store_commands(CLI::App& app, int& exit_code);     // store dump, store compare
void add_network_summary_command(CLI::App& app, int& exit_code);  // network-summary (stores side by side)

}  // namespace moura::cli
