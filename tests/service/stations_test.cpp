// Many stations on one DDS domain (docs/network.md): each service keys everything by its station's
// name and publishes in its network's partition; a monitor of one network sees that network's
// stations only, and one monitor subscribed to every partition sees them all. Real `moura serve`
// processes (simulated instruments), real `moura monitor` processes, loopback only.
#include <gtest/gtest.h>
#include <signal.h>

#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "service/config.hpp"
#include "test_support.hpp"

namespace moura {
namespace {

using test::Background;
using test::TempDir;

std::filesystem::path station_config(const TempDir& dir, const std::string& name,
                                     const std::string& partition) {
  Config c;
  const std::string path = std::string(MOURA_SOURCE_DIR) + "/config/moura-qm.toml";
  EXPECT_TRUE(parse_config(test::read_all(path), path, c));
  StationConfig& st = c.station;
  st.name = name;
  st.health_interval_s = 0.5;
  st.dds.domain_id = test::test_domain_id();
  st.dds.partition = partition;
  st.store.path = (dir / (name + ".db")).string();
  st.store.raw_dir = (dir / (name + "-raw")).string();
  st.report.enabled = false;
  st.reference.base_url = "http://127.0.0.1:9/GIN_V1";  // nothing listens: no reference, quickly
  st.reference.attempts = 1;
  st.input.kind = InputKind::simulator;
  st.input.speed = 10;
  const auto file = dir / (name + ".toml");
  test::write_all(file, to_toml(c));
  return file;
}

// The stations whose Health a monitor printed (one JSON object a line).
std::set<std::string> stations_seen(const std::string& out) {
  std::set<std::string> seen;
  std::istringstream in(out);
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_object() && j.contains("station")) seen.insert(j["station"].get<std::string>());
  }
  return seen;
}

TEST(Stations, OneDomainAPartitionPerNetworkAndAMonitorThatSeesThemAll) {
  TempDir dir;
  std::vector<std::unique_ptr<Background>> services;
  for (const auto& [name, partition] : std::vector<std::pair<std::string, std::string>>{
           {"NORTH-1", "north"}, {"NORTH-2", "north"}, {"SOUTH-1", "south"}}) {
    const auto cfg = station_config(dir, name, partition);
    services.push_back(
        std::make_unique<Background>(std::vector<std::string>{"serve", "--config", cfg.string()},
                                     dir / (name + ".out"), dir / (name + ".err")));
  }
  const std::string domain = std::to_string(test::test_domain_id());
  const auto monitor = [&](const std::string& partition) {
    return test::run_moura(
        "monitor --topic Health --json --duration 6 --domain " + domain + " --partition '" + partition + "'",
        dir);
  };
  const auto north = monitor("north");
  const auto all = monitor("*");
  for (auto& s : services) {
    ::kill(s->pid(), SIGTERM);
    EXPECT_EQ(s->wait(20), 0);
  }
  EXPECT_EQ(stations_seen(north.out), (std::set<std::string>{"NORTH-1", "NORTH-2"}))
      << north.out << north.err;
  EXPECT_EQ(stations_seen(all.out), (std::set<std::string>{"NORTH-1", "NORTH-2", "SOUTH-1"}))
      << all.out << all.err;
}

}  // namespace
}  // namespace moura
