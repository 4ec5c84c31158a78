// graspmap-serve: the query server (thesis 4.3) as its own lean executable. It links the
// server, the store, core and gRPC only (no FCL, CGAL, Qhull, TBB, GLPK, assimp or MPI;
// a test runs ldd on it). `graspmap serve ARGS` runs this program with the same ARGS.
#include <pthread.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/core/process.h"
#include "graspmap/server/engine.h"
#include "graspmap/server/service.h"
#include "graspmap/store/map_file.h"

namespace graspmap::server {
namespace {

struct ServeFlags {
  std::vector<std::string> maps;
  std::string check_map;
  std::string listen = ServeOptions{}.listen;
  std::string tls_cert, tls_key, tls_client_ca, token_file;
  bool allow_reload = false;
  int max_threads = ServeOptions{}.max_threads;
  bool no_map_check = false;
  double map_check_timeout = MapChecker{}.timeout_seconds;
};

// --map FILE or --map ID=FILE.
std::vector<MapRegistry::Entry> MapEntries(const std::vector<std::string>& maps) {
  Require(!maps.empty(), "graspmap-serve: give at least one --map FILE (or ID=FILE)");
  std::vector<MapRegistry::Entry> entries;
  for (const auto& m : maps) {
    const auto eq = m.find('=');
    MapRegistry::Entry e;
    if (eq != std::string::npos && eq > 0) {
      e.id = m.substr(0, eq);
      e.file = m.substr(eq + 1);
    } else {
      e.file = m;
    }
    entries.push_back(e);
  }
  return entries;
}

// The child side of the map check: reads the whole file as the server would (shards
// too) and exits 0 only when it is sound (`graspmap map check` does the same).
// Then, unless it is a shard, it builds the served map as the server will (issue 43,
// finding 6: a map that read fine could still be refused, or ask for gigabytes, when
// served), under an address-space cap: 1 GiB plus 64 x the file's size (maps compress
// well below 64 x), at most half the machine's memory.
int CheckMapFile(const std::string& file) {
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(file, ec);
  const double phys = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGE_SIZE));
  double cap = (1u << 30) + 64.0 * static_cast<double>(ec ? 0 : bytes);
  if (phys > 0.0) cap = std::min(cap, std::max(0.5 * phys, static_cast<double>(1u << 30)));
  const rlimit limit{static_cast<rlim_t>(cap), static_cast<rlim_t>(cap)};
  ::setrlimit(RLIMIT_AS, &limit);
  store::ReadOptions options;
  options.allow_shard = true;
  store::MapData m = store::ReadMap(file, options);
  const auto schema = m.schema_version;
  const auto poses = m.num_poses();
  const auto voxels = m.num_voxels();
  const bool shard = m.shard.has_value();
  if (!shard) {
    try {
      const ServedMap served("check", file, std::move(m));
    } catch (const std::bad_alloc&) {
      Fail("{}: serving it needs more than the check's {:.1f} GB", file, cap / 1e9);
    }
  }
  fmt::print("{}: ok (schema {}, {} valid poses, {} voxels{})\n", file, schema, poses, voxels, shard ? ", a shard" : ", servable");
  return 0;
}

// Serves until SIGTERM or SIGINT (graceful: calls in flight finish, up to 5 s); SIGHUP
// rereads every map file (on error the previous maps stay served).
// SIGTERM or SIGINT during start-up: the running map check goes too, then the default.
extern "C" void EndStartUp(int sig) {
  KillRunningChildren();
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

int Serve(const ServeFlags& f) {
  // Start-up (the token, the map checks) keeps SIGTERM and SIGINT at their default, so
  // that they end a start-up that waits (issue 43, finding 9); SIGHUP waits for the
  // serving loop, which rereads the maps. SIGTERM and SIGINT are blocked just before
  // gRPC starts its threads, so that only sigwait below sees them.
  sigset_t hup, signals;
  sigemptyset(&hup);
  sigaddset(&hup, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &hup, nullptr);
  signals = hup;
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  ::signal(SIGTERM, EndStartUp);
  ::signal(SIGINT, EndStartUp);
  // Every map file is first read by `graspmap-serve --check-map FILE` in a child process,
  // so that a file that crashes or hangs the HDF5 reader (a replaced file before a
  // SIGHUP) cannot take the server down.
  MapChecker checker;
  if (!f.no_map_check) {
    const auto self = ExecutablePath();
    Require(!self.empty(), "graspmap-serve: cannot find its own executable for the map checks; use --no-map-check");
    checker.command = {self.string(), "--check-map"};
    Require(f.map_check_timeout > 0 && std::isfinite(f.map_check_timeout), "--map-check-timeout = {}; need > 0 s",
            f.map_check_timeout);
    checker.timeout_seconds = f.map_check_timeout;
  }
  MapRegistry registry(MapEntries(f.maps), checker);
  ServeOptions options;
  options.listen = f.listen;
  options.tls_cert_file = f.tls_cert;
  options.tls_key_file = f.tls_key;
  options.tls_client_ca_file = f.tls_client_ca;
  if (!f.token_file.empty()) options.token = ReadTokenFile(f.token_file);
  options.allow_reload = f.allow_reload;
  options.max_threads = f.max_threads;
  if (!IsLocalAddress(f.listen) && f.tls_cert.empty())
    fmt::print(stderr, "graspmap serve: warning: {} accepts connections from other machines without TLS: requests and any "
               "token travel in clear text (give --tls-cert and --tls-key)\n", f.listen);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  ::signal(SIGTERM, SIG_DFL);  // now only sigwait sees them
  ::signal(SIGINT, SIG_DFL);
  RunningServer running(registry, options);
  std::vector<std::string> ids;
  for (const auto& m : *registry.maps()) ids.push_back(fmt::format("{} ({} poses, {:.1f} MB)", m->id(), m->data().num_poses(),
                                                                   static_cast<double>(m->memory_bytes()) / 1e6));
  fmt::print("graspmap serve: listening on {}; maps: {}\n", running.address(), fmt::join(ids, ", "));
  std::fflush(stdout);
  while (true) {
    int sig = 0;
    sigwait(&signals, &sig);
    if (sig == SIGHUP) {
      try {
        registry.Reload();
        fmt::print("graspmap serve: reloaded {} maps\n", registry.maps()->size());
      } catch (const std::exception& e) {  // Error, or anything else: the previous maps stay
        fmt::print(stderr, "graspmap serve: reload failed, still serving the previous maps: {}\n", e.what());
      }
      std::fflush(stdout);
      continue;
    }
    fmt::print("graspmap serve: stopping (signal {})\n", sig);
    std::fflush(stdout);
    running.Shutdown(5.0);
    return 0;
  }
}

}  // namespace
}  // namespace graspmap::server

int main(int argc, char** argv) {
  using graspmap::server::ServeFlags;
  CLI::App app{"graspmap-serve: serve graspability maps over gRPC (thesis 4.3; server/README.md). "
               "`graspmap serve` runs this program.", "graspmap-serve"};
  app.set_version_flag("--version", "graspmap-serve " + graspmap::Version());
  ServeFlags f;
  auto* map = app.add_option("--map", f.maps, "Map file, or ID=FILE (default id: HAND/OBJECT); repeat for more");
  auto* check = app.add_option("--check-map", f.check_map,
                               "Only read this map file as the server would and exit 0 when it is sound (the map "
                               "check the server runs in a child before it reads a file)");
  map->excludes(check);
  app.add_option("--listen", f.listen, "Address (loopback unless told otherwise; port 0: any free port; unix:PATH)")
      ->capture_default_str();
  app.add_option("--tls-cert", f.tls_cert, "TLS: the server's certificate chain (PEM)");
  app.add_option("--tls-key", f.tls_key, "TLS: the server's private key (PEM)");
  app.add_option("--tls-client-ca", f.tls_client_ca, "Mutual TLS: accept only clients with a certificate this CA signed");
  app.add_option("--token-file", f.token_file, "Require this token (first line of the file) on every call");
  app.add_flag("--allow-reload", f.allow_reload, "Allow the ReloadMaps RPC (SIGHUP always reloads)");
  app.add_option("--max-threads", f.max_threads, "Threads for calls in flight; calls beyond get RESOURCE_EXHAUSTED")
      ->capture_default_str();
  app.add_flag("--no-map-check", f.no_map_check,
               "Read map files in this process only (default: each is first read by `graspmap-serve --check-map` in a "
               "child)");
  app.add_option("--map-check-timeout", f.map_check_timeout, "Seconds a map check may take before it is killed")
      ->capture_default_str();
  try {
    app.parse(argc, argv);
    if (!f.check_map.empty()) {
      // A check dies with the server that started it (a SIGTERM during start-up).
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (::getppid() == 1) return 1;  // the server is already gone
      return graspmap::server::CheckMapFile(f.check_map);
    }
    return graspmap::server::Serve(f);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const graspmap::Error& e) {
    std::fprintf(stderr, "graspmap serve: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "graspmap serve: internal error: %s\n", e.what());
    return 2;
  }
}
