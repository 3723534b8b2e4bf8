#!/usr/bin/env bash
# Installs, from Debian 12's packages, everything moura's build, tests, fuzzing and benchmarks need.
# Idempotent: packages already present are left as they are. Run as root (or through sudo).
set -euo pipefail

packages=(
  build-essential cmake pkg-config git ca-certificates
  libcurl4-openssl-dev           # INTERMAGNET HTTP client
  cyclonedds-dev cyclonedds-tools # DDS (C API) and idlc
  libsqlite3-dev                 # the store
  libcpp-httplib-dev libssl-dev openssl # the HAPI server (TLS through OpenSSL); the tests' HTTPS server and certificates
  libfmt-dev libspdlog-dev       # formatting and structured logs
  googletest libgtest-dev        # tests
  faketime                       # the wall-clock steps of the fault tests
  libbenchmark-dev               # bench/
  libtomlplusplus-dev            # configuration (TOML)
  libcli11-dev                   # command line
  nlohmann-json3-dev             # JSON output (iaga info, compare results, report.json)
  libeigen3-dev                  # linear algebra (calibration, alignment)
  zlib1g-dev                     # CRC-32 as zlib computes it: the tests check ISA-L's against it
  libisal-dev                    # CRC-32 of raw frames with a hardware path (ISA-L crc32_gzip_refl)
  libcereal-dev                  # binary checkpoints of the estimators' and detectors' state
  libsystemd-dev systemd         # sd_notify (Type=notify, watchdog); systemd-analyze verify in the tests
  dpkg-dev                       # dpkg-shlibdeps: the Debian package's library dependencies (cpack -G DEB)
  chromium                       # the report test renders the page headless
  clang libclang-rt-14-dev       # libFuzzer and sanitizer runtimes
  clang-format clang-tidy        # the project's formatting and lint configs
  parallel slurm-wlm munge       # deploy/reprocess/: GNU parallel, a one-node Slurm in the reprocessing load test
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
else
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The report page's charting library (uPlot), pinned in service/report/web/package-lock.json and embedded
# into the binary at build time. Debian's npm only when no npm is there (a NodeSource node brings its own).
if ! command -v npm >/dev/null 2>&1; then
  echo "install-deps: installing npm"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends npm
fi
web="$(cd "$(dirname "$0")/.." && pwd)/service/report/web"
pinned=$(sed -n '/"node_modules\/uplot"/,/}/s/.*"version": "\([^"]*\)".*/\1/p' "$web/package-lock.json")
installed=$(sed -n 's/^  "version": "\([^"]*\)".*/\1/p' "$web/node_modules/uplot/package.json" 2>/dev/null || true)
if [ -n "$pinned" ] && [ "$installed" = "$pinned" ]; then
  echo "install-deps: uplot $pinned already installed"
else
  echo "install-deps: npm ci in service/report/web (uplot $pinned)"
  npm ci --prefix "$web" --no-audit --no-fund --loglevel=error >/dev/null
fi
