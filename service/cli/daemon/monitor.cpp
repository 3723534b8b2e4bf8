// `moura monitor`: a DDS monitoring client. Subscribes to moura's topics and prints each sample (a
// line of key=value, or JSON), or lists the participants and topics it discovers. On stderr it says
// where a station's CalibratedSample.seq skips (samples this client did not get) and, at the end, how
// many it received and missed per station.
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/json_text.hpp"
#include "service/cli/command.hpp"
#include "service/config.hpp"
#include "service/dds/dds.hpp"
#include "service/dds/sample_json.hpp"
#include "service/dds/seq_watch.hpp"

namespace moura::cli {

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) {
  g_stop = 1;
}

struct MonitorOptions {
  std::string config_file;  // the station's config: its [dds] settings
  bool domain_given = false, dds_config_given = false, partition_given = false;
  std::vector<std::string> topics;
  long count = 0;         // 0: no limit
  double duration_s = 0;  // 0: no limit (with --list: how long to listen, default 2 s)
  bool json = false;
  bool list = false;
  int domain = 0;
  std::string dds_config;
  std::string partition;
  dds::Security security;  // from the flags; any one of them given: a secure one-off client
};

std::string flat(const nlohmann::json& j) {
  std::string s;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() == "topic" || it.key() == "time_ns") continue;
    if (!s.empty()) s += ' ';
    s += it.key() + "=" + (it->is_string() ? it->get<std::string>() : it->dump());
  }
  return s;
}

std::string guid_text(const dds_guid_t& g) {
  std::string s;
  for (int i = 0; i < 16; ++i)
    s += fmt::format("{:02x}{}", g.v[i], (i % 4 == 3 && i < 15) ? ":" : "");
  return s;
}

int run_list(dds::Participant& p, const MonitorOptions& o, int domain) {
  const dds_entity_t parts =
      dds_create_reader(p.handle(), DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr);
  const dds_entity_t pubs =
      dds_create_reader(p.handle(), DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr);
  const dds_entity_t subs =
      dds_create_reader(p.handle(), DDS_BUILTIN_TOPIC_DCPSSUBSCRIPTION, nullptr, nullptr);
  if (parts < 0 || pubs < 0 || subs < 0) {
    fmt::print(stderr, "DDS builtin topics: {}\n",
               dds::error_text(parts < 0  ? parts
                               : pubs < 0 ? pubs
                                          : subs));
    return kFailure;
  }
  const double listen = o.duration_s > 0 ? o.duration_s : 2.0;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(listen);
  while (std::chrono::steady_clock::now() < end && !g_stop)
    dds_sleepfor(DDS_MSECS(50));
  std::map<std::string, nlohmann::json> participants;
  void* buf[256] = {};
  dds_sample_info_t info[256];
  dds_return_t n = dds_read(parts, buf, info, 256, 256);
  for (dds_return_t i = 0; i < n; ++i) {
    if (!info[i].valid_data) continue;
    const auto* s = static_cast<const dds_builtintopic_participant_t*>(buf[i]);
    participants[guid_text(s->key)] =
        nlohmann::json{{"guid", guid_text(s->key)}, {"topics", nlohmann::json::array()}};
  }
  if (n > 0) dds_return_loan(parts, buf, n);
  for (const auto& [reader, kind] : {std::pair{pubs, "writer"}, std::pair{subs, "reader"}}) {
    std::memset(buf, 0, sizeof buf);
    n = dds_read(reader, buf, info, 256, 256);
    for (dds_return_t i = 0; i < n; ++i) {
      if (!info[i].valid_data) continue;
      const auto* s = static_cast<const dds_builtintopic_endpoint_t*>(buf[i]);
      auto& entry = participants[guid_text(s->participant_key)];
      entry["guid"] = guid_text(s->participant_key);
      entry["topics"].push_back({{"topic", s->topic_name ? s->topic_name : ""},
                                 {"type", s->type_name ? s->type_name : ""},
                                 {"kind", kind}});
    }
    if (n > 0) dds_return_loan(reader, buf, n);
  }
  if (o.json) {
    for (const auto& [g, j] : participants)
      fmt::print("{}\n", json_text(j));
  } else {
    fmt::print("{} participant(s) on domain {}\n", participants.size(), domain);
    for (const auto& [g, j] : participants) {
      fmt::print("participant {}\n", g);
      for (const auto& t : j["topics"])
        fmt::print("  {:<7} {:<22} {}\n", t["kind"].get<std::string>(), t["topic"].get<std::string>(),
                   t["type"].get<std::string>());
    }
  }
  return kOk;
}

int run_monitor(const MonitorOptions& o) {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  dds::DdsConfig cfg;
  if (!o.config_file.empty()) {
    Config station;
    if (const ConfigResult r = load_config(o.config_file, station); !r) {
      fmt::print(stderr, "{}\n", r.error->to_string());
      return kBadInput;
    }
    cfg = station.station.dds;
  }
  // Options given on the command line win over the config's.
  if (o.domain_given || o.config_file.empty()) cfg.domain_id = o.domain;
  if (o.dds_config_given) cfg.config = o.dds_config;
  if (o.partition_given || o.config_file.empty()) cfg.partition = o.partition;
  const dds::Security& flags = o.security;
  if (flags.enabled) {
    dds::Security& s = cfg.security;
    s.enabled = true;
    for (auto [flag, from, to] :
         {std::tuple{"--identity-ca", &flags.identity_ca, &s.identity_ca},
          {"--identity-certificate", &flags.identity_certificate, &s.identity_certificate},
          {"--private-key", &flags.private_key, &s.private_key},
          {"--permissions-ca", &flags.permissions_ca, &s.permissions_ca},
          {"--governance", &flags.governance, &s.governance},
          {"--permissions", &flags.permissions, &s.permissions}}) {
      if (!from->empty()) *to = std::filesystem::absolute(*from).string();
      if (to->empty()) {
        fmt::print(stderr, "{}: missing (DDS Security needs all six files; see docs/security.md)\n", flag);
        return kBadInput;
      }
    }
  }
  std::string error;
  auto p = dds::Participant::create(cfg, error);
  if (!p) {
    fmt::print(stderr, "{}\n", error);
    return kFailure;
  }
  if (o.list) return run_list(*p, o, cfg.domain_id);

  std::vector<const dds::TopicSpec*> specs;
  if (o.topics.empty()) {
    for (const auto& t : dds::topics())
      specs.push_back(&t);
  } else {
    for (const std::string& name : o.topics) {
      const dds::TopicSpec* t = dds::find_topic(name);
      if (!t) {
        std::string known;
        for (const auto& k : dds::topics())
          known += std::string(known.empty() ? "" : ", ") + k.name;
        fmt::print(stderr, "--topic: no topic '{}' (moura's topics: {})\n", name, known);
        return kBadInput;
      }
      specs.push_back(t);
    }
  }
  std::vector<std::unique_ptr<dds::Reader>> readers;
  const dds_entity_t ws = dds_create_waitset(p->handle());
  for (const dds::TopicSpec* t : specs) {
    auto r = std::make_unique<dds::Reader>(*p, *t, error);
    if (!r->ok()) {
      fmt::print(stderr, "{}\n", error);
      // A client permitted only some topics still prints those, unless it asked for this one.
      const bool refused =
          error.find(dds::error_text(DDS_RETCODE_NOT_ALLOWED_BY_SECURITY)) != std::string::npos;
      if (refused && o.topics.empty()) continue;
      return kFailure;
    }
    const dds_entity_t cond = dds_create_readcondition(r->handle(), DDS_ANY_STATE);
    dds_waitset_attach(ws, cond, static_cast<dds_attach_t>(readers.size()));
    readers.push_back(std::move(r));
  }
  if (readers.empty()) {
    fmt::print(stderr, "no topic this client may read\n");
    return kFailure;
  }
  const auto start = std::chrono::steady_clock::now();
  long received = 0;
  dds::SeqWatch seqs;
  const dds::TopicSpec* calibrated = dds::find_topic("CalibratedSample");
  std::fflush(stdout);
  while (!g_stop && (o.count == 0 || received < o.count)) {
    if (o.duration_s > 0 &&
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() >= o.duration_s)
      break;
    dds_attach_t triggered[16];
    const dds_return_t nt = dds_waitset_wait(ws, triggered, 16, DDS_MSECS(200));
    if (nt <= 0) continue;
    for (auto& r : readers) {
      void* buf[64] = {};
      dds_sample_info_t info[64];
      const dds_return_t n = dds_take(r->handle(), buf, info, 64, 64);
      for (dds_return_t i = 0; i < n && (o.count == 0 || received < o.count); ++i) {
        if (!info[i].valid_data) continue;
        if (&r->spec() == calibrated) {
          const auto* c = static_cast<const moura_CalibratedSample*>(buf[i]);
          const std::string_view station = c->station ? c->station : "";
          const dds::SeqWatch::Step step = seqs.see(station, c->seq);
          if (step.missing > 0)
            fmt::print(stderr, "CalibratedSample {}: seq {} to {} missing ({})\n", station, step.previous + 1,
                       c->seq - 1, step.missing);
          else if (step.back)
            fmt::print(stderr,
                       "CalibratedSample {}: seq {} after {} (the instrument or the service restarted)\n",
                       station, c->seq, step.previous);
        }
        const nlohmann::json j = dds::to_json(r->spec(), buf[i]);
        if (o.json)
          fmt::print("{}\n", json_text(j));
        else
          fmt::print("{:<20} {}\n", r->spec().name, flat(j));
        ++received;
      }
      if (n > 0) dds_return_loan(r->handle(), buf, n);
    }
    std::fflush(stdout);
  }
  for (const auto& [station, n] : seqs.counts())
    fmt::print(stderr, "CalibratedSample {}: {} received, {} missing in {} gap(s), {} restart(s)\n", station,
               n.received, n.missing, n.gaps, n.backs);
  if (o.count > 0 && received < o.count) {
    fmt::print(stderr, "received {} of {} sample(s)\n", received, o.count);
    return kFailure;
  }
  return kOk;
}

}  // namespace

void add_monitor_command(CLI::App& app, int& exit_code) {
  auto o = std::make_shared<MonitorOptions>();
  CLI::App* cmd = app.add_subcommand("monitor",
                                     "subscribe to moura's DDS topics and print each sample (on stderr: "
                                     "where a station's CalibratedSample seq skips, and a count per station "
                                     "at the end), or list the participants and topics on the domain");
  cmd->add_option("--config", o->config_file,
                  "the station's configuration: DDS domain, config and partition from [dds]")
      ->check(CLI::ExistingFile);
  cmd->add_option("--topic", o->topics, "topic(s) to print (default: all of moura's)");
  cmd->add_option("--count", o->count, "stop after N samples (exit 1 if --duration ends first)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--duration", o->duration_s,
                  "stop after S seconds (with --list: listen this long, default 2)");
  cmd->add_flag("--json", o->json, "one JSON object a line");
  cmd->add_flag("--list", o->list, "list participants and their topics (DDS builtin topics)");
  cmd->add_option("--domain", o->domain, "DDS domain id")->capture_default_str();
  cmd->add_option("--dds-config", o->dds_config,
                  "Cyclone DDS config, inline XML or file:// URI (default: loopback only)");
  cmd->add_option("--partition", o->partition, "DDS partition (a network of stations)");
  // A one-off secure client: these win over [dds.security] of --config; with any of them given,
  // DDS Security is on and the rest come from the config.
  const char* sec_group = "DDS Security (docs/security.md)";
  dds::Security& sec = o->security;
  for (auto [flag, field, what] :
       {std::tuple{"--identity-ca", &sec.identity_ca, "the CA of the identities (PEM)"},
        {"--identity-certificate", &sec.identity_certificate, "this client's certificate (PEM)"},
        {"--private-key", &sec.private_key, "its private key (PEM)"},
        {"--permissions-ca", &sec.permissions_ca, "the CA that signed governance and permissions (PEM)"},
        {"--governance", &sec.governance, "the signed governance document (.p7s)"},
        {"--permissions", &sec.permissions, "this client's signed permissions (.p7s)"}})
    cmd->add_option(flag, *field, what)->check(CLI::ExistingFile)->group(sec_group);
  cmd->callback([o, cmd, &exit_code] {
    for (const char* f : {"--identity-ca", "--identity-certificate", "--private-key", "--permissions-ca",
                          "--governance", "--permissions"})
      if (cmd->count(f) > 0) o->security.enabled = true;
    o->domain_given = cmd->count("--domain") > 0;
    o->dds_config_given = cmd->count("--dds-config") > 0;
    o->partition_given = cmd->count("--partition") > 0;
    exit_code = run_monitor(*o);
  });
}

}  // namespace moura::cli
