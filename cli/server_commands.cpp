// graspmap serve / query: the query server (thesis 4.3) and a one-shot client.
#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <cstdio>

#include <fmt/format.h>
#include <grpcpp/grpcpp.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/server/engine.h"
#include "graspmap/server/service.h"
#include "graspmap/v1/graspmap.grpc.pb.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;
namespace pb = graspmap::v1;

struct ServeFlags {
  std::vector<std::string> maps;
  std::string listen = server::ServeOptions{}.listen;
};

// --map FILE or --map ID=FILE.
std::vector<server::MapRegistry::Entry> MapEntries(const std::vector<std::string>& maps) {
  Require(!maps.empty(), "graspmap serve: give at least one --map FILE (or ID=FILE)");
  std::vector<server::MapRegistry::Entry> entries;
  for (const auto& m : maps) {
    const auto eq = m.find('=');
    server::MapRegistry::Entry e;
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

// Serves until SIGTERM or SIGINT (graceful: calls in flight finish, up to 5 s); SIGHUP
// rereads every map file (on error the previous maps stay served).
void Serve(const ServeFlags& f) {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGHUP);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  // Blocked before gRPC starts its threads, so that only sigwait below sees them.
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  server::MapRegistry registry(MapEntries(f.maps));
  server::ServeOptions options;
  options.listen = f.listen;
  server::RunningServer running(registry, options);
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
      } catch (const Error& e) {
        fmt::print(stderr, "graspmap serve: reload failed, still serving the previous maps: {}\n", e.what());
      }
      std::fflush(stdout);
      continue;
    }
    fmt::print("graspmap serve: stopping (signal {})\n", sig);
    std::fflush(stdout);
    running.Shutdown(5.0);
    return;
  }
}

struct QueryFlags {
  std::string server = "127.0.0.1:50051", map;
  std::string hand_pose, object_pose = "0 0 0 1 0 0 0", init_orientation;
  std::string velocity = "0,0,0", gravity = "0,0,-1";
  int candidates = 0;
  double timeout = 5.0;
  std::optional<double> w4, w5, w6;
  bool json = false;
};

Eigen::Vector3d Vec3Flag(const std::string& text, const std::string& flag) {
  const auto v = ParseNumberList(text, flag);
  Require(v.size() == 3, "{} = {}: {} numbers; need 3", flag, text, v.size());
  return {v[0], v[1], v[2]};
}

void Set(const Eigen::Vector3d& v, pb::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

void Set(const Eigen::Quaterniond& q, pb::Quat* out) {
  out->set_w(q.w());
  out->set_x(q.x());
  out->set_y(q.y());
  out->set_z(q.z());
}

void Set(const Eigen::Isometry3d& X, pb::Pose* out) {
  Set(Eigen::Vector3d(X.translation()), out->mutable_p());
  Set(Eigen::Quaterniond(X.linear()), out->mutable_q());
}

json ToJson(const pb::Vec3& v) { return {v.x(), v.y(), v.z()}; }
json ToJson(const pb::Pose& p) { return {{"p", ToJson(p.p())}, {"q_wxyz", {p.q().w(), p.q().x(), p.q().y(), p.q().z()}}}; }

json ToJson(const pb::Candidate& c) {
  json contacts = json::array();
  for (const auto& k : c.grasp().contacts())
    contacts.push_back({{"finger", k.finger()}, {"p_O", ToJson(k.p_o())}, {"n_O", ToJson(k.n_o())}, {"region_size", k.region_size()}});
  const auto& t = c.terms();
  return {{"rank", c.rank()},
          {"lambda", c.lambda()},
          {"X_WT", ToJson(c.x_wt())},
          {"voxel", c.grasp().voxel()},
          {"orientation", c.grasp().orientation()},
          {"epsilon", c.grasp().epsilon()},
          {"max_weight_N", c.grasp().max_weight_n()},
          {"region_size_sum", c.grasp().region_size_sum()},
          {"q_goal", std::vector<double>(c.grasp().q_goal().begin(), c.grasp().q_goal().end())},
          {"contacts", contacts},
          {"terms", {{"f1", t.f1()}, {"f2", t.f2()}, {"f3", t.f3()}, {"theta_align", t.theta_align()},
                     {"theta_tot", t.theta_tot()}, {"theta_roll", t.theta_roll()}}}};
}

const char* ReasonName(pb::Reason r) {
  switch (r) {
    case pb::TARGET_FOUND: return "target_found";
    case pb::OUTSIDE_MOVING_AWAY: return "outside_moving_away";
    case pb::OUTSIDE_NOT_MOVING: return "outside_not_moving";
    case pb::NO_VALID_POSES: return "no_valid_poses";
    default: return "unspecified";
  }
}

// One RateTargetPose call; a failed call prints the status code and message and exits 1.
void Query(const QueryFlags& f) {
  Require(!f.map.empty(), "graspmap query: give --map ID (graspmap serve prints the ids)");
  Require(!f.hand_pose.empty(), "graspmap query: give --hand-pose \"x y z qw qx qy qz\" (the palm in the world)");
  pb::RateTargetPoseRequest request;
  request.set_map_id(f.map);
  const Eigen::Isometry3d X_WE = ParsePose(f.hand_pose, "--hand-pose");
  Set(ParsePose(f.object_pose, "--object-pose"), request.mutable_x_wo());
  Set(X_WE, request.mutable_x_we());
  Set(Vec3Flag(f.velocity, "--velocity"), request.mutable_v_user_w());
  Set(Vec3Flag(f.gravity, "--gravity"), request.mutable_gravity_w());
  Eigen::Quaterniond R_init(X_WE.linear());
  if (!f.init_orientation.empty()) {
    const auto q = ParseNumberList(f.init_orientation, "--init-orientation");
    Require(q.size() == 4, "--init-orientation = {}: {} numbers; need 4 (qw qx qy qz)", f.init_orientation, q.size());
    R_init = Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
  }
  Set(R_init, request.mutable_r_init_w());
  if (f.w4) request.set_w4(*f.w4);
  if (f.w5) request.set_w5(*f.w5);
  if (f.w6) request.set_w6(*f.w6);
  Require(f.candidates >= 0, "--candidates = {}; need >= 0", f.candidates);
  request.set_max_candidates(static_cast<std::uint32_t>(f.candidates));
  auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(f.server, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::microseconds(static_cast<std::int64_t>(f.timeout * 1e6)));
  pb::RateTargetPoseResponse response;
  const grpc::Status status = stub->RateTargetPose(&context, request, &response);
  Require(status.ok(), "graspmap query {}: {} (gRPC status {})", f.server, status.error_message(),
          static_cast<int>(status.error_code()));
  json candidates = json::array();
  for (const auto& c : response.candidates()) candidates.push_back(ToJson(c));
  json j = {{"reason", ReasonName(response.reason())},
            {"candidate_count", response.candidate_count()},
            {"p_o_W", ToJson(response.p_o_w())},
            {"p_out_W", ToJson(response.p_out_w())},
            {"candidates", candidates}};
  if (response.reason() == pb::TARGET_FOUND) {
    pb::Candidate target;
    *target.mutable_grasp() = response.grasp();
    *target.mutable_x_wt() = response.x_wt();
    *target.mutable_terms() = response.terms();
    target.set_lambda(response.lambda());
    target.set_rank(response.rank());
    j["target"] = ToJson(target);
  }
  if (f.json) {
    PrintJson(j);
    return;
  }
  fmt::print("{}: {} candidates\n", ReasonName(response.reason()), response.candidate_count());
  if (response.reason() == pb::TARGET_FOUND) {
    const auto& p = response.x_wt().p();
    const auto& q = response.x_wt().q();
    fmt::print("  target X_WT: p = ({:.4f}, {:.4f}, {:.4f}), q = ({:.4f}, {:.4f}, {:.4f}, {:.4f}); lambda {:.4g}\n", p.x(), p.y(),
               p.z(), q.w(), q.x(), q.y(), q.z(), response.lambda());
    fmt::print("  epsilon {:.4f}, max weight {:.2f} N, rICR points {}, voxel {}, orientation {}\n", response.grasp().epsilon(),
               response.grasp().max_weight_n(), response.grasp().region_size_sum(), response.grasp().voxel(),
               response.grasp().orientation());
  }
}

}  // namespace

void RegisterServerCommands(CLI::App& app) {
  auto fs = std::make_shared<ServeFlags>();
  auto* serve = app.add_subcommand("serve", "Serve graspability maps over gRPC (thesis 4.3; server/README.md)");
  serve->add_option("--map", fs->maps, "Map file, or ID=FILE (default id: HAND/OBJECT); repeat for more")->required();
  serve->add_option("--listen", fs->listen, "Address (loopback unless told otherwise; port 0: any free port)")
      ->capture_default_str();
  serve->callback([fs] { Serve(*fs); });

  auto fq = std::make_shared<QueryFlags>();
  auto* query = app.add_subcommand("query", "One RateTargetPose call to a running server");
  query->add_option("--server", fq->server, "Server address")->capture_default_str();
  query->add_option("--map", fq->map, "Map id (HAND/OBJECT, or as named at serve)")->required();
  query->add_option("--hand-pose", fq->hand_pose, "Palm pose in the world: \"x y z qw qx qy qz\" or a 4x4 matrix")->required();
  query->add_option("--object-pose", fq->object_pose, "Object pose in the world")->capture_default_str();
  query->add_option("--velocity", fq->velocity, "Commanded velocity v_user in the world (m/s)")->capture_default_str();
  query->add_option("--gravity", fq->gravity, "Gravity direction in the world")->capture_default_str();
  query->add_option("--init-orientation", fq->init_orientation, "R_init as qw,qx,qy,qz (default: the hand's)");
  query->add_option("--candidates", fq->candidates, "Ranked candidates to list")->capture_default_str();
  query->add_option("--w4", fq->w4, "Weight of theta_align (default 2)");
  query->add_option("--w5", fq->w5, "Weight of theta_tot (default 1)");
  query->add_option("--w6", fq->w6, "Weight of theta_roll (default 2)");
  query->add_option("--timeout", fq->timeout, "Deadline in seconds")->capture_default_str();
  query->add_flag("--json", fq->json, "Print JSON");
  query->callback([fq] { Query(*fq); });
}

}  // namespace graspmap::cli
