// The gRPC adapter: proto <-> engine structs, validation at the edge, one status mapping.
#include "graspmap/server/service.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/support/server_interceptor.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string_view>

#include <fmt/format.h>

#include "graspmap/core/error.h"
#include "graspmap/store/map_stats.h"
#include "graspmap/v1/graspmap.grpc.pb.h"

namespace graspmap::server {
namespace {

namespace pb = graspmap::v1;

// Why a call failed, before it becomes a gRPC status.
enum class Failure {
  kInvalidArgument,
  kNotFound,
  kFailedPrecondition,
  kDeadlineExceeded,
  kUnauthenticated,
  kPermissionDenied,
  kInternal
};

struct CallError {
  Failure failure;
  std::string message;
};

// The one place failures become statuses.
grpc::Status ToStatus(const CallError& e) {
  switch (e.failure) {
    case Failure::kInvalidArgument: return {grpc::StatusCode::INVALID_ARGUMENT, e.message};
    case Failure::kNotFound: return {grpc::StatusCode::NOT_FOUND, e.message};
    case Failure::kFailedPrecondition: return {grpc::StatusCode::FAILED_PRECONDITION, e.message};
    case Failure::kDeadlineExceeded: return {grpc::StatusCode::DEADLINE_EXCEEDED, e.message};
    case Failure::kUnauthenticated: return {grpc::StatusCode::UNAUTHENTICATED, e.message};
    case Failure::kPermissionDenied: return {grpc::StatusCode::PERMISSION_DENIED, e.message};
    case Failure::kInternal: return {grpc::StatusCode::INTERNAL, e.message};
  }
  return {grpc::StatusCode::UNKNOWN, e.message};
}

// Equal strings, in time independent of where they differ (for the token).
bool SameSecret(std::string_view a, std::string_view b) {
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ (i < b.size() ? b[i] : 0));
  return diff == 0;
}

// The call's credentials: the bearer token, when the server has one.
void Authenticate(const ServeOptions& options, const grpc::ServerContext* context) {
  if (options.token.empty()) return;
  const auto& metadata = context->client_metadata();
  const auto it = metadata.find("authorization");
  const std::string_view given = it == metadata.end() ? std::string_view() : std::string_view(it->second.data(), it->second.size());
  if (!SameSecret(given, "Bearer " + options.token))
    throw CallError{Failure::kUnauthenticated, it == metadata.end() ? "this server needs a token (metadata authorization: Bearer TOKEN)"
                                                                    : "the token is not this server's"};
}

// Every call of the services gRPC adds (health, reflection) needs the token too (issue
// 43, finding 4: they answered without it, and token-less reflection streams held every
// thread). Calls without it are cancelled as their metadata arrives, before any handler
// can wait on them, so they hold no thread; the client sees CANCELLED (these handlers
// cannot return UNAUTHENTICATED). Our own service's calls are checked by Handle.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  TokenInterceptor(grpc::experimental::ServerRpcInfo* info, const std::string* expected) : info_(info), expected_(expected) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
      const auto* metadata = methods->GetRecvInitialMetadata();
      bool ok = false;
      if (metadata) {
        const auto it = metadata->find("authorization");
        ok = it != metadata->end() && SameSecret(std::string_view(it->second.data(), it->second.size()), *expected_);
      }
      if (!ok) info_->server_context()->TryCancel();
    }
    methods->Proceed();
  }

 private:
  grpc::experimental::ServerRpcInfo* info_;
  const std::string* expected_;  // "Bearer TOKEN"
};

class TokenInterceptorFactory final : public grpc::experimental::ServerInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(const std::string& token) : expected_("Bearer " + token) {}
  grpc::experimental::Interceptor* CreateServerInterceptor(grpc::experimental::ServerRpcInfo* info) override {
    if (std::string_view(info->method()).starts_with("/graspmap.v1.GraspMap/")) return nullptr;  // Handle checks these
    return new TokenInterceptor(info, &expected_);
  }

 private:
  const std::string expected_;
};

// Runs a handler and maps every failure to its status, here only: RequestError (request
// conversion, the engine's checks of a request; the message names the field) is
// INVALID_ARGUMENT, MapPreconditionError a map that lacks what the request needs
// (FAILED_PRECONDITION), CallError says its own kind, and any other error (a damaged map,
// a bug) is INTERNAL, not the client's mistake.
template <class F>
grpc::Status Handle(const ServeOptions& options, grpc::ServerContext* context, F&& f) {
  try {
    Authenticate(options, context);
    // No IsCancelled() here or per stream message: in the sync API it plucks the
    // completion queue (grpc/grpc#2534), about 20 us a call on our machine, more than a
    // whole rating; a cancelled stream ends Read or Write, and gRPC drops the reply of a
    // cancelled unary call.
    if (context->deadline() < std::chrono::system_clock::now())
      throw CallError{Failure::kDeadlineExceeded, "the deadline passed before the call started"};
    f();
    return grpc::Status::OK;
  } catch (const CallError& e) {
    return ToStatus(e);
  } catch (const RequestError& e) {
    return ToStatus({Failure::kInvalidArgument, e.what()});
  } catch (const MapPreconditionError& e) {
    return ToStatus({Failure::kFailedPrecondition, e.what()});
  } catch (const DeadlineError& e) {
    return ToStatus({Failure::kDeadlineExceeded, e.what()});
  } catch (const std::exception& e) {
    return ToStatus({Failure::kInternal, e.what()});
  }
}

// A request field's name ("scene.boxes[3].X_WB.q"), spelled out only for an error
// message: a request with a scene converts dozens of fields, and naming each up front
// cost microseconds per call.
struct Field {
  std::string_view name;
  int index = -1;           // name[index] when >= 0
  std::string_view member;  // then .member, when given
  std::string_view leaf;    // then .leaf, when given
  Field(const char* n) : name(n) {}  // NOLINT: implicit from a literal
  Field(std::string_view n, int i, std::string_view m) : name(n), index(i), member(m) {}
  Field Leaf(std::string_view l) const {
    Field f = *this;
    f.leaf = l;
    return f;
  }
  std::string str() const {
    std::string s(name);
    if (index >= 0) s += fmt::format("[{}]", index);
    if (!member.empty()) (s += '.') += member;
    if (!leaf.empty()) (s += '.') += leaf;
    return s;
  }
};

void RequireFiniteField(double v, const std::string& field) {
  RequireRequest(std::isfinite(v), "{} = {}; need a finite number", field, v);
}

void RequireFiniteComponent(double v, const Field& field, const char* component) {
  if (!std::isfinite(v)) throw RequestError(fmt::format("{}.{} = {}; need a finite number", field.str(), component, v));
}

Eigen::Vector3d FromProto(const pb::Vec3& v, const Field& field) {
  RequireFiniteComponent(v.x(), field, "x");
  RequireFiniteComponent(v.y(), field, "y");
  RequireFiniteComponent(v.z(), field, "z");
  return {v.x(), v.y(), v.z()};
}

Eigen::Quaterniond FromProto(const pb::Quat& q, const Field& field) {
  RequireFiniteComponent(q.w(), field, "w");
  RequireFiniteComponent(q.x(), field, "x");
  RequireFiniteComponent(q.y(), field, "y");
  RequireFiniteComponent(q.z(), field, "z");
  const double n = std::sqrt(q.w() * q.w() + q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  if (std::abs(n - 1.0) > kQuatTolerance)
    throw RequestError(fmt::format("{} has norm {}; need a unit quaternion (within {})", field.str(), n, kQuatTolerance));
  return Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized();
}

Eigen::Isometry3d FromProto(const pb::Pose& p, const Field& field) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = FromProto(p.p(), field.Leaf("p"));
  X.linear() = FromProto(p.q(), field.Leaf("q")).toRotationMatrix();
  return X;
}

void ToProto(const Eigen::Vector3d& v, pb::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

void ToProto(const Eigen::Isometry3d& X, pb::Pose* out) {
  ToProto(Eigen::Vector3d(X.translation()), out->mutable_p());
  const Eigen::Quaterniond q(X.linear());
  out->mutable_q()->set_w(q.w());
  out->mutable_q()->set_x(q.x());
  out->mutable_q()->set_y(q.y());
  out->mutable_q()->set_z(q.z());
}

std::shared_ptr<const ServedMap> FindMap(const MapRegistry& registry, const std::string& id) {
  RequireRequest(!id.empty(), "map_id is empty; ListMaps gives the ids");
  auto map = registry.Find(id);
  if (!map)
    throw CallError{Failure::kNotFound, fmt::format("map_id \"{}\" is not served; ListMaps gives the ids",
                                                    id.size() > 64 ? id.substr(0, 64) + "..." : id)};
  return map;
}

RatingWeights Weights(bool has4, double w4, bool has5, double w5, bool has6, double w6) {
  RatingWeights w;
  if (has4) w.w4 = w4;
  if (has5) w.w5 = w5;
  if (has6) w.w6 = w6;
  return w;
}

// The proto scene (unset optional fields: the engine's defaults; Validate names the rest).
Scene FromProto(const pb::Scene& s) {
  Scene scene;
  RequireRequest(s.planes_size() <= kMaxSceneObstacles && s.boxes_size() <= kMaxSceneObstacles,
          "scene: {} planes and {} boxes; need at most {} of each", s.planes_size(), s.boxes_size(), kMaxSceneObstacles);
  for (int i = 0; i < s.planes_size(); ++i) {
    SupportPlane p;
    p.n_W = FromProto(s.planes(i).n_w(), Field("scene.planes", i, "n_W"));
    p.offset = s.planes(i).offset();
    scene.planes.push_back(p);
  }
  for (int i = 0; i < s.boxes_size(); ++i) {
    ObstacleBox b;
    b.X_WB = FromProto(s.boxes(i).x_wb(), Field("scene.boxes", i, "X_WB"));
    b.half_extents = FromProto(s.boxes(i).half_extents(), Field("scene.boxes", i, "half_extents"));
    scene.boxes.push_back(b);
  }
  if (s.has_approach_distance()) scene.approach_distance = s.approach_distance();
  return scene;
}

// The fields RateTargetPose and GraspsNear share (the same names in both messages).
template <class Request>
RateRequest CommonFromProto(const Request& r) {
  RateRequest q;
  q.X_WO = FromProto(r.x_wo(), "X_WO");
  q.gravity_W = FromProto(r.gravity_w(), "gravity_W");
  q.X_WE = FromProto(r.x_we(), "X_WE");
  q.R_init_W = FromProto(r.r_init_w(), "R_init_W");
  q.weights = Weights(r.has_w4(), r.w4(), r.has_w5(), r.w5(), r.has_w6(), r.w6());
  RequireRequest(r.max_candidates() <= 100000, "max_candidates = {}; need 0..100000", r.max_candidates());
  q.max_candidates = static_cast<int>(r.max_candidates());
  if (r.has_scene()) q.scene = FromProto(r.scene());
  if (r.has_min_weight_n()) q.min_weight = r.min_weight_n();
  switch (r.weight()) {
    case pb::WEIGHT_KIND_UNSPECIFIED:
    case pb::SAFE_WEIGHT: q.weight_kind = WeightKind::kSafe; break;
    case pb::MAX_WEIGHT: q.weight_kind = WeightKind::kMax; break;
    default: RequireRequest(false, "weight = {}; need SAFE_WEIGHT (1) or MAX_WEIGHT (2)", static_cast<int>(r.weight()));
  }
  return q;
}

pb::WeightKind ToProto(WeightKind kind) { return kind == WeightKind::kSafe ? pb::SAFE_WEIGHT : pb::MAX_WEIGHT; }

RateRequest FromProto(const pb::RateTargetPoseRequest& r) {
  RateRequest q = CommonFromProto(r);
  q.v_user_W = FromProto(r.v_user_w(), "v_user_W");
  RequireRequest(r.has_current_voxel() == r.has_current_orientation(),
                 "current_voxel and current_orientation must be given together");
  if (r.has_current_voxel()) q.current = std::pair{r.current_voxel(), r.current_orientation()};
  return q;
}

// The stored grasp of a rated pose (its weight along the request's gravity).
void ToProto(const ServedMap& map, const RatedPose& rp, pb::GraspRecord* g) {
  const GraspView v = ViewGrasp(map, rp.row);
  g->set_voxel(v.voxel);
  g->set_orientation(v.orientation);
  ToProto(PoseOfRow(map, Eigen::Isometry3d::Identity(), v.row), g->mutable_x_ot());
  g->set_epsilon(v.epsilon);
  g->set_max_weight_n(v.max_weight);
  if (!std::isnan(v.safe_weight)) g->set_safe_weight_n(v.safe_weight);
  for (const auto& c : v.contacts) {
    auto* out = g->add_contacts();
    out->set_finger(map.data().attrs.finger_names[c.finger]);
    ToProto(c.p_O, out->mutable_p_o());
    ToProto(c.n_O, out->mutable_n_o());
    out->set_region_size(c.region_size);
  }
  g->set_region_size_sum(v.region_size_sum);
  g->set_weight_n(rp.weight);
  g->mutable_q_goal()->Reserve(static_cast<int>(v.q_goal.size()));
  for (const float q : v.q_goal) g->add_q_goal(q);
}

void ToProto(const RatingTerms& terms, pb::RatingTerms* t) {
  t->set_f1(terms.f1);
  t->set_f2(terms.f2);
  t->set_f3(terms.f3);
  t->set_theta_align(terms.theta_align);
  t->set_theta_tot(terms.theta_tot);
  t->set_theta_roll(terms.theta_roll);
}

void ToProto(const ServedMap& map, const Eigen::Isometry3d& X_WO, const RatedPose& rp, pb::Candidate* out) {
  ToProto(map, rp, out->mutable_grasp());
  ToProto(PoseOfRow(map, X_WO, rp.row), out->mutable_x_wt());
  out->set_lambda(rp.lambda);
  out->set_rank(static_cast<std::uint32_t>(rp.rank));
  ToProto(rp.terms, out->mutable_terms());
}

pb::Reason ToProto(RateReason r) {
  switch (r) {
    case RateReason::kTargetFound: return pb::TARGET_FOUND;
    case RateReason::kOutsideMovingAway: return pb::OUTSIDE_MOVING_AWAY;
    case RateReason::kOutsideNotMoving: return pb::OUTSIDE_NOT_MOVING;
    case RateReason::kNoValidPoses: return pb::NO_VALID_POSES;
    case RateReason::kBelowMinWeight: return pb::BELOW_MIN_WEIGHT;
  }
  return pb::REASON_UNSPECIFIED;
}

// The call's deadline on the engine's clock (none: max).
std::chrono::steady_clock::time_point DeadlineOf(const grpc::ServerContext& context) {
  const auto deadline = context.deadline();
  if (deadline >= std::chrono::system_clock::time_point::max() - std::chrono::hours(24 * 365)) return std::chrono::steady_clock::time_point::max();
  return std::chrono::steady_clock::now() +
         std::chrono::duration_cast<std::chrono::steady_clock::duration>(deadline - std::chrono::system_clock::now());
}

void Rate(const MapRegistry& registry, const pb::RateTargetPoseRequest& request, RateScratch& scratch,
          pb::RateTargetPoseResponse* response, std::chrono::steady_clock::time_point deadline) {
  const auto map = FindMap(registry, request.map_id());
  RateRequest q = FromProto(request);
  q.deadline = deadline;
  const RateResult r = RateTargetPose(*map, q, scratch);
  response->set_request_id(request.request_id());
  response->set_reason(ToProto(r.reason));
  response->set_candidate_count(static_cast<std::uint32_t>(r.candidate_count));
  response->set_scene_skipped(static_cast<std::uint32_t>(r.scene_skipped));
  response->set_weight_used(ToProto(r.weight_kind));
  response->set_below_min_weight(static_cast<std::uint32_t>(r.below_min_weight));
  ToProto(r.p_o_W, response->mutable_p_o_w());
  ToProto(r.p_out_W, response->mutable_p_out_w());
  if (r.reason == RateReason::kTargetFound) {
    ToProto(r.X_WT, response->mutable_x_wt());
    response->set_lambda(r.target.lambda);
    response->set_rank(static_cast<std::uint32_t>(r.target.rank));
    ToProto(*map, r.target, response->mutable_grasp());
    ToProto(r.target.terms, response->mutable_terms());
    for (const auto& rp : r.ranked) ToProto(*map, q.X_WO, rp, response->add_candidates());
  }
  if (r.current) {
    response->set_current_lambda(r.current->lambda);
    response->set_current_rank(static_cast<std::uint32_t>(r.current->rank));
  }
}

void Summarize(const ServedMap& m, pb::MapSummary* out) {
  const auto& d = m.data();
  const store::MapSummary& s = m.summary();
  out->set_map_id(m.id());
  out->set_hand(d.attrs.hand_name);
  out->set_object(d.attrs.object_name);
  out->set_file(m.file().string());
  out->set_voxels(d.num_voxels());
  out->set_k_z(d.attrs.k_z);
  out->set_k_xy(d.attrs.k_xy);
  out->set_resolution(d.resolution);
  out->set_potential_poses(d.stats.potential);
  out->set_valid_poses(d.stats.valid);
  out->set_voxels_with_valid_poses(s.voxels_with_valid);
  out->set_max_valid_per_voxel(s.max_valid_per_voxel);
  out->set_mean_valid_per_voxel(s.mean_valid_per_voxel);
  out->set_std_valid_per_voxel(s.std_valid_per_voxel);
}

class Service final : public pb::GraspMap::Service {
 public:
  Service(MapRegistry& registry, const ServeOptions& options) : registry_(registry), options_(options) {}

  grpc::Status ListMaps(grpc::ServerContext* context, const pb::ListMapsRequest*, pb::ListMapsResponse* response) override {
    return Handle(options_, context, [&] {
      for (const auto& m : *registry_.maps()) Summarize(*m, response->add_maps());
    });
  }

  grpc::Status GetMapInfo(grpc::ServerContext* context, const pb::GetMapInfoRequest* request, pb::MapInfo* info) override {
    return Handle(options_, context, [&] {
      const auto m = FindMap(registry_, request->map_id());
      const auto& d = m->data();
      Summarize(*m, info->mutable_summary());
      for (const auto& f : d.attrs.finger_names) info->add_finger_names(f);
      for (const auto& j : d.attrs.joint_names) info->add_joint_names(j);
      info->set_mu(d.attrs.mu);
      info->set_alpha(d.attrs.alpha);
      info->set_cone_edges(d.attrs.cone_edges);
      info->set_l_hand(d.attrs.l_hand);
      info->set_object_mass(d.attrs.object_mass);
      ToProto(m->com_O(), info->mutable_com_o());
      ToProto(Eigen::Vector3d(d.attrs.gravity_O[0], d.attrs.gravity_O[1], d.attrs.gravity_O[2]), info->mutable_gravity_o());
      ToProto(m->box_O().min(), info->mutable_box_min_o());
      ToProto(m->box_O().max(), info->mutable_box_max_o());
      info->set_d1(m->d1());
      info->set_d2(m->d2());
      info->set_collision(d.stats.collision);
      info->set_unreachable(d.stats.unreachable);
      info->set_one_finger(d.stats.one_finger);
      info->set_no_fc(d.stats.no_fc);
      info->set_goal_collision(d.stats.goal_collision);
      info->set_inclusion(d.attrs.inclusion);
      info->set_software_version(d.attrs.software_version);
      info->set_created_utc(d.attrs.created_utc);
    });
  }

  grpc::Status RateTargetPose(grpc::ServerContext* context, const pb::RateTargetPoseRequest* request,
                              pb::RateTargetPoseResponse* response) override {
    return Handle(options_, context, [&] {
      thread_local RateScratch scratch;  // gRPC's sync server runs calls on its own pool
      Rate(registry_, *request, scratch, response, DeadlineOf(*context));
    });
  }

  grpc::Status StreamRate(grpc::ServerContext* context,
                          grpc::ServerReaderWriter<pb::RateTargetPoseResponse, pb::RateTargetPoseRequest>* stream) override {
    return Handle(options_, context, [&] {
      RateScratch scratch;
      const auto deadline = DeadlineOf(*context);  // the stream's
      pb::RateTargetPoseRequest request;
      pb::RateTargetPoseResponse response;
      while (stream->Read(&request)) {
        response.Clear();
        // A bad request ends the stream with INVALID_ARGUMENT naming the field and the
        // request id, so that the client knows which one.
        try {
          Rate(registry_, request, scratch, &response, deadline);
        } catch (const RequestError& e) {
          throw RequestError(fmt::format("request_id {}: {}", request.request_id(), e.what()));
        } catch (const MapPreconditionError& e) {
          throw MapPreconditionError(fmt::format("request_id {}: {}", request.request_id(), e.what()));
        } catch (const DeadlineError& e) {
          throw DeadlineError(fmt::format("request_id {}: {}", request.request_id(), e.what()));
        } catch (const Error& e) {
          throw Error(fmt::format("request_id {}: {}", request.request_id(), e.what()));
        }
        if (!stream->Write(response)) break;  // the client went away
      }
    });
  }

  grpc::Status GraspsNear(grpc::ServerContext* context, const pb::GraspsNearRequest* request,
                          pb::GraspsNearResponse* response) override {
    return Handle(options_, context, [&] {
      const auto m = FindMap(registry_, request->map_id());
      RateRequest q = CommonFromProto(*request);
      q.deadline = DeadlineOf(*context);
      if (request->has_approach_cone()) {
        const Eigen::Vector3d axis = FromProto(request->approach_cone().axis_w(), "approach_cone.axis_W");
        // Checked before it is normalised: 1e200 would overflow to a zero axis.
        RequireRequest(axis.cwiseAbs().maxCoeff() <= 1e6, "approach_cone.axis_W = ({}, {}, {}); need coordinates within +-1e+06",
                       axis.x(), axis.y(), axis.z());
        const double deg = request->approach_cone().max_angle_deg();
        RequireFiniteField(deg, "approach_cone.max_angle_deg");
        q.approach_cone_W = std::pair{axis.norm() > 0.0 ? Eigen::Vector3d(axis.normalized()) : axis, deg * std::numbers::pi / 180.0};
      }
      const auto& names = m->data().attrs.finger_names;
      for (const auto& name : request->required_fingers()) {
        const auto it = std::find(names.begin(), names.end(), name);
        RequireRequest(it != names.end(), "required_fingers: \"{}\" is not a finger of map {} (it has {})",
                name.size() > 64 ? name.substr(0, 64) + "..." : name, m->id(), fmt::join(names, ", "));
        q.required_fingers |= 1u << static_cast<unsigned>(it - names.begin());
      }
      thread_local RateScratch scratch;
      const NearResult r = server::GraspsNear(*m, q, scratch);
      response->set_weight_used(ToProto(r.weight_kind));
      if (r.voxel < 0) return;
      response->set_scene_skipped(static_cast<std::uint32_t>(r.scene_skipped));
      response->set_voxel(static_cast<std::uint32_t>(r.voxel));
      response->set_distance(r.distance);
      for (const auto& rp : r.ranked) ToProto(*m, q.X_WO, rp, response->add_candidates());
    });
  }

  grpc::Status ReloadMaps(grpc::ServerContext* context, const pb::ReloadMapsRequest*, pb::ReloadMapsResponse* response) override {
    return Handle(options_, context, [&] {
      if (!options_.allow_reload)
        throw CallError{Failure::kPermissionDenied,
                        "ReloadMaps is off on this server (start it with --allow-reload, or send it SIGHUP)"};
      try {
        registry_.Reload();
      } catch (const std::exception& e) {  // Error, or anything else: the previous maps stay
        throw CallError{Failure::kFailedPrecondition, fmt::format("reload failed, still serving the previous maps: {}", e.what())};
      }
      for (const auto& m : *registry_.maps()) Summarize(*m, response->add_maps());
    });
  }

  // Ping needs the token like every call (issue 43, finding 4).
  grpc::Status Ping(grpc::ServerContext* context, const pb::PingRequest*, pb::PingResponse*) override {
    return Handle(options_, context, [] {});
  }

 private:
  MapRegistry& registry_;
  const ServeOptions options_;
};


// A PEM file holding a block of `kind` ("CERTIFICATE", or "PRIVATE KEY" for any key):
// swapped or garbage files are named here, not as a failed listen (issue 43, finding 13).
std::string ReadPem(const std::string& file, const char* what, std::string_view kind) {
  std::ifstream in(file, std::ios::binary);
  Require(static_cast<bool>(in), "{} {}: cannot read", what, file);
  std::stringstream text;
  text << in.rdbuf();
  const std::string pem = text.str();
  Require(pem.find("-----BEGIN") != std::string::npos, "{} {}: not a PEM file", what, file);
  bool found = false;
  for (std::size_t at = pem.find("-----BEGIN "); at != std::string::npos && !found; at = pem.find("-----BEGIN ", at + 1)) {
    const auto end = pem.find("-----", at + 11);
    if (end == std::string::npos) break;
    const std::string_view label(pem.data() + at + 11, end - at - 11);
    found = kind == "PRIVATE KEY" ? label.ends_with("PRIVATE KEY") : label == kind;
  }
  Require(found, "{} {}: a PEM file without a {} block{}", what, file, kind,
          pem.find("PRIVATE KEY-----") != std::string::npos && kind == "CERTIFICATE" ? " (it holds a private key: are --tls-cert and --tls-key swapped?)"
          : pem.find("BEGIN CERTIFICATE") != std::string::npos && kind == "PRIVATE KEY" ? " (it holds a certificate: are --tls-cert and --tls-key swapped?)"
                                                                                        : "");
  return pem;
}

// A --listen address gRPC can bind: unix:PATH, or HOST:PORT with the port given
// (without one gRPC binds 443). unix-abstract: is refused: its name would be shown wrong
// and it has no file whose permissions guard it.
void CheckListenAddress(const std::string& listen) {
  Require(listen.rfind("unix-abstract:", 0) != 0, "--listen {}: abstract unix sockets are not supported; use unix:PATH", listen);
  if (listen.rfind("unix:", 0) == 0) {
    Require(listen.size() > 5, "--listen {}: need unix:PATH", listen);
    // gRPC replaces a socket file in its way, so a second server would take the path from
    // a live one (issue 43, finding 8): refuse when one answers there. A stale socket
    // (connection refused) is replaced, as after a crash.
    const std::string path = listen.substr(5);
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    Require(path.size() < sizeof(address.sun_path), "--listen {}: a path of {} bytes; need fewer than {}", listen, path.size(),
            sizeof(address.sun_path));
    std::memcpy(address.sun_path, path.data(), path.size());
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0 && S_ISSOCK(st.st_mode)) {
      const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
      const bool live = fd >= 0 && ::connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)) == 0;
      if (fd >= 0) ::close(fd);
      Require(!live, "--listen {}: a server already answers on this socket; stop it or choose another path", listen);
    }
    return;
  }
  const auto colon = listen.rfind(':');
  const bool bracketed = !listen.empty() && listen.front() == '[';
  Require(colon != std::string::npos && (!bracketed || colon > listen.find(']')),
          "--listen {}: need HOST:PORT (port 0: any free port) or unix:PATH", listen);
  const std::string port = listen.substr(colon + 1);
  Require(!port.empty() && port.size() <= 5 && port.find_first_not_of("0123456789") == std::string::npos && std::stoi(port) <= 65535,
          "--listen {}: port \"{}\"; need 0..65535", listen, port);
}

std::shared_ptr<grpc::ServerCredentials> Credentials(const ServeOptions& o) {
  if (o.tls_cert_file.empty() && o.tls_key_file.empty()) {
    Require(o.tls_client_ca_file.empty(), "--tls-client-ca {} needs --tls-cert and --tls-key", o.tls_client_ca_file);
    return grpc::InsecureServerCredentials();
  }
  Require(!o.tls_cert_file.empty() && !o.tls_key_file.empty(), "TLS needs both --tls-cert and --tls-key");
  grpc::SslServerCredentialsOptions ssl;
  ssl.pem_key_cert_pairs.push_back({ReadPem(o.tls_key_file, "--tls-key", "PRIVATE KEY"), ReadPem(o.tls_cert_file, "--tls-cert", "CERTIFICATE")});
  if (!o.tls_client_ca_file.empty()) {
    ssl.pem_root_certs = ReadPem(o.tls_client_ca_file, "--tls-client-ca", "CERTIFICATE");
    ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(ssl);
}

}  // namespace

std::string ReadTokenFile(const std::string& file, const char* flag) {
  // A regular file of bounded size (issue 43, finding 9): a FIFO would block start-up
  // forever and /dev/zero read until memory ran out. Opened without blocking, then
  // checked on the descriptor, so that the file checked is the file read.
  constexpr off_t kMaxTokenFile = 64 * 1024;
  const int fd = ::open(file.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  Require(fd >= 0, "{} {}: cannot read: {}", flag, file, std::strerror(errno));
  struct stat st {};
  const bool stated = ::fstat(fd, &st) == 0;
  if (!stated || !S_ISREG(st.st_mode) || st.st_size > kMaxTokenFile) {
    ::close(fd);
    Require(stated, "{} {}: cannot stat: {}", flag, file, std::strerror(errno));
    Require(S_ISREG(st.st_mode), "{} {}: not a regular file; need a file holding the token", flag, file);
    Fail("{} {}: {} bytes; need a file of at most {} bytes holding the token", flag, file, st.st_size, kMaxTokenFile);
  }
  std::string text(static_cast<std::size_t>(st.st_size), '\0');
  std::size_t got = 0;
  while (got < text.size()) {
    const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    got += static_cast<std::size_t>(n);
  }
  ::close(fd);
  text.resize(got);
  std::string token = text.substr(0, text.find('\n'));
  const auto b = token.find_first_not_of(" \t\r"), e = token.find_last_not_of(" \t\r");
  token = b == std::string::npos ? std::string() : token.substr(b, e - b + 1);
  Require(token.size() >= 16 && token.size() <= 4096, "{} {}: a token of {} characters; need 16..4096", flag, file,
          token.size());
  return token;
}

bool IsLocalAddress(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0) return true;
  const auto colon = listen.rfind(':');
  const std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  return host == "localhost" || host == "[::1]" || host.rfind("127.", 0) == 0;
}

struct RunningServer::Impl {
  Impl(MapRegistry& registry, const ServeOptions& options) : service(registry, options) {}
  Service service;
  std::unique_ptr<grpc::Server> server;
};

RunningServer::RunningServer(MapRegistry& registry, const ServeOptions& options)
    : impl_(std::make_unique<Impl>(registry, options)) {
  Require(options.max_threads >= 4 && options.max_threads <= 100000, "--max-threads = {}; need 4..100000", options.max_threads);
  CheckListenAddress(options.listen);
  const auto credentials = Credentials(options);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  // gRPC sets SO_REUSEPORT by default, so a second server on a port in use would start and
  // share it; without it the bind fails and so does this constructor.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // Requests carry no repeated fields and are well under 1 KB: a larger one is refused
  // (RESOURCE_EXHAUSTED) as it arrives instead of being buffered whole.
  builder.SetMaxReceiveMessageSize(kMaxRequestBytes);
  // Bounded threads (issue 22 item 18: 4,000 idle streams took 4,014 threads): a call
  // that finds none free is refused with RESOURCE_EXHAUSTED.
  grpc::ResourceQuota quota("graspmap-serve");
  quota.SetMaxThreads(options.max_threads);
  builder.SetResourceQuota(quota);
  if (!options.token.empty()) {
    std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
    interceptors.push_back(std::make_unique<TokenInterceptorFactory>(options.token));
    builder.experimental().SetInterceptorCreators(std::move(interceptors));
  }
  builder.AddListeningPort(options.listen, credentials, &port_);
  builder.RegisterService(&impl_->service);
  impl_->server = builder.BuildAndStart();
  const bool unix_socket = options.listen.rfind("unix:", 0) == 0;
  if (impl_->server == nullptr || (!unix_socket && port_ == 0)) {
    // With TLS, the address or the key pair: bind the address alone to tell which.
    bool address_ok = false;
    if (!options.tls_cert_file.empty() && !unix_socket) {
      grpc::ServerBuilder probe;
      probe.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
      int probe_port = 0;
      probe.AddListeningPort(options.listen, grpc::InsecureServerCredentials(), &probe_port);
      auto bound = probe.BuildAndStart();
      address_ok = bound != nullptr && probe_port > 0;
      if (bound) bound->Shutdown();
    }
    Require(!address_ok, "cannot listen on {} with TLS: --tls-key {} does not match --tls-cert {}, or one of them cannot be used",
            options.listen, options.tls_key_file, options.tls_cert_file);
    Fail("cannot listen on {} (address in use or invalid?)", options.listen);
  }
  const auto colon = options.listen.rfind(':');
  address_ = unix_socket ? options.listen : fmt::format("{}:{}", options.listen.substr(0, colon), port_);
  impl_->server->GetHealthCheckService()->SetServingStatus(true);
}

RunningServer::~RunningServer() {
  if (impl_->server) Shutdown(0.0);
}

void RunningServer::Shutdown(double grace_seconds) {
  if (!impl_->server) return;
  impl_->server->GetHealthCheckService()->SetServingStatus(false);
  impl_->server->Shutdown(std::chrono::system_clock::now() +
                          std::chrono::microseconds(static_cast<std::int64_t>(grace_seconds * 1e6)));
  impl_->server->Wait();
  impl_->server.reset();
}

void RunningServer::Wait() {
  if (impl_->server) impl_->server->Wait();
}

}  // namespace graspmap::server
