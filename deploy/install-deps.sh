#!/usr/bin/env bash
# Installs, from Debian 12's packages, everything moura's build, tests, fuzzing and benchmarks need.
# Idempotent: packages already present are left as they are. Run as root (or through sudo).
set -euo pipefail

packages=(
  build-essential cmake pkg-config git ca-certificates
  libcurl4-openssl-dev           # INTERMAGNET HTTP client
  cyclonedds-dev cyclonedds-tools # DDS (C API) and idlc
  libsqlite3-dev                 # the store
  libfmt-dev libspdlog-dev       # formatting and structured logs
  googletest libgtest-dev        # tests
  libbenchmark-dev               # bench/
  libtomlplusplus-dev            # configuration (TOML)
  libcli11-dev                   # command line
  nlohmann-json3-dev             # JSON output (iaga info, compare results, report.json)
  libeigen3-dev                  # linear algebra (calibration, alignment)
  zlib1g-dev                     # crc32 of raw frames
  libcereal-dev                  # binary checkpoints of the estimators' and detectors' state
  libsystemd-dev systemd         # sd_notify (Type=notify, watchdog); systemd-analyze verify in the tests
  dpkg-dev                       # dpkg-shlibdeps: the Debian package's library dependencies (cpack -G DEB)
  chromium                       # the report test renders the page headless
  clang libclang-rt-14-dev       # libFuzzer and sanitizer runtimes
  clang-format clang-tidy        # the project's formatting and lint configs
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
