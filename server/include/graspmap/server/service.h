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
  std::string listen = "127.0.0.1:50051";  // loopback unless told otherwise; port 0: any free port
};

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
