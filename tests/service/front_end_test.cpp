// The `moura` front end and its module (service/main.cpp, service/cli/daemon_module.hpp): the offline
// tools run without loading the daemon's libraries; everything else runs through moura-daemon.so; a
// module that cannot be loaded is one clear line and exit 1 (docs/architecture.md §2).
#include <elf.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "support/iaga_minutes.hpp"
#include "test_support.hpp"

namespace moura::test {
namespace {

namespace fs = std::filesystem;

// The daemon's libraries, and libcurl's TLS, by the start of their file names.
const std::vector<std::string> kDaemonLibraries{"libcurl",    "libddsc", "libiceoryx", "libsqlite3",
                                                "libsystemd", "libssl",  "libcrypto",  "libgnutls"};

// DT_NEEDED of an ELF64 file, read from its dynamic section (only the parts needed: the files are large).
std::vector<std::string> needed_of(const fs::path& path) {
  std::ifstream f(path, std::ios::binary);
  const auto read_at = [&](std::uint64_t offset, void* to, std::size_t size) {
    f.seekg(static_cast<std::streamoff>(offset));
    f.read(static_cast<char*>(to), static_cast<std::streamsize>(size));
    return static_cast<bool>(f);
  };
  std::vector<std::string> out;
  Elf64_Ehdr eh;
  if (!read_at(0, &eh, sizeof eh) || std::memcmp(eh.e_ident, ELFMAG, SELFMAG) != 0) return out;
  const auto section = [&](std::size_t i) {
    Elf64_Shdr sh{};
    read_at(eh.e_shoff + i * eh.e_shentsize, &sh, sizeof sh);
    return sh;
  };
  for (std::size_t i = 0; i < eh.e_shnum; ++i) {
    const Elf64_Shdr dyn = section(i);
    if (dyn.sh_type != SHT_DYNAMIC) continue;
    const Elf64_Shdr strtab = section(dyn.sh_link);
    std::string strings(strtab.sh_size, '\0');
    std::vector<Elf64_Dyn> entries(dyn.sh_size / sizeof(Elf64_Dyn));
    if (!read_at(strtab.sh_offset, strings.data(), strings.size()) ||
        !read_at(dyn.sh_offset, entries.data(), entries.size() * sizeof(Elf64_Dyn)))
      return out;
    for (const Elf64_Dyn& d : entries) {
      if (d.d_tag == DT_NULL) break;
      if (d.d_tag == DT_NEEDED && d.d_un.d_val < strings.size())
        out.emplace_back(strings.c_str() + d.d_un.d_val);
    }
  }
  return out;
}

// A command line run by the shell, stdout and stderr to files in `dir`.
RunResult run(const std::string& cmd, const TempDir& dir) {
  const auto out = dir / "stdout.txt", err = dir / "stderr.txt";
  const int status = std::system((cmd + " >'" + out.string() + "' 2>'" + err.string() + "'").c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = read_all(out);
  r.err = read_all(err);
  return r;
}

// The objects the dynamic loader loaded in a run (LD_DEBUG=files: a "file=NAME [0];  needed by"
// or "file=NAME [0];  dynamically loaded by" line each), by file name.
std::vector<std::string> loaded_objects(const std::string& ld_debug) {
  std::vector<std::string> out;
  std::istringstream in(ld_debug);
  for (std::string l; std::getline(in, l);) {
    const auto at = l.find("file=");
    const bool loaded =
        l.find("needed by") != std::string::npos || l.find("dynamically loaded by") != std::string::npos;
    if (at == std::string::npos || !loaded) continue;
    const std::string name = l.substr(at + 5, l.find_first_of(" [", at + 5) - (at + 5));
    out.push_back(fs::path(name).filename().string());
  }
  return out;
}

std::vector<std::string> daemon_libraries_in(const std::vector<std::string>& objects) {
  std::vector<std::string> found;
  for (const auto& o : objects)
    for (const auto& lib : kDaemonLibraries)
      if (o.rfind(lib, 0) == 0 || o == "moura-daemon.so") found.push_back(o);
  return found;
}

std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v)
    s += x + " ";
  return s;
}

void write_one_day(const fs::path& path) {
  std::string text = xyzf_minutes_header("front_end_test (synthetic)");
  for (int m = 0; m < 1440; ++m)
    append_xyzf_minute(text, (1609459200LL + 60LL * m) * kNsPerSecond, 25900 + 0.01 * m, -450, 36300);
  write_all(path, text);
}

TEST(MouraCli, TheFrontEndNeedsNoneOfTheDaemonsLibraries) {
  const auto needed = needed_of(moura_binary());
  ASSERT_FALSE(needed.empty()) << moura_binary() << " has no DT_NEEDED (not an ELF64 executable?)";
  EXPECT_TRUE(daemon_libraries_in(needed).empty()) << "build/moura needs: " << joined(needed);
  // The module is what needs them (else the check above would prove nothing about the split).
  const auto module = needed_of(fs::path(moura_binary()).parent_path() / "moura-daemon.so");
  const std::string m = joined(module);
  for (const char* lib : {"libcurl", "libddsc", "libsqlite3", "libsystemd"})
    EXPECT_NE(m.find(lib), std::string::npos) << "moura-daemon.so needs no " << lib << ": " << m;
}

// At run time, over everything loaded: `moura iaga info` loads none of them, nor the module; `moura
// serve --help` loads the module and with it DDS, SQLite, systemd and libcurl.
TEST(MouraCli, AnOfflineToolLoadsNoDaemonLibraryAndADaemonSubcommandLoadsTheModule) {
  TempDir dir;
  const auto day = dir / "spt20210101dmin.min";
  write_one_day(day);
  const std::string exe = "'" + moura_binary() + "'";
  RunResult r = run("LD_DEBUG=files " + exe + " iaga info '" + day.string() + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"records\""), std::string::npos) << r.out;
  auto objects = loaded_objects(r.err);
  ASSERT_FALSE(objects.empty()) << "LD_DEBUG=files said nothing:\n" << r.err;
  EXPECT_TRUE(daemon_libraries_in(objects).empty()) << "moura iaga info loaded: " << joined(objects);

  r = run("LD_DEBUG=files " + exe + " serve --help", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Usage: moura serve"), std::string::npos) << r.out;
  objects = loaded_objects(r.err);
  const std::string all = joined(objects);
  for (const char* lib : {"moura-daemon.so", "libcurl", "libddsc", "libsqlite3", "libsystemd"})
    EXPECT_NE(all.find(lib), std::string::npos) << "moura serve --help did not load " << lib << ": " << all;
}

// The full help (the module's) lists every subcommand, in the order of today's single executable; the
// front end's tools and the module's subcommands both run.
TEST(MouraCli, TheHelpListsEverySubcommandAndEachRunsWhereItLives) {
  TempDir dir;
  RunResult r = run_moura("--help", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::size_t last = 0;
  for (const char* sub :
       {"iaga", "filter", "storms", "compare", "config", "simulate", "calibrate", "fetch", "monitor",
        "report", "export", "hapi", "serve", "demo", "reprocess", "store", "network-summary"}) {
    const auto at = r.out.find(std::string("\n  ") + sub + " ");
    ASSERT_NE(at, std::string::npos) << sub << " is not in moura --help:\n" << r.out;
    EXPECT_GT(at, last) << sub << " is out of order in moura --help:\n" << r.out;
    last = at;
  }
  EXPECT_EQ(run_moura("", dir).exit_code, 2);  // no subcommand: the module's usage error
  r = run_moura("no-such-command", dir);       // CLI11's words, as before the split
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("A subcommand is required"), std::string::npos) << r.err;
  r = run_moura("fetch --help", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Usage: moura fetch"), std::string::npos) << r.out;
  r = run_moura("store dump '" + (dir / "none.sqlite").string() + "'", dir);
  EXPECT_NE(r.exit_code, 0) << "moura store dump of a store that is not there succeeded: " << r.out;
  EXPECT_NE(r.err.find("none.sqlite"), std::string::npos) << r.err;
}

// Installed, the module is in ../lib/moura/ from the executable; when it is nowhere, or not a shared
// object, a daemon subcommand fails with one line naming the path and the loader's reason, and the
// offline tools still run.
TEST(MouraCli, AMissingModuleIsOneClearLineAndTheToolsStillRun) {
  TempDir dir;
  fs::create_directories(dir / "bin");
  const fs::path exe = dir / "bin" / "moura";
  fs::copy_file(moura_binary(), exe);
  const std::string quoted = "'" + exe.string() + "'";

  RunResult r = run(quoted + " serve --help", dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.out, "");
  const fs::path installed = dir.path() / "lib" / "moura" / "moura-daemon.so";
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find(installed.string() + ": "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("No such file"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find((dir / "bin" / "moura-daemon.so").string()), std::string::npos) << r.err;
  EXPECT_EQ(run(quoted + " --help", dir).exit_code, 1);

  const auto day = dir / "spt20210101dmin.min";
  write_one_day(day);
  r = run(quoted + " iaga info '" + day.string() + "'", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("\"records\""), std::string::npos) << r.out;
  EXPECT_EQ(run(quoted + " --version", dir).exit_code, 0);

  // Where the package installs it.
  fs::create_directories(installed.parent_path());
  fs::create_symlink(fs::path(moura_binary()).parent_path() / "moura-daemon.so", installed);
  r = run(quoted + " serve --help", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("Usage: moura serve"), std::string::npos) << r.out;

  // Beside the executable comes first; one that is no shared object is named with the loader's reason.
  write_all(dir / "bin" / "moura-daemon.so", "not an ELF file\n");
  r = run(quoted + " serve --help", dir);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find((dir / "bin" / "moura-daemon.so").string() + ": "), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find(installed.string()), std::string::npos) << r.err;
}

}  // namespace
}  // namespace moura::test
