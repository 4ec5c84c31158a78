// graspmap serve / query: the query server (thesis 4.3) and a one-shot client.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include <atomic>
#include <cmath>
#include <chrono>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>
#include <cstdio>

#include <fmt/format.h>
#include <grpcpp/grpcpp.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"
#include "graspmap/server/engine.h"
#include "graspmap/server/fixture_sim.h"
#include "graspmap/server/service.h"
#include "graspmap/v1/graspmap.grpc.pb.h"

namespace graspmap::cli {
namespace {

using nlohmann::json;
namespace pb = graspmap::v1;

const char* StatusName(grpc::StatusCode c) {
  switch (c) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE (is the server running?)";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    default: return "error";
  }
}


std::string ReadText(const std::string& file, const char* flag) {
  std::ifstream in(file, std::ios::binary);
  Require(static_cast<bool>(in), "{} {}: cannot read", flag, file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// How a client reaches the server: TLS when given a CA (and a client certificate for
// mutual TLS), and the token as call metadata.
struct ClientAccess {
  std::string tls_ca, tls_cert, tls_key, token_file;
  std::shared_ptr<grpc::ChannelCredentials> Credentials() const {
    if (tls_ca.empty()) {
      Require(tls_cert.empty() && tls_key.empty(), "--tls-cert and --tls-key need --tls-ca");
      return grpc::InsecureChannelCredentials();
    }
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ReadText(tls_ca, "--tls-ca");
    if (!tls_cert.empty() || !tls_key.empty()) {
      Require(!tls_cert.empty() && !tls_key.empty(), "a client certificate needs both --tls-cert and --tls-key");
      ssl.pem_cert_chain = ReadText(tls_cert, "--tls-cert");
      ssl.pem_private_key = ReadText(tls_key, "--tls-key");
    }
    return grpc::SslCredentials(ssl);
  }
  void Authorize(grpc::ClientContext& context) const {
    if (!token_file.empty()) context.AddMetadata("authorization", "Bearer " + server::ReadTokenFile(token_file));
  }
};

void AddClientAccessFlags(CLI::App* cmd, ClientAccess& a) {
  cmd->add_option("--tls-ca", a.tls_ca, "Connect with TLS, trusting this CA (PEM) for the server's certificate");
  cmd->add_option("--tls-cert", a.tls_cert, "Client certificate (PEM) for mutual TLS");
  cmd->add_option("--tls-key", a.tls_key, "Client key (PEM) for mutual TLS");
  cmd->add_option("--token-file", a.token_file, "Send the token in this file (authorization: Bearer TOKEN)");
}

// `graspmap serve ARGS` runs graspmap-serve ARGS (next to this executable) in this
// process's place, so that the server is the lean executable whatever way it is started.
[[noreturn]] void ExecServe(const std::vector<std::string>& args) {
  const auto self = ExecutablePath();
  const auto serve = self.empty() ? std::filesystem::path() : self.parent_path() / "graspmap-serve";
  Require(!serve.empty() && ::access(serve.c_str(), X_OK) == 0,
          "graspmap serve runs graspmap-serve, which is not at {}: build or install it with graspmap",
          serve.empty() ? std::string("(cannot find this executable)") : serve.string());
  std::vector<std::string> argv_text{"graspmap-serve"};
  argv_text.insert(argv_text.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_text) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::fflush(stdout);
  std::fflush(stderr);
  ::execv(serve.c_str(), argv.data());
  Fail("graspmap serve: cannot run {}: {}", serve.string(), std::strerror(errno));
}

struct QueryFlags {
  std::string server = "127.0.0.1:50051", map;
  std::string hand_pose, object_pose = "0 0 0 1 0 0 0", init_orientation;
  std::string velocity = "0,0,0", gravity = "0,0,-1";
  int candidates = 0;
  double timeout = 5.0;
  std::optional<double> w4, w5, w6;
  std::string scene;  // JSON scene file
  std::string weight = "safe";  // f3's weight: safe or max
  double min_weight = 0.0;      // N
  bool json = false;
  ClientAccess access;
};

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

// A scene file (JSON; server/README.md "Scenes"):
//   {"planes": [{"n_W": [0, 0, 1], "offset": -0.06}],
//    "boxes": [{"X_WB": {"p": [x, y, z], "q_wxyz": [w, x, y, z]}, "half_extents": [hx, hy, hz]}],
//    "approach_distance": 0.1}
// Errors name the file and the field; the server checks the values (unit normals, ...).
pb::Scene ReadSceneFile(const std::string& file) {
  std::ifstream in(file);
  Require(static_cast<bool>(in), "--scene {}: cannot read", file);
  json j;
  try {
    j = json::parse(in);
  } catch (const std::exception& e) {
    Fail("--scene {}: not JSON: {}", file, e.what());
  }
  Require(j.is_object(), "--scene {}: need a JSON object with planes, boxes and approach_distance", file);
  for (const auto& [key, value] : j.items())
    Require(key == "planes" || key == "boxes" || key == "approach_distance", "--scene {}: unknown key \"{}\" (known: planes, "
            "boxes, approach_distance)", file, key);
  auto numbers = [&](const json& v, std::size_t n, const std::string& field) {
    Require(v.is_array() && v.size() == n && std::all_of(v.begin(), v.end(), [](const json& x) { return x.is_number(); }),
            "--scene {}: {} = {}; need {} numbers", file, field, v.dump(), n);
    std::vector<double> out;
    for (const auto& x : v) out.push_back(x.get<double>());
    return out;
  };
  pb::Scene scene;
  if (j.contains("planes")) {
    Require(j["planes"].is_array(), "--scene {}: planes must be a list", file);
    for (std::size_t i = 0; i < j["planes"].size(); ++i) {
      const auto& p = j["planes"][i];
      const std::string field = fmt::format("planes[{}]", i);
      Require(p.is_object() && p.contains("n_W") && p.contains("offset") && p["offset"].is_number(),
              "--scene {}: {} needs n_W (3 numbers) and offset (a number)", file, field);
      const auto n = numbers(p["n_W"], 3, field + ".n_W");
      auto* out = scene.add_planes();
      Set(Eigen::Vector3d(n[0], n[1], n[2]), out->mutable_n_w());
      out->set_offset(p["offset"].get<double>());
    }
  }
  if (j.contains("boxes")) {
    Require(j["boxes"].is_array(), "--scene {}: boxes must be a list", file);
    for (std::size_t i = 0; i < j["boxes"].size(); ++i) {
      const auto& b = j["boxes"][i];
      const std::string field = fmt::format("boxes[{}]", i);
      Require(b.is_object() && b.contains("X_WB") && b["X_WB"].is_object() && b.contains("half_extents"),
              "--scene {}: {} needs X_WB ({{\"p\": [3], \"q_wxyz\": [4]}}) and half_extents (3 numbers)", file, field);
      const auto p = numbers(b["X_WB"].value("p", json()), 3, field + ".X_WB.p");
      const auto q = numbers(b["X_WB"].value("q_wxyz", json::array({1, 0, 0, 0})), 4, field + ".X_WB.q_wxyz");
      const auto h = numbers(b["half_extents"], 3, field + ".half_extents");
      auto* out = scene.add_boxes();
      Set(Eigen::Vector3d(p[0], p[1], p[2]), out->mutable_x_wb()->mutable_p());
      auto* oq = out->mutable_x_wb()->mutable_q();
      oq->set_w(q[0]);
      oq->set_x(q[1]);
      oq->set_y(q[2]);
      oq->set_z(q[3]);
      Set(Eigen::Vector3d(h[0], h[1], h[2]), out->mutable_half_extents());
    }
  }
  if (j.contains("approach_distance")) {
    Require(j["approach_distance"].is_number(), "--scene {}: approach_distance must be a number (m)", file);
    scene.set_approach_distance(j["approach_distance"].get<double>());
  }
  return scene;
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
          {"safe_weight_N", c.grasp().has_safe_weight_n() ? json(c.grasp().safe_weight_n()) : json()},
          {"weight_N", c.grasp().weight_n()},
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
    case pb::BELOW_MIN_WEIGHT: return "below_min_weight";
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
  if (!f.scene.empty()) *request.mutable_scene() = ReadSceneFile(f.scene);
  Require(f.weight == "safe" || f.weight == "max", "--weight = {}; need safe or max", f.weight);
  request.set_weight(f.weight == "safe" ? pb::SAFE_WEIGHT : pb::MAX_WEIGHT);
  if (f.min_weight != 0.0) request.set_min_weight_n(f.min_weight);  // the server checks it
  auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(f.server, f.access.Credentials()));
  grpc::ClientContext context;
  f.access.Authorize(context);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::microseconds(static_cast<std::int64_t>(f.timeout * 1e6)));
  pb::RateTargetPoseResponse response;
  const grpc::Status status = stub->RateTargetPose(&context, request, &response);
  Require(status.ok(), "graspmap query {}: {}: {}", f.server, StatusName(status.error_code()), status.error_message());
  json candidates = json::array();
  for (const auto& c : response.candidates()) candidates.push_back(ToJson(c));
  json j = {{"reason", ReasonName(response.reason())},
            {"candidate_count", response.candidate_count()},
            {"scene_skipped", response.scene_skipped()},
            {"weight_used", response.weight_used() == pb::MAX_WEIGHT ? "max_weight" : "safe_weight"},
            {"below_min_weight", response.below_min_weight()},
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
  fmt::print("{}: {} candidates{}\n", ReasonName(response.reason()), response.candidate_count(),
             f.scene.empty() ? std::string() : fmt::format(", {} skipped for the scene", response.scene_skipped()));
  if (response.reason() == pb::TARGET_FOUND) {
    const auto& p = response.x_wt().p();
    const auto& q = response.x_wt().q();
    fmt::print("  target X_WT: p = ({:.4f}, {:.4f}, {:.4f}), q = ({:.4f}, {:.4f}, {:.4f}, {:.4f}); lambda {:.4g}\n", p.x(), p.y(),
               p.z(), q.w(), q.x(), q.y(), q.z(), response.lambda());
    fmt::print("  epsilon {:.4f}, max weight {:.2f} N, safe weight {}, f3 on {} ({:.2f} N), rICR points {}, voxel {}, orientation {}\n",
               response.grasp().epsilon(), response.grasp().max_weight_n(),
               response.grasp().has_safe_weight_n() ? fmt::format("{:.2f} N", response.grasp().safe_weight_n()) : std::string("-"),
               response.weight_used() == pb::MAX_WEIGHT ? "max_weight" : "safe_weight", response.grasp().weight_n(),
               response.grasp().region_size_sum(), response.grasp().voxel(), response.grasp().orientation());
  }
  // The ranked list of --candidates N (eq. 4.13's lambda, highest first).
  if (response.candidates_size() > 0) {
    fmt::print("  {:>4} {:>9} {:>7} {:>8} {:>8} {:>8} {:>8} {:>7} {:>11}  {}\n", "rank", "lambda", "f1", "f2", "f3", "epsilon",
               "weight", "voxel", "orientation", "X_WT p");
    for (const auto& c : response.candidates()) {
      const auto& p = c.x_wt().p();
      fmt::print("  {:>4} {:>9.4g} {:>7.3f} {:>8.3f} {:>8.3f} {:>8.4f} {:>8.2f} {:>7} {:>11}  ({:.4f}, {:.4f}, {:.4f})\n", c.rank(),
                 c.lambda(), c.terms().f1(), c.terms().f2(), c.terms().f3(), c.grasp().epsilon(), c.grasp().weight_n(),
                 c.grasp().voxel(), c.grasp().orientation(), p.x(), p.y(), p.z());
    }
  }
}

struct SimFlags {
  std::string map, server, map_id;
  int repetitions = server::StudyParams{}.repetitions;
  double position_noise = server::OperatorModel{}.position_noise;
  double direction_noise = server::OperatorModel{}.direction_noise_deg;
  double speed = server::OperatorModel{}.speed;
  std::uint64_t seed = 1;
  bool table = false;
  bool calibrate = false;
  bool json = false;
};

json CalibrationJson(const server::Calibration& c) {
  auto point = [](const server::CalibrationPoint& p) {
    auto summary = [](const server::ConditionSummary& s) {
      return json{{"trials", s.trials}, {"successes", s.successes}, {"mean_time_s", s.mean_time}, {"mean_path_m", s.mean_path}};
    };
    return json{{"position_noise", p.position_noise}, {"speed", p.speed}, {"error", p.error},
                {"manual_undistorted", summary(p.undistorted)}, {"manual_distorted", summary(p.distorted)}};
  };
  json grid = json::array();
  for (const auto& p : c.grid) grid.push_back(point(p));
  return {{"targets", "thesis Table 5.6, manual: 99.1 % in 8.8 s undistorted, 100 % in 9.4 s distorted (paths 0.80 and 0.87 m, not fitted)"},
          {"best", point(c.grid[c.best])}, {"grid", grid}};
}

// The row of (voxel, orientation) in the map, to match a server's reply to local data.
std::uint32_t RowOf(const store::MapData& d, std::uint32_t voxel, std::uint32_t orientation) {
  Require(voxel < d.num_voxels(), "server answered voxel {}; the local map has {} voxels: not the same map", voxel,
          d.num_voxels());
  const std::int64_t row = server::FindRow(d, voxel, orientation);
  if (row >= 0) return static_cast<std::uint32_t>(row);
  Fail("server answered a pose (voxel {}, orientation {}) the local map does not have: not the same map", voxel, orientation);
}

// Study 3 with the simulated operator, in process or against a server (--server).
void FixtureSim(const SimFlags& f) {
  const server::ServedMap map("local", f.map, store::ReadMap(f.map));
  server::StudyParams sp;
  sp.repetitions = f.repetitions;
  sp.seed = f.seed;
  Require(f.position_noise >= 0.0 && f.position_noise <= 0.5, "--position-noise = {}; need 0..0.5 m", f.position_noise);
  Require(f.direction_noise >= 0.0 && f.direction_noise <= 90.0, "--direction-noise = {}; need 0..90 degrees",
          f.direction_noise);
  Require(f.speed > 0.0 && f.speed <= 2.0, "--speed = {}; need 0..2 m/s", f.speed);
  sp.op.position_noise = f.position_noise;
  sp.op.direction_noise_deg = f.direction_noise;
  sp.op.speed = f.speed;
  sp.table = f.table;
  Require(!f.table || map.has_hand(), "--table: {} has no /hand group (written before schema 5), so hands cannot be kept out "
          "of the table; rebuild it with graspmap build", f.map);
  server::Rater rate;
  server::RateScratch scratch;
  std::unique_ptr<pb::GraspMap::Stub> stub;
  if (f.server.empty()) {
    rate = [&](const server::RateRequest& q) { return server::RateTargetPose(map, q, scratch); };
  } else {
    stub = pb::GraspMap::NewStub(grpc::CreateChannel(f.server, grpc::InsecureChannelCredentials()));
    const std::string id = f.map_id.empty() ? map.data().attrs.hand_name + "/" + map.data().attrs.object_name : f.map_id;
    rate = [&, id](const server::RateRequest& q) {
      pb::RateTargetPoseRequest r;
      r.set_map_id(id);
      Set(q.X_WO, r.mutable_x_wo());
      Set(q.gravity_W, r.mutable_gravity_w());
      Set(q.X_WE, r.mutable_x_we());
      Set(q.v_user_W, r.mutable_v_user_w());
      Set(q.R_init_W, r.mutable_r_init_w());
      if (q.current) {
        r.set_current_voxel(q.current->first);
        r.set_current_orientation(q.current->second);
      }
      if (q.scene) {
        for (const auto& plane : q.scene->planes) {
          auto* out = r.mutable_scene()->add_planes();
          Set(plane.n_W, out->mutable_n_w());
          out->set_offset(plane.offset);
        }
        r.mutable_scene()->set_approach_distance(q.scene->approach_distance);
      }
      grpc::ClientContext c;
      c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
      pb::RateTargetPoseResponse res;
      const grpc::Status st = stub->RateTargetPose(&c, r, &res);
      Require(st.ok(), "graspmap fixture-sim {}: {}: {}", f.server, StatusName(st.error_code()), st.error_message());
      server::RateResult out;
      out.candidate_count = res.candidate_count();
      if (res.reason() != pb::TARGET_FOUND) {
        out.reason = res.reason() == pb::OUTSIDE_MOVING_AWAY  ? server::RateReason::kOutsideMovingAway
                     : res.reason() == pb::OUTSIDE_NOT_MOVING ? server::RateReason::kOutsideNotMoving
                                                              : server::RateReason::kNoValidPoses;
        return out;
      }
      out.reason = server::RateReason::kTargetFound;
      out.target.row = RowOf(map.data(), res.grasp().voxel(), res.grasp().orientation());
      out.target.lambda = res.lambda();
      out.X_WT = server::PoseOfRow(map, q.X_WO, out.target.row);
      if (res.has_current_lambda()) {
        out.current.emplace();
        out.current->lambda = res.current_lambda();
      }
      return out;
    };
  }
  std::optional<server::Calibration> calibration;
  if (f.calibrate) {
    // Thesis 5.6.2: manual first, so that the assisted conditions are compared with an
    // operator who grasps manually as its participants did.
    calibration = server::CalibrateOperator(map, sp, server::CalibrationParams{});
    sp.op = calibration->op;
  }
  const server::StudyResult r = server::RunStudy(map, rate, sp);
  if (f.json) {
    json trials = json::array(), summary = json::array();
    for (const auto& t : r.trials)
      trials.push_back({{"condition", server::ToString(t.condition)}, {"start", server::ToString(t.start)},
                        {"distorted", t.distorted}, {"success", t.success}, {"outcome", t.outcome}, {"time_s", t.time},
                        {"path_m", t.path}, {"rate_calls", t.rate_calls}});
    for (const auto& s : r.summary)
      summary.push_back({{"condition", server::ToString(s.condition)}, {"distorted", s.distorted}, {"trials", s.trials},
                         {"successes", s.successes}, {"success_rate", s.trials ? double(s.successes) / s.trials : 0.0},
                         {"mean_time_s", s.mean_time}, {"mean_path_m", s.mean_path}});
    PrintJson({{"map", f.map}, {"seed", f.seed}, {"repetitions", f.repetitions},
               {"aim_O", {r.aim_O.x(), r.aim_O.y(), r.aim_O.z()}}, {"aim_graspable", r.aim_graspable},
               {"tcp_offset_m", r.tcp_offset}, {"table", f.table}, {"through_table", r.through_table},
               {"operator", {{"position_noise", sp.op.position_noise}, {"speed", sp.op.speed}, {"direction_noise_deg", sp.op.direction_noise_deg}}},
               {"calibration", calibration ? CalibrationJson(*calibration) : json(nullptr)}, {"summary", summary},
               {"trials", trials}});
    return;
  }
  if (calibration) {
    const auto& b = calibration->grid[calibration->best];
    fmt::print("Operator calibrated to the thesis's manual condition (Table 5.6: 99.1 % in 8.8 s undistorted, 100 % in 9.4 s "
               "distorted; its paths, 0.80 and 0.87 m, are not fitted) over {} grid points: position noise {} m, speed {} m/s; manual {}/{} in "
               "{:.2f} s over {:.3f} m undistorted, {}/{} in {:.2f} s over {:.3f} m distorted\n",
               calibration->grid.size(), b.position_noise, b.speed, b.undistorted.successes, b.undistorted.trials,
               b.undistorted.mean_time, b.undistorted.mean_path, b.distorted.successes, b.distorted.trials, b.distorted.mean_time,
               b.distorted.mean_path);
  }
  fmt::print("Study 3 (thesis 5.6.1), simulated operator, {} on {}{}; {} trials per condition (3 starts x {})\n",
             map.data().attrs.hand_name, map.data().attrs.object_name,
             f.table ? fmt::format(" on a table ({} grasps through it)", r.through_table) : "", 3 * f.repetitions, f.repetitions);
  fmt::print("| mapping | condition | success | mean time to trigger [s] | mean path [m] |\n| --- | --- | --- | --- | --- |\n");
  for (const auto& s : r.summary)
    fmt::print("| {} | {} | {}/{} | {:.2f} | {:.3f} |\n", s.distorted ? "distorted" : "undistorted", server::ToString(s.condition),
               s.successes, s.trials, s.mean_time, s.mean_path);
}

struct BenchFlags {
  std::string map;
  std::string scene;            // JSON scene file for every request
  std::string gravity = "0,0,-1";  // requests' gravity in the world (the object at the origin)
  int clients = 1;
  double seconds = 10.0;
  int stream_hz = 0;
  bool json = false;
};

struct Percentiles {
  double p50 = 0, p90 = 0, p99 = 0, max = 0;
  std::size_t count = 0;
};

Percentiles Summarize(std::vector<double> us) {
  Percentiles p;
  p.count = us.size();
  if (us.empty()) return p;
  std::sort(us.begin(), us.end());
  auto at = [&](double q) { return us[std::min(us.size() - 1, static_cast<std::size_t>(q * static_cast<double>(us.size())))]; };
  p.p50 = at(0.50);
  p.p90 = at(0.90);
  p.p99 = at(0.99);
  p.max = us.back();
  return p;
}

// Requests from hands around the object, moving towards it (seeded per client).
// Requests of the benchmark: the object at the world origin, the hand 0.5-0.8 m out in a
// random direction, moving towards it; every request with the same scene and gravity.
struct BenchSetup {
  std::optional<pb::Scene> scene;
  Eigen::Vector3d gravity_W{0.0, 0.0, -1.0};
};

pb::RateTargetPoseRequest BenchRequest(const std::string& id, const server::ServedMap& map, const BenchSetup& setup,
                                       std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  pb::RateTargetPoseRequest r;
  r.set_map_id(id);
  r.mutable_x_wo()->mutable_q()->set_w(1.0);
  Set(setup.gravity_W, r.mutable_gravity_w());
  if (setup.scene) *r.mutable_scene() = *setup.scene;
  Eigen::Vector3d dir(u(rng), u(rng), u(rng));
  dir.normalize();
  const Eigen::Vector3d p = map.com_O() + dir * (0.5 + 0.3 * std::abs(u(rng)));
  Set(p, r.mutable_x_we()->mutable_p());
  const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(map.approach_axis_P(), -dir);
  Set(q, r.mutable_x_we()->mutable_q());
  Set(q, r.mutable_r_init_w());
  Set(Eigen::Vector3d(-0.1 * dir), r.mutable_v_user_w());
  return r;
}

// A server in process on loopback, N client threads (each its own channel) for the
// given time, each alternating RateTargetPose and Ping (the empty RPC); or one
// StreamRate client at a fixed rate (--stream-hz).
void BenchServer(const BenchFlags& f) {
  Require(f.clients >= 1 && f.clients <= 256, "--clients = {}; need 1..256", f.clients);
  Require(f.seconds > 0.0 && f.seconds <= 3600.0, "--seconds = {}; need 0..3600", f.seconds);
  server::MapRegistry registry({{"", f.map}});
  const auto map = registry.maps()->front();
  BenchSetup setup;
  if (!f.scene.empty()) setup.scene = ReadSceneFile(f.scene);
  setup.gravity_W = Vec3Flag(f.gravity, "--gravity");
  Require(setup.gravity_W.norm() > 1e-9, "--gravity = {}: need a non-zero vector", f.gravity);
  server::ServeOptions o;
  o.listen = "127.0.0.1:0";
  server::RunningServer running(registry, o);
  auto channel = [&](int i) {
    grpc::ChannelArguments args;
    args.SetInt("graspmap.bench.client", i);  // a connection per client
    return grpc::CreateCustomChannel(running.address(), grpc::InsecureChannelCredentials(), args);
  };
  json out = {{"map", f.map}, {"address", running.address()}, {"clients", f.clients}, {"seconds", f.seconds},
              {"scene", f.scene}, {"gravity_W", {setup.gravity_W.x(), setup.gravity_W.y(), setup.gravity_W.z()}}};
  auto to_json = [](const Percentiles& p) {
    return json{{"count", p.count}, {"p50_us", p.p50}, {"p90_us", p.p90}, {"p99_us", p.p99}, {"max_us", p.max}};
  };
  using Clock = std::chrono::steady_clock;
  if (f.stream_hz > 0) {
    Require(f.stream_hz <= 20000, "--stream-hz = {}; need 1..20000", f.stream_hz);
    auto stub = pb::GraspMap::NewStub(channel(0));
    grpc::ClientContext context;
    auto stream = stub->StreamRate(&context);
    const auto period = std::chrono::nanoseconds(static_cast<std::int64_t>(1e9 / f.stream_hz));
    const auto n = static_cast<std::int64_t>(f.seconds * f.stream_hz);
    std::vector<Clock::time_point> sent(static_cast<std::size_t>(n));
    std::vector<double> latency;
    latency.reserve(static_cast<std::size_t>(n));
    std::int64_t late = 0, out_of_order = 0;
    std::thread reader([&] {
      pb::RateTargetPoseResponse res;
      std::int64_t expect = 0;
      while (stream->Read(&res)) {
        const auto now = Clock::now();
        const auto id = static_cast<std::int64_t>(res.request_id());
        out_of_order += id != expect;
        expect = id + 1;
        const double us = std::chrono::duration<double, std::micro>(now - sent[static_cast<std::size_t>(id)]).count();
        latency.push_back(us);
        late += us > 1e6 / f.stream_hz;  // not back before the next request was due
      }
    });
    std::mt19937_64 rng(1);
    auto next = Clock::now();
    for (std::int64_t i = 0; i < n; ++i) {
      pb::RateTargetPoseRequest r = BenchRequest(map->id(), *map, setup, rng);
      r.set_request_id(static_cast<std::uint64_t>(i));
      std::this_thread::sleep_until(next);
      sent[static_cast<std::size_t>(i)] = Clock::now();
      if (!stream->Write(r)) break;
      next += period;
    }
    stream->WritesDone();
    reader.join();
    const grpc::Status st = stream->Finish();
    const Percentiles p = Summarize(latency);
    const auto missed = n - static_cast<std::int64_t>(p.count);
    out["stream"] = {{"hz", f.stream_hz}, {"requests", n}, {"replies", p.count}, {"missed", missed},
                     {"late", late}, {"out_of_order", out_of_order}, {"latency", to_json(p)}, {"status", st.error_message()}};
    if (f.json) {
      PrintJson(out);
      return;
    }
    fmt::print("StreamRate at {} Hz for {} s: {} requests, {} replies, {} missed, {} later than one period, {} out of order\n",
               f.stream_hz, f.seconds, n, p.count, missed, late, out_of_order);
    fmt::print("  latency p50 {:.0f} us, p90 {:.0f} us, p99 {:.0f} us, max {:.0f} us\n", p.p50, p.p90, p.p99, p.max);
    return;
  }
  // Each client alternates RateTargetPose and Ping (the empty RPC), so that both see the
  // same load and the same machine: on a noisy machine, phases one after the other
  // drifted apart by more than the difference measured.
  std::vector<std::vector<double>> rate_us(static_cast<std::size_t>(f.clients)), ping_us(rate_us.size());
  std::vector<std::thread> threads;
  std::atomic<int> errors{0};
  const auto end = Clock::now() + std::chrono::microseconds(static_cast<std::int64_t>(f.seconds * 1e6));
  for (int c = 0; c < f.clients; ++c)
    threads.emplace_back([&, c] {
      auto stub = pb::GraspMap::NewStub(channel(c));
      std::mt19937_64 rng(static_cast<std::uint64_t>(c) + 1);
      auto& rate_lat = rate_us[static_cast<std::size_t>(c)];
      auto& ping_lat = ping_us[static_cast<std::size_t>(c)];
      while (Clock::now() < end) {
        const pb::RateTargetPoseRequest r = BenchRequest(map->id(), *map, setup, rng);
        {
          grpc::ClientContext context;
          pb::RateTargetPoseResponse res;
          const auto t0 = Clock::now();
          errors += !stub->RateTargetPose(&context, r, &res).ok();
          rate_lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
        {
          grpc::ClientContext context;
          pb::PingResponse res;
          const auto t0 = Clock::now();
          errors += !stub->Ping(&context, pb::PingRequest(), &res).ok();
          ping_lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
      }
    });
  for (auto& t : threads) t.join();
  Require(errors == 0, "graspmap bench server: {} calls failed", errors.load());
  auto all = [](const std::vector<std::vector<double>>& per) {
    std::vector<double> v;
    for (const auto& p : per) v.insert(v.end(), p.begin(), p.end());
    return Summarize(std::move(v));
  };
  const Percentiles rate = all(rate_us), ping = all(ping_us);
  out["rate_target_pose"] = to_json(rate);
  out["ping"] = to_json(ping);
  out["p50_ratio"] = ping.p50 > 0 ? rate.p50 / ping.p50 : 0.0;
  if (f.json) {
    PrintJson(out);
    return;
  }
  fmt::print("graspmap bench server: {} ({} poses), {} client{}, {} s, RateTargetPose and Ping alternating\n", map->id(), map->data().num_poses(), f.clients,
             f.clients > 1 ? "s" : "", f.seconds);
  fmt::print("| RPC | calls | p50 [us] | p90 [us] | p99 [us] | max [us] |\n| --- | --- | --- | --- | --- | --- |\n");
  fmt::print("| RateTargetPose | {} | {:.0f} | {:.0f} | {:.0f} | {:.0f} |\n", rate.count, rate.p50, rate.p90, rate.p99, rate.max);
  fmt::print("| Ping (empty) | {} | {:.0f} | {:.0f} | {:.0f} | {:.0f} |\n", ping.count, ping.p50, ping.p90, ping.p99, ping.max);
  fmt::print("RateTargetPose p50 / Ping p50 = {:.2f}\n", rate.p50 / std::max(1e-9, ping.p50));
}

}  // namespace

void RegisterServerCommands(CLI::App& app) {
  // Every argument goes to graspmap-serve as given (its --help included).
  auto* serve = app.add_subcommand("serve", "Serve graspability maps over gRPC: runs graspmap-serve with these "
                                            "arguments (`graspmap serve --help` lists them; server/README.md)");
  serve->allow_extras()->set_help_flag();
  serve->prefix_command();
  serve->callback([serve] { ExecServe(serve->remaining()); });

  auto fq = std::make_shared<QueryFlags>();
  auto* query = app.add_subcommand("query", "One RateTargetPose call to a running server");
  AddClientAccessFlags(query, fq->access);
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
  query->add_option("--scene", fq->scene, "Obstacles in the world: a JSON file of planes and boxes (server/README.md, Scenes)");
  query->add_option("--weight", fq->weight, "f3's and --min-weight's weight: safe (the liftable promise) or max (the thesis's)")
      ->capture_default_str();
  query->add_option("--min-weight", fq->min_weight, "Leave out candidates that hold less along the gravity (N)");
  query->add_flag("--json", fq->json, "Print JSON");
  query->callback([fq] { Query(*fq); });

  auto fsim = std::make_shared<SimFlags>();
  auto* sim = app.add_subcommand("fixture-sim", "Thesis Study 3 with a simulated operator: manual vs assisted positioning");
  sim->add_option("--map", fsim->map, "Map file (geometry and, without --server, the ratings)")->required();
  sim->add_option("--server", fsim->server, "Rate targets on this server instead of in process");
  sim->add_option("--map-id", fsim->map_id, "With --server: the map's id there (default HAND/OBJECT)");
  sim->add_option("--repetitions", fsim->repetitions, "Cycles of the three start positions")->capture_default_str();
  sim->add_option("--seed", fsim->seed, "Operator noise seed")->capture_default_str();
  sim->add_option("--position-noise", fsim->position_noise, "Operator's position misjudgement, std per axis (m)")
      ->capture_default_str();
  sim->add_option("--direction-noise", fsim->direction_noise, "Operator's command direction error, std (degrees)")
      ->capture_default_str();
  sim->add_option("--speed", fsim->speed, "Operator's commanded speed far from his aim (m/s)")->capture_default_str();
  sim->add_flag("--calibrate", fsim->calibrate,
                "First fit the operator's position noise and speed to the thesis's manual results (Table 5.6), then run the study with them");
  sim->add_flag("--table", fsim->table, "The object on a table (the plane under its box): hands kept out of it");
  sim->add_flag("--json", fsim->json, "Print JSON (summary and every trial)");
  sim->callback([fsim] { FixtureSim(*fsim); });

  auto fb = std::make_shared<BenchFlags>();
  CLI::App* bench = app.get_subcommands([](CLI::App* a) { return a->get_name() == "bench"; }).empty()
                        ? app.add_subcommand("bench", "Benchmarks")
                        : app.get_subcommand("bench");
  auto* bs = bench->add_subcommand("server", "Latency of RateTargetPose against an empty RPC, in-process server on loopback");
  bs->add_option("--map", fb->map, "Map file")->required();
  bs->add_option("--clients", fb->clients, "Concurrent clients, each with its own connection")->capture_default_str();
  bs->add_option("--seconds", fb->seconds, "How long the clients run")->capture_default_str();
  bs->add_option("--stream-hz", fb->stream_hz, "Instead: one StreamRate client at this rate (e.g. 1000)");
  bs->add_option("--scene", fb->scene, "Every request with this scene (JSON file of planes and boxes)");
  bs->add_option("--gravity", fb->gravity, "Requests' gravity in the world, x,y,z (the object at the origin)")->capture_default_str();
  bs->add_flag("--json", fb->json, "Print JSON");
  bs->callback([fb] { BenchServer(*fb); });
}

}  // namespace graspmap::cli
