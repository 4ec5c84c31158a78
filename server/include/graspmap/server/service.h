#pragma once
// The gRPC service: a thin adapter over the engine (engine.h). Requests are converted and
// validated at this edge; every failure becomes a status in one function (ToStatus).
#include <memory>
#include <string>

#include "graspmap/server/engine.h"

namespace grpc {
class Server;
}

namespace graspmap::server {

// The largest request message the server accepts (bytes).
inline constexpr int kMaxRequestBytes = 64 * 1024;

struct ServeOptions {
  // host:port (loopback unless told otherwise; port 0: any free port) or unix:PATH.
  std::string listen = "127.0.0.1:50051";
  // TLS: PEM files of the server's certificate chain and key; with a client CA, clients
  // must present a certificate it signed (mutual TLS). Empty: no TLS.
  std::string tls_cert_file, tls_key_file, tls_client_ca_file;
  // Every call must carry the metadata `authorization: Bearer TOKEN` (empty: no token).
  std::string token;
  // ReloadMaps over RPC (SIGHUP always reloads): off unless asked for.
  bool allow_reload = false;
  // Threads the server may use; each call in flight (a stream included) holds one, and a
  // call beyond them is refused with RESOURCE_EXHAUSTED.
  int max_threads = 64;
};

// A token from its file: the first line, without surrounding whitespace (a token on the
// command line would show in `ps`); 16..4096 characters. Throws Error naming flag and file.
std::string ReadTokenFile(const std::string& file, const char* flag = "--token-file");

// Whether `listen` only accepts local connections (a unix socket, or a loopback address).
bool IsLocalAddress(const std::string& listen);

// A running server. Shutdown waits for calls in flight up to the grace period, then
// cancels what is left.
class RunningServer {
 public:
  RunningServer(MapRegistry& registry, const ServeOptions& options);
  ~RunningServer();
  RunningServer(const RunningServer&) = delete;
  RunningServer& operator=(const RunningServer&) = delete;

  int port() const { return port_; }
  const std::string& address() const { return address_; }
  void Shutdown(double grace_seconds = 5.0);
  void Wait();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  std::string address_;
};

}  // namespace graspmap::server
