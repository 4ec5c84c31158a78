// The gRPC service in process (issue 7): the adapter returns what the engine computes,
// statuses are mapped (INVALID_ARGUMENT naming the field, NOT_FOUND), and 100,000 random
// or hostile requests leave the server up, answering, and without growing memory.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>

#include <cstring>

#include <fstream>
#include <numbers>
#include <random>
#include <thread>

#include "graspmap/core/process.h"
#include "graspmap/store/map_file.h"

#include "graspmap/server/engine.h"
#include "graspmap/server/service.h"
#include "graspmap/v1/graspmap.grpc.pb.h"
#include "synthetic_map.h"
#include "test_support.h"

namespace graspmap::server {
namespace {

constexpr double kVoxelCentre = 1e-12;  // m: a voxel centre computed from the grid, exact up to rounding

namespace pb = graspmap::v1;

struct LiveServer {
  explicit LiveServer(const std::filesystem::path& dir) {
    store::WriteMap(SyntheticMap(), dir / "synthetic.h5");
    registry = std::make_unique<MapRegistry>(std::vector<MapRegistry::Entry>{{"test", dir / "synthetic.h5"}});
    ServeOptions o;
    o.listen = "127.0.0.1:0";
    server = std::make_unique<RunningServer>(*registry, o);
    stub = pb::GraspMap::NewStub(grpc::CreateChannel(server->address(), grpc::InsecureChannelCredentials()));
  }
  std::unique_ptr<MapRegistry> registry;
  std::unique_ptr<RunningServer> server;
  std::unique_ptr<pb::GraspMap::Stub> stub;
};

pb::RateTargetPoseRequest Approach() {
  pb::RateTargetPoseRequest r;
  r.set_map_id("test");
  r.mutable_x_wo()->mutable_q()->set_w(1.0);
  r.mutable_gravity_w()->set_z(-1.0);
  r.mutable_x_we()->mutable_p()->set_y(0.5);
  r.mutable_x_we()->mutable_q()->set_w(1.0);
  r.mutable_v_user_w()->set_y(-0.1);
  const Eigen::Quaterniond q = Rx(std::numbers::pi / 2);
  r.mutable_r_init_w()->set_w(q.w());
  r.mutable_r_init_w()->set_x(q.x());
  r.set_max_candidates(5);
  return r;
}

bool Utf8(const std::string& s) {
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    const std::size_t n = c < 0x80 ? 1 : (c >> 5) == 6 ? 2 : (c >> 4) == 14 ? 3 : (c >> 3) == 30 ? 4 : 0;
    if (n == 0 || i + n > s.size() || (n == 2 && c < 0xC2) || c > 0xF4) return false;
    const auto c1 = i + 1 < s.size() ? static_cast<unsigned char>(s[i + 1]) : 0;
    if ((c == 0xE0 && c1 < 0xA0) || (c == 0xED && c1 >= 0xA0) || (c == 0xF0 && c1 < 0x90) || (c == 0xF4 && c1 >= 0x90)) return false;
    for (std::size_t k = 1; k < n; ++k)
      if ((static_cast<unsigned char>(s[i + k]) >> 6) != 2) return false;
    i += n;
  }
  return true;
}

grpc::Status Call(LiveServer& s, const pb::RateTargetPoseRequest& r, pb::RateTargetPoseResponse* out) {
  grpc::ClientContext c;
  c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  return s.stub->RateTargetPose(&c, r, out);
}

// Issue 22, items 16 and 18: a second server on a port in use fails instead of sharing
// it, and a request over kMaxRequestBytes is refused whole.
TEST(Service, PortInUseFailsAndOversizedRequestsAreRefused) {
  const auto dir = test::FreshDir("service_port_in_use");
  LiveServer s(dir);
  ServeOptions o;
  o.listen = s.server->address();
  EXPECT_THAT(test::ErrorOf([&] { RunningServer second(*s.registry, o); }),
              testing::HasSubstr("cannot listen on " + s.server->address()));
  pb::RateTargetPoseRequest big = Approach();
  big.set_map_id(std::string(kMaxRequestBytes + 1, 'x'));
  pb::RateTargetPoseResponse res;
  EXPECT_EQ(Call(s, big, &res).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  ASSERT_TRUE(Call(s, Approach(), &res).ok());  // and the server still answers
}

TEST(Service, AnswersWhatTheEngineComputes) {
  const auto dir = test::FreshDir("service_answers");
  LiveServer s(dir);
  pb::RateTargetPoseResponse res;
  ASSERT_TRUE(Call(s, Approach(), &res).ok());
  const ServedMap map("test", dir / "synthetic.h5", SyntheticMap());
  RateRequest q;
  q.X_WE.translation() = Eigen::Vector3d(0.0, 0.5, 0.0);
  q.v_user_W = Eigen::Vector3d(0.0, -0.1, 0.0);
  q.R_init_W = Rx(std::numbers::pi / 2);
  q.max_candidates = 5;
  RateScratch scratch;
  const RateResult e = RateTargetPose(map, q, scratch);
  EXPECT_EQ(res.reason(), pb::TARGET_FOUND);
  EXPECT_EQ(res.grasp().voxel(), 16u);
  EXPECT_EQ(res.grasp().orientation(), 0u);
  EXPECT_DOUBLE_EQ(res.lambda(), e.target.lambda);
  EXPECT_EQ(res.candidate_count(), e.candidate_count);
  ASSERT_EQ(res.candidates_size(), 3);
  for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(res.candidates(i).lambda(), e.ranked[static_cast<std::size_t>(i)].lambda);
  EXPECT_NEAR(res.x_wt().p().y(), 0.1, kVoxelCentre);
}

TEST(Service, StatusesNameTheField) {
  LiveServer s(test::FreshDir("service_status"));
  pb::RateTargetPoseResponse res;
  auto r = Approach();
  r.mutable_gravity_w()->Clear();
  grpc::Status st = Call(s, r, &res);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(), "gravity_W = (0, 0, 0); need a non-zero vector");
  r = Approach();
  r.mutable_x_wo()->mutable_q()->set_w(0.99);
  st = Call(s, r, &res);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(st.error_message(), "X_WO.q has norm 0.99; need a unit quaternion (within 0.001)");
  r = Approach();
  r.set_map_id("other");
  st = Call(s, r, &res);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::NOT_FOUND);
  r = Approach();
  r.set_current_voxel(3);
  st = Call(s, r, &res);
  EXPECT_EQ(st.error_message(), "current_voxel and current_orientation must be given together");
}

// 100,000 requests: random values (NaN, Inf, huge, zero, random quaternions and ids) and
// random bytes parsed as requests. Every call gets an answer or a clean status; the
// server answers Ping afterwards, and its memory does not grow past the warm-up.
TEST(Service, SurvivesRandomAndHostileRequests) {
  LiveServer s(test::FreshDir("service_fuzz"));
  std::mt19937_64 rng(20261213);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double specials[] = {0.0, -0.0, 1e308, -1e308, 1e-308, std::nan(""), INFINITY, -INFINITY, 1.0, 0.5};
  auto value = [&]() { return rng() % 4 == 0 ? specials[rng() % 10] : u(rng) * std::pow(10.0, static_cast<double>(rng() % 7) - 3); };
  auto rss_kb = [] {
    std::ifstream f("/proc/self/status");
    std::string line;
    while (std::getline(f, line))
      if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
    return 0L;
  };
  constexpr int kRequests = 100000, kWarmup = 20000;
  long rss_warm = 0;
  int ok = 0, invalid = 0, not_found = 0, undecodable = 0, other = 0;
  const std::string valid_bytes = Approach().SerializeAsString();
  for (int i = 0; i < kRequests; ++i) {
    pb::RateTargetPoseRequest r = Approach();
    switch (i % 4) {
      case 0: {  // random values in random fields
        r.mutable_x_we()->mutable_p()->set_x(value());
        r.mutable_x_we()->mutable_p()->set_y(value());
        r.mutable_v_user_w()->set_x(value());
        r.mutable_v_user_w()->set_y(value());
        r.mutable_gravity_w()->set_z(value());
        r.mutable_r_init_w()->set_w(value());
        r.mutable_x_wo()->mutable_p()->set_z(value());
        if (rng() % 2) r.set_w4(value());
        break;
      }
      case 1: {  // a valid request with random unit quaternions and a random candidate limit
        Eigen::Quaterniond q(u(rng), u(rng), u(rng), u(rng));
        q.normalize();
        r.mutable_r_init_w()->set_w(q.w());
        r.mutable_r_init_w()->set_x(q.x());
        r.mutable_r_init_w()->set_y(q.y());
        r.mutable_r_init_w()->set_z(q.z());
        r.mutable_x_we()->mutable_p()->set_x(0.3 * u(rng));
        r.mutable_x_we()->mutable_p()->set_z(0.3 * u(rng));
        r.set_max_candidates(static_cast<std::uint32_t>(rng() % 8 == 0 ? rng() : rng() % 1000));
        if (rng() % 2) {
          r.set_current_voxel(static_cast<std::uint32_t>(rng()));
          r.set_current_orientation(static_cast<std::uint32_t>(rng() % 20));
        }
        break;
      }
      case 2: {  // random bytes over a valid request
        std::string bytes = valid_bytes;
        for (int k = 0; k < 8; ++k) bytes[rng() % bytes.size()] = static_cast<char>(rng());
        r.Clear();
        (void)r.ParsePartialFromString(bytes);
        break;
      }
      default: {  // hostile ids and empty messages
        const std::string ids[] = {"", "test", std::string(1000, 'x'), std::string("\0te\xffst", 6), "../../etc/passwd"};
        r.set_map_id(ids[rng() % 5]);
        if (rng() % 3 == 0) r.clear_x_wo();
        break;
      }
    }
    pb::RateTargetPoseResponse res;
    const grpc::Status st = Call(s, r, &res);
    if (st.ok()) {
      ++ok;
      if (res.reason() == pb::TARGET_FOUND) {
        ASSERT_TRUE(std::isfinite(res.lambda()) && res.lambda() > 0.0) << r.DebugString();
      }
    } else if (st.error_code() == grpc::StatusCode::INVALID_ARGUMENT) {
      ++invalid;
      ASSERT_FALSE(st.error_message().empty());
    } else if (st.error_code() == grpc::StatusCode::NOT_FOUND) {
      ++not_found;
    } else if (st.error_code() == grpc::StatusCode::INTERNAL && !Utf8(r.map_id())) {
      ++undecodable;  // protobuf refuses a string field that is not UTF-8 before any handler runs
    } else {
      ++other;
      ADD_FAILURE() << "status " << st.error_code() << ": " << st.error_message() << " for " << r.DebugString();
    }
    if (i == kWarmup) rss_warm = rss_kb();
  }
  grpc::ClientContext c;
  pb::PingResponse pong;
  EXPECT_TRUE(s.stub->Ping(&c, pb::PingRequest(), &pong).ok());
  const long rss_end = rss_kb();
  RecordProperty("ok", ok);
  RecordProperty("invalid", invalid);
  std::printf("fuzz: %d ok, %d INVALID_ARGUMENT, %d NOT_FOUND, %d not UTF-8, %d other; RSS %ld kB after warm-up, %ld kB "
              "at the end\n", ok, invalid, not_found, undecodable, other, rss_warm, rss_end);
  EXPECT_GT(ok, kRequests / 4);
  EXPECT_GT(invalid, kRequests / 10);
  EXPECT_EQ(other, 0);
  EXPECT_LT(rss_end - rss_warm, 20 * 1024) << "memory grew by " << rss_end - rss_warm << " kB";
}


// Issue 22 item 19: a token on every call, ReloadMaps off unless allowed, TLS and mutual
// TLS with certificates made here by openssl, and a unix socket.
TEST(Service, TokenTlsReloadAndUnixSockets) {
  const auto dir = test::FreshDir("service_access");
  store::WriteMap(SyntheticMap(), dir / "synthetic.h5");
  MapRegistry registry({{"test", dir / "synthetic.h5"}});
  auto rate = [&](pb::GraspMap::Stub& stub, const std::string& token) {
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    if (!token.empty()) c.AddMetadata("authorization", "Bearer " + token);
    pb::RateTargetPoseResponse res;
    return stub.RateTargetPose(&c, Approach(), &res);
  };
  {
    ServeOptions o;
    o.listen = "127.0.0.1:0";
    o.token = "0123456789abcdef-secret";
    RunningServer server(registry, o);
    auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
    const grpc::Status none = rate(*stub, ""), wrong = rate(*stub, "0123456789abcdef-secreT");
    EXPECT_EQ(none.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_THAT(none.error_message(), testing::HasSubstr("this server needs a token"));
    EXPECT_EQ(wrong.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_TRUE(rate(*stub, o.token).ok());
    grpc::ClientContext c;
    c.AddMetadata("authorization", "Bearer " + o.token);
    pb::ReloadMapsResponse reloaded;
    const grpc::Status reload = stub->ReloadMaps(&c, pb::ReloadMapsRequest(), &reloaded);
    EXPECT_EQ(reload.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_THAT(reload.error_message(), testing::HasSubstr("start it with --allow-reload"));
  }
  {
    ServeOptions o;
    o.listen = "unix:" + (dir / "graspmap.sock").string();
    RunningServer server(registry, o);
    EXPECT_EQ(server.address(), o.listen);
    auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
    EXPECT_TRUE(rate(*stub, "").ok());
    EXPECT_TRUE(IsLocalAddress(o.listen));
    EXPECT_TRUE(IsLocalAddress("127.0.0.1:50051"));
    EXPECT_FALSE(IsLocalAddress("0.0.0.0:50051"));
    // Issue 43, finding 8: a second server on the path of a live one is refused, and the
    // first keeps its socket.
    EXPECT_EQ(test::ErrorOf([&] { RunningServer second(registry, o); }),
              "--listen " + o.listen + ": a server already answers on this socket; stop it or choose another path");
    EXPECT_TRUE(rate(*stub, "").ok());
  }
  {
    // A stale socket file (bound, then closed: its server gone) is replaced, as after a crash.
    const auto stale = dir / "stale.sock";
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    std::strncpy(address.sun_path, stale.c_str(), sizeof(address.sun_path) - 1);
    ASSERT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)), 0);
    ::close(fd);
    ASSERT_TRUE(std::filesystem::is_socket(stale));
    ServeOptions o;
    o.listen = "unix:" + stale.string();
    RunningServer server(registry, o);
    auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
    EXPECT_TRUE(rate(*stub, "").ok());
  }
  // A CA, and a server and a client certificate it signs (EC keys: quick to make).
  const std::string script =
      "set -e; cd \"$0\"; k='-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes';"
      "openssl req -x509 $k -keyout ca.key -out ca.pem -days 2 -subj /CN=graspmap-test-ca 2>/dev/null;"
      "printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > san.txt;"
      "for n in server client; do openssl req $k -keyout $n.key -out $n.csr -subj /CN=localhost 2>/dev/null;"
      "openssl x509 -req -in $n.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out $n.pem -days 2 -extfile san.txt 2>/dev/null; done";
  const ProcessResult made = RunProcess({"/bin/sh", "-c", script, dir.string()}, 60.0);
  ASSERT_TRUE(made.ok()) << made.output;
  auto pem = [&](const char* name) { return test::ReadFile(dir / name); };
  ServeOptions o;
  o.listen = "127.0.0.1:0";
  o.tls_cert_file = (dir / "server.pem").string();
  o.tls_key_file = (dir / "server.key").string();
  o.tls_client_ca_file = (dir / "ca.pem").string();
  RunningServer server(registry, o);
  grpc::ChannelArguments args;
  args.SetSslTargetNameOverride("localhost");
  grpc::SslCredentialsOptions with_cert;
  with_cert.pem_root_certs = pem("ca.pem");
  with_cert.pem_cert_chain = pem("client.pem");
  with_cert.pem_private_key = pem("client.key");
  auto good = pb::GraspMap::NewStub(grpc::CreateCustomChannel(server.address(), grpc::SslCredentials(with_cert), args));
  EXPECT_TRUE(rate(*good, "").ok());
  grpc::SslCredentialsOptions no_cert;
  no_cert.pem_root_certs = pem("ca.pem");
  auto anonymous = pb::GraspMap::NewStub(grpc::CreateCustomChannel(server.address(), grpc::SslCredentials(no_cert), args));
  EXPECT_EQ(rate(*anonymous, "").error_code(), grpc::StatusCode::UNAVAILABLE);  // the handshake fails
  auto plain = pb::GraspMap::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  EXPECT_EQ(rate(*plain, "").error_code(), grpc::StatusCode::UNAVAILABLE);
  ServeOptions bad = o;
  bad.tls_key_file = (dir / "san.txt").string();
  EXPECT_THAT(test::ErrorOf([&] { RunningServer s(registry, bad); }), testing::HasSubstr("san.txt: not a PEM file"));
  // Issue 43, finding 13: TLS problems are named, not reported as a failed listen.
  ServeOptions swapped = o;
  std::swap(swapped.tls_cert_file, swapped.tls_key_file);
  swapped.listen = "127.0.0.1:0";
  EXPECT_THAT(test::ErrorOf([&] { RunningServer s(registry, swapped); }),
              testing::HasSubstr("server.pem: a PEM file without a PRIVATE KEY block (it holds a certificate: are --tls-cert and "
                                 "--tls-key swapped?)"));
  ServeOptions mismatched = o;
  mismatched.tls_key_file = (dir / "client.key").string();
  mismatched.listen = "127.0.0.1:0";
  EXPECT_THAT(test::ErrorOf([&] { RunningServer s(registry, mismatched); }),
              testing::HasSubstr("with TLS: --tls-key " + mismatched.tls_key_file + " does not match --tls-cert " +
                                 mismatched.tls_cert_file));
  for (const auto& [listen, message] :
       {std::pair<std::string, std::string>{"127.0.0.1", "--listen 127.0.0.1: need HOST:PORT (port 0: any free port) or unix:PATH"},
        {"127.0.0.1:http", "--listen 127.0.0.1:http: port \"http\"; need 0..65535"},
        {"127.0.0.1:70000", "--listen 127.0.0.1:70000: port \"70000\"; need 0..65535"},
        {"[::1]", "--listen [::1]: need HOST:PORT"},
        {"unix-abstract:graspmap", "--listen unix-abstract:graspmap: abstract unix sockets are not supported; use unix:PATH"}}) {
    ServeOptions l;
    l.listen = listen;
    EXPECT_THAT(test::ErrorOf([&] { RunningServer s(registry, l); }), testing::HasSubstr(message)) << listen;
  }
}

// Issue 22 item 18: calls beyond the thread budget are refused with RESOURCE_EXHAUSTED,
// and the server answers again once they close.
// Issue 43, finding 9: the token file must be a regular file of bounded size; a FIFO kept
// start-up waiting forever and /dev/zero read until bad_alloc.
TEST(Service, TokenFilesAreBoundedRegularFiles) {
  const auto dir = test::FreshDir("token_files");
  test::WriteFile(dir / "token", "0123456789abcdef-secret\nignored second line\n");
  EXPECT_EQ(ReadTokenFile((dir / "token").string()), "0123456789abcdef-secret");
  test::WriteFile(dir / "short", "abc\n");
  EXPECT_EQ(test::ErrorOf([&] { ReadTokenFile((dir / "short").string()); }),
            fmt::format("--token-file {}: a token of 3 characters; need 16..4096", (dir / "short").string()));
  const auto fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(test::ErrorOf([&] { ReadTokenFile(fifo.string()); }),
            fmt::format("--token-file {}: not a regular file; need a file holding the token", fifo.string()));
  EXPECT_EQ(test::ErrorOf([&] { ReadTokenFile("/dev/zero"); }),
            "--token-file /dev/zero: not a regular file; need a file holding the token");
  test::WriteFile(dir / "big", std::string(70000, 'x'));
  EXPECT_EQ(test::ErrorOf([&] { ReadTokenFile((dir / "big").string()); }),
            fmt::format("--token-file {}: 70000 bytes; need a file of at most 65536 bytes holding the token", (dir / "big").string()));
  EXPECT_THAT(test::ErrorOf([&] { ReadTokenFile((dir / "missing").string()); }), testing::HasSubstr("cannot read: No such file"));
}

TEST(Service, StreamsBeyondTheThreadBudgetAreRefused) {
  const auto dir = test::FreshDir("service_threads");
  store::WriteMap(SyntheticMap(), dir / "synthetic.h5");
  MapRegistry registry({{"test", dir / "synthetic.h5"}});
  ServeOptions o;
  o.listen = "127.0.0.1:0";
  o.max_threads = 4;
  RunningServer server(registry, o);
  auto stub = pb::GraspMap::NewStub(grpc::CreateChannel(server.address(), grpc::InsecureChannelCredentials()));
  struct Open {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<pb::RateTargetPoseRequest, pb::RateTargetPoseResponse>> stream;
  };
  std::vector<std::unique_ptr<Open>> streams;
  int answered = 0, refused = 0;
  for (int i = 0; i < 16; ++i) {
    auto s = std::make_unique<Open>();
    s->context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    s->stream = stub->StreamRate(&s->context);
    pb::RateTargetPoseResponse res;
    if (s->stream->Write(Approach()) && s->stream->Read(&res)) {
      ++answered;
      streams.push_back(std::move(s));  // held open: it keeps its thread
    } else {
      refused += s->stream->Finish().error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
    }
  }
  EXPECT_GE(answered, 1);
  EXPECT_LE(answered, 4);
  EXPECT_GE(refused, 16 - 4);
  for (auto& s : streams) {
    s->stream->WritesDone();
    EXPECT_TRUE(s->stream->Finish().ok());
  }
  streams.clear();
  pb::RateTargetPoseResponse res;
  grpc::Status again;
  for (int i = 0; i < 50 && !(again = [&] {
         grpc::ClientContext c;
         c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
         return stub->RateTargetPose(&c, Approach(), &res);
       }()).ok();
       ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_TRUE(again.ok()) << again.error_message();
}

}  // namespace
}  // namespace graspmap::server
