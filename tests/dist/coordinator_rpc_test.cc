// The coordinator over gRPC, in-process: a role token on every RPC (UNAUTHENTICATED
// without it, PERMISSION_DENIED with the other role's, and no token ever echoed),
// INVALID_ARGUMENT naming the field, stale rounds refused over the wire, and TLS.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "core/util/files.h"
#include "noctua/v1/jobs.grpc.pb.h"
#include "noctua/v1/workers.grpc.pb.h"
#include "server/coordinator/coordinator.h"
#include "rpc/tls.h"
#include "rpc/token.h"

namespace noctua {
namespace {

constexpr const char* kToken = "0123456789abcdef-the-shared-token";

class CoordinatorRpcTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = ::testing::TempDir() + "/noctua_rpc_" + std::to_string(::getpid()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    ASSERT_TRUE(MakeDirectories(dir_).ok());
  }
  void Start(std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials()) {
    CoordinatorOptions o;
    o.store.state_dir = dir_ + "/state";
    o.token = kToken;
    o.worker_token = worker_token_;
    auto c = Coordinator::Create(o);
    ASSERT_TRUE(c.ok()) << c.status();
    coordinator_ = std::move(*c);
    coordinator_->Start();
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", creds, &port_);
    for (grpc::Service* s : coordinator_->services()) b.RegisterService(s);
    server_ = b.BuildAndStart();
    ASSERT_TRUE(server_ && port_ > 0);
  }
  void TearDown() override {
    if (coordinator_) coordinator_->Stop();
    if (server_) server_->Shutdown(std::chrono::system_clock::now());
  }
  std::string Address() const { return "127.0.0.1:" + std::to_string(port_); }
  v1::JobSpec GoodSpec() const {
    v1::JobSpec s;
    s.set_model("toy-regression");
    s.set_num_samples(64);
    s.set_config_json(R"({"train": {"epochs": 1, "batch_size": 8}})");
    s.set_min_workers(1);
    s.set_checkpoint_dir(dir_ + "/ck");
    return s;
  }
  static void Context(grpc::ClientContext* ctx, const std::string& token) {
    AddToken(ctx, token);
    ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  }

  std::string dir_;
  std::string worker_token_;  // empty: kToken opens both services
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
};

// Each of the coordinator's 19 RPCs, called with `token` and an empty request; its status.
std::vector<std::pair<std::string, grpc::Status>> CallEveryRpc(const std::string& address,
                                                               const std::string& token) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  auto jobs = v1::Jobs::NewStub(channel);
  auto workers = v1::Workers::NewStub(channel);
  std::vector<std::pair<std::string, grpc::Status>> out;
  auto call = [&](const std::string& name, auto&& rpc) {
    grpc::ClientContext ctx;
    AddToken(&ctx, token);
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    out.emplace_back(name, rpc(&ctx));
  };
  // Unary calls: the stub's method, a default request and a response.
#define NOCTUA_UNARY(stub, Rpc, Req, Resp)                    \
  call(#Rpc, [&](grpc::ClientContext* ctx) {                  \
    v1::Resp resp;                                            \
    return stub->Rpc(ctx, v1::Req(), &resp);                  \
  })
  NOCTUA_UNARY(jobs, SubmitJob, SubmitJobRequest, SubmitJobResponse);
  NOCTUA_UNARY(jobs, GetJob, GetJobRequest, JobStatus);
  NOCTUA_UNARY(jobs, ListJobs, ListJobsRequest, ListJobsResponse);
  NOCTUA_UNARY(jobs, CancelJob, CancelJobRequest, JobStatus);
  call("WatchJob", [&](grpc::ClientContext* ctx) {
    auto reader = jobs->WatchJob(ctx, v1::WatchJobRequest());
    v1::JobEvent e;
    while (reader->Read(&e)) {
    }
    return reader->Finish();
  });
  NOCTUA_UNARY(workers, Join, JoinRequest, JoinResponse);
  NOCTUA_UNARY(workers, Heartbeat, HeartbeatRequest, HeartbeatResponse);
  NOCTUA_UNARY(workers, GetAssignment, GetAssignmentRequest, Assignment);
  NOCTUA_UNARY(workers, ReportProgress, ProgressReport, ProgressAck);
  NOCTUA_UNARY(workers, CommitCheckpoint, CommitCheckpointRequest, CommitCheckpointResponse);
  NOCTUA_UNARY(workers, Leave, LeaveRequest, LeaveResponse);
  NOCTUA_UNARY(workers, StoreSet, StoreSetRequest, StoreSetResponse);
  NOCTUA_UNARY(workers, StoreGet, StoreGetRequest, StoreGetResponse);
  NOCTUA_UNARY(workers, StoreAdd, StoreAddRequest, StoreAddResponse);
  NOCTUA_UNARY(workers, StoreCompareSet, StoreCompareSetRequest, StoreCompareSetResponse);
  NOCTUA_UNARY(workers, StoreWait, StoreWaitRequest, StoreWaitResponse);
  NOCTUA_UNARY(workers, StoreCheck, StoreCheckRequest, StoreCheckResponse);
  NOCTUA_UNARY(workers, StoreDelete, StoreDeleteRequest, StoreDeleteResponse);
  NOCTUA_UNARY(workers, StoreNumKeys, StoreNumKeysRequest, StoreNumKeysResponse);
#undef NOCTUA_UNARY
  return out;
}

TEST_F(CoordinatorRpcTest, EveryRpcNeedsTheToken) {
  Start();
  for (const std::string& token : {std::string(), std::string("wrong-token-value")}) {
    SCOPED_TRACE(token.empty() ? "no token" : "wrong token");
    for (const auto& [name, s] : CallEveryRpc(Address(), token)) {
      EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << name << ": "
                                                                    << s.error_message();
      EXPECT_EQ(s.error_message().find(kToken), std::string::npos) << name;
      EXPECT_EQ(s.error_message().find("wrong-token-value"), std::string::npos) << name;
    }
  }
  EXPECT_TRUE(coordinator_->store()->List(true).empty());  // nothing got through
  auto jobs = v1::Jobs::NewStub(grpc::CreateChannel(Address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  Context(&ctx, kToken);
  v1::ListJobsResponse resp;
  EXPECT_TRUE(jobs->ListJobs(&ctx, v1::ListJobsRequest(), &resp).ok());
}

bool IsJobsRpc(const std::string& name) {
  return name == "SubmitJob" || name == "GetJob" || name == "ListJobs" || name == "CancelJob" ||
         name == "WatchJob";
}

bool IsAuthError(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
         s.error_code() == grpc::StatusCode::PERMISSION_DENIED;
}

// The roles of rpc/token.h: the jobs token opens noctua.v1.Jobs only, the worker token
// noctua.v1.Workers only; the other role's token is PERMISSION_DENIED, no token or a wrong one
// UNAUTHENTICATED, on every one of the 19 RPCs, and no message echoes a token.
TEST_F(CoordinatorRpcTest, EachRoleTokenOpensOnlyItsOwnService) {
  worker_token_ = "fedcba9876543210-the-worker-token";
  Start();
  const std::string unknown = "not-a-token-of-this-coordinator";
  for (const std::string& token : {std::string(kToken), worker_token_, unknown, std::string()}) {
    SCOPED_TRACE(token.empty() ? "no token" : token);
    const auto results = CallEveryRpc(Address(), token);
    ASSERT_EQ(results.size(), 19u);
    for (const auto& [name, status] : results) {
      SCOPED_TRACE(name);
      const std::string& own = IsJobsRpc(name) ? std::string(kToken) : worker_token_;
      const std::string& other = IsJobsRpc(name) ? worker_token_ : std::string(kToken);
      for (const std::string& t : {std::string(kToken), worker_token_, unknown}) {
        EXPECT_EQ(status.error_message().find(t), std::string::npos) << status.error_message();
      }
      if (token == own) {
        EXPECT_FALSE(IsAuthError(status)) << status.error_message();
      } else if (token == other) {
        EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED)
            << status.error_message();
        EXPECT_NE(status.error_message().find(IsJobsRpc(name) ? "worker role" : "jobs role"),
                  std::string::npos)
            << status.error_message();
      } else {
        EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED)
            << status.error_message();
      }
    }
  }
}

// Without a worker token of its own, the jobs token opens both services (one shared secret).
TEST_F(CoordinatorRpcTest, OneSharedTokenOpensBothServicesWhenNoWorkerTokenIsSet) {
  Start();
  for (const auto& [name, status] : CallEveryRpc(Address(), kToken)) {
    EXPECT_FALSE(IsAuthError(status)) << name << ": " << status.error_message();
  }
}

TEST_F(CoordinatorRpcTest, MalformedJobsAreInvalidArgumentNamingTheField) {
  Start();
  auto jobs = v1::Jobs::NewStub(grpc::CreateChannel(Address(), grpc::InsecureChannelCredentials()));
  const std::vector<std::pair<std::string, std::function<void(v1::JobSpec*)>>> cases = {
      {"spec.config_json: train.epochs", [](v1::JobSpec* s) { s->set_config_json(R"({"train": {"epochs": -3}})"); }},
      {"spec.config_json: train.learning_rate",
       [](v1::JobSpec* s) { s->set_config_json(R"({"train": {"learning_rate": "fast"}})"); }},
      {"spec.min_workers", [](v1::JobSpec* s) { s->set_min_workers(0); }},
      {"spec.num_samples", [](v1::JobSpec* s) { s->set_num_samples(-1); }},
  };
  for (const auto& [field, mutate] : cases) {
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    v1::SubmitJobRequest req;
    *req.mutable_spec() = GoodSpec();
    mutate(req.mutable_spec());
    v1::SubmitJobResponse resp;
    const grpc::Status s = jobs->SubmitJob(&ctx, req, &resp);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
    EXPECT_NE(s.error_message().find(field), std::string::npos) << s.error_message();
  }
}

TEST_F(CoordinatorRpcTest, StaleRoundIsRefusedOverTheWire) {
  Start();
  auto channel = grpc::CreateChannel(Address(), grpc::InsecureChannelCredentials());
  auto jobs = v1::Jobs::NewStub(channel);
  auto workers = v1::Workers::NewStub(channel);
  v1::SubmitJobResponse submitted;
  {
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    v1::SubmitJobRequest req;
    *req.mutable_spec() = GoodSpec();
    ASSERT_TRUE(jobs->SubmitJob(&ctx, req, &submitted).ok());
  }
  std::string key;  // w1's member key, from its first Join
  auto join = [&](const std::string& id, int64_t failed_round) {
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    v1::JoinRequest req;
    req.set_worker_id(id);
    req.set_member_key(key);
    req.set_job_id(submitted.job_id());
    req.set_failed_round(failed_round);
    req.set_wait_ms(3000);
    v1::JoinResponse resp;
    EXPECT_TRUE(workers->Join(&ctx, req, &resp).ok());
    key = resp.member_key();
    return resp;
  };
  auto assignment = [&](int64_t round) {
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    v1::GetAssignmentRequest req;
    req.mutable_scope()->set_job_id(submitted.job_id());
    req.mutable_scope()->set_worker_id("w1");
    req.mutable_scope()->set_member_key(key);
    req.mutable_scope()->set_round(round);
    v1::Assignment resp;
    return workers->GetAssignment(&ctx, req, &resp);
  };
  v1::JoinResponse first = join("w1", 0);
  ASSERT_EQ(first.outcome(), v1::JoinResponse::ASSIGNED);
  EXPECT_TRUE(assignment(first.round()).ok());
  v1::JoinResponse second = join("w1", first.round());  // abandons round 1
  ASSERT_EQ(second.round(), first.round() + 1);
  const grpc::Status stale = assignment(first.round());
  EXPECT_EQ(stale.error_code(), grpc::StatusCode::ABORTED);
  EXPECT_NE(stale.error_message().find("stale round"), std::string::npos) << stale.error_message();
  EXPECT_TRUE(assignment(second.round()).ok());
  grpc::ClientContext ctx;
  Context(&ctx, kToken);
  v1::StoreSetRequest set;
  set.mutable_scope()->set_job_id(submitted.job_id());
  set.mutable_scope()->set_worker_id("w1");
  set.mutable_scope()->set_member_key(key);
  set.mutable_scope()->set_round(first.round());
  set.set_key("rank_0");
  v1::StoreSetResponse set_resp;
  EXPECT_EQ(workers->StoreSet(&ctx, set, &set_resp).error_code(), grpc::StatusCode::ABORTED);
}

TEST_F(CoordinatorRpcTest, TlsWithTheTokenWorksAndPlaintextIsRejected) {
  const std::string key = dir_ + "/key.pem", cert = dir_ + "/cert.pem";
  const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -keyout " + key + " -out " +
                          cert + " -days 1 -subj /CN=localhost -addext "
                          "subjectAltName=DNS:localhost,IP:127.0.0.1 >/dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "openssl (tools/install-deps.sh installs it)";
  TlsFlags server_tls;
  server_tls.cert = cert;
  server_tls.key = key;
  auto creds = MakeServerCredentials(server_tls);
  ASSERT_TRUE(creds.ok()) << creds.status();
  Start(*creds);
  TlsFlags client_tls;
  client_tls.ca = cert;
  client_tls.server_name = "localhost";
  auto channel = MakeChannel(Address(), client_tls);
  ASSERT_TRUE(channel.ok());
  auto jobs = v1::Jobs::NewStub(*channel);
  {
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    v1::ListJobsResponse resp;
    const grpc::Status s = jobs->ListJobs(&ctx, v1::ListJobsRequest(), &resp);
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  {
    grpc::ClientContext ctx;  // TLS but no token
    Context(&ctx, "");
    v1::ListJobsResponse resp;
    EXPECT_EQ(jobs->ListJobs(&ctx, v1::ListJobsRequest(), &resp).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  auto plain = v1::Jobs::NewStub(grpc::CreateChannel(Address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  Context(&ctx, kToken);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
  v1::ListJobsResponse resp;
  EXPECT_FALSE(plain->ListJobs(&ctx, v1::ListJobsRequest(), &resp).ok());
  TlsFlags no_key;
  no_key.cert = cert;
  EXPECT_FALSE(MakeServerCredentials(no_key).ok());  // key missing
}

// Mutual TLS: with --tls-client-ca the coordinator serves only callers presenting a
// certificate that CA signed; the token is still needed on top.
TEST_F(CoordinatorRpcTest, MutualTlsServesOnlyClientsWithACertificateOfItsCa) {
  auto self_signed = [&](const std::string& name, const std::string& san) {
    const std::string cmd = "openssl req -x509 -newkey rsa:2048 -nodes -keyout " + dir_ + "/" +
                            name + ".key -out " + dir_ + "/" + name + ".pem -days 1 -subj /CN=" +
                            name + (san.empty() ? "" : " -addext subjectAltName=" + san) +
                            " >/dev/null 2>&1";
    return std::system(cmd.c_str()) == 0;
  };
  ASSERT_TRUE(self_signed("localhost", "DNS:localhost,IP:127.0.0.1")) << "openssl";
  ASSERT_TRUE(self_signed("robot", ""));     // the client CA: a self-signed cert is its own root
  ASSERT_TRUE(self_signed("stranger", ""));  // a certificate the coordinator does not trust
  TlsFlags server_tls;
  server_tls.cert = dir_ + "/localhost.pem";
  server_tls.key = dir_ + "/localhost.key";
  server_tls.client_ca = dir_ + "/robot.pem";
  auto creds = MakeServerCredentials(server_tls);
  ASSERT_TRUE(creds.ok()) << creds.status();
  Start(*creds);
  auto list = [&](const std::string& client) {
    TlsFlags tls;
    tls.ca = dir_ + "/localhost.pem";
    tls.server_name = "localhost";
    if (!client.empty()) {
      tls.client_cert = dir_ + "/" + client + ".pem";
      tls.client_key = dir_ + "/" + client + ".key";
    }
    auto channel = MakeChannel(Address(), tls);
    EXPECT_TRUE(channel.ok()) << channel.status();
    if (!channel.ok()) return grpc::Status(grpc::StatusCode::INTERNAL, "no channel");
    grpc::ClientContext ctx;
    Context(&ctx, kToken);
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ListJobsResponse resp;
    return v1::Jobs::NewStub(*channel)->ListJobs(&ctx, v1::ListJobsRequest(), &resp);
  };
  const grpc::Status trusted = list("robot");
  EXPECT_TRUE(trusted.ok()) << trusted.error_message();
  EXPECT_FALSE(list("stranger").ok());  // the handshake fails: UNAVAILABLE
  EXPECT_FALSE(list("").ok());          // no client certificate
  // Misconfigurations name the flag.
  TlsFlags no_server_cert;
  no_server_cert.client_ca = dir_ + "/robot.pem";
  const auto bad = MakeServerCredentials(no_server_cert);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("--tls-client-ca"), std::string::npos) << bad.status();
  TlsFlags half;
  half.ca = dir_ + "/localhost.pem";
  half.client_cert = dir_ + "/robot.pem";
  const auto half_client = LoadClientTls(half);
  ASSERT_FALSE(half_client.ok());
  EXPECT_NE(half_client.status().message().find("--tls-client-key"), std::string::npos)
      << half_client.status();
  TlsFlags plain_with_cert;
  plain_with_cert.client_cert = dir_ + "/robot.pem";
  plain_with_cert.client_key = dir_ + "/robot.key";
  EXPECT_FALSE(LoadClientTls(plain_with_cert).ok());  // a certificate but no TLS
}

TEST(RpcSecurityTest, TokenFilesAreCreatedPrivateAndReadBack) {
  const std::string path = ::testing::TempDir() + "/noctua_token_" + std::to_string(::getpid());
  std::filesystem::remove(path);
  auto created = LoadOrCreateTokenFile(path);
  ASSERT_TRUE(created.ok());
  EXPECT_EQ(created->size(), 64u);
  EXPECT_EQ(std::filesystem::status(path).permissions() & std::filesystem::perms::group_read,
            std::filesystem::perms::none);
  auto again = LoadOrCreateTokenFile(path);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(*again, *created);
  EXPECT_NE(*GenerateToken(), *created);
  ASSERT_TRUE(WriteFileAtomic(path, "  \n").ok());
  EXPECT_EQ(LoadToken(path).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace noctua

namespace noctua {
namespace {

// A client channel (MakeChannel) reaches a coordinator that restarted on the same port
// quickly, even after failing calls while it was down.
TEST(RpcSecurityTest, ChannelReconnectsToARestartedServerPromptly) {
  const std::string dir = ::testing::TempDir() + "/noctua_reconnect_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  auto serve = [&](int* port) {
    CoordinatorOptions o;
    o.store.state_dir = dir;
    auto c = Coordinator::Create(o);
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:" + std::to_string(*port), grpc::InsecureServerCredentials(), port);
    for (grpc::Service* s : (*c)->services()) b.RegisterService(s);
    auto server = b.BuildAndStart();
    return std::make_pair(std::move(*c), std::move(server));
  };
  int port = 0;
  auto first = serve(&port);
  auto channel = *MakeChannel("127.0.0.1:" + std::to_string(port), TlsFlags());
  auto stub = v1::Jobs::NewStub(channel);
  auto call = [&] {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    v1::ListJobsResponse resp;
    return stub->ListJobs(&ctx, v1::ListJobsRequest(), &resp).ok();
  };
  ASSERT_TRUE(call());
  first.second->Shutdown(std::chrono::system_clock::now());
  first.first->Stop();
  first = {};
  const auto down = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - down < std::chrono::seconds(3)) {
    EXPECT_FALSE(call());
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  auto second = serve(&port);
  const auto up = std::chrono::steady_clock::now();
  while (!call()) {
    ASSERT_LT(std::chrono::steady_clock::now() - up, std::chrono::seconds(10)) << "never reconnected";
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - up).count();
  std::printf("reconnected %.2f s after the restart\n", s);
  EXPECT_LT(s, 2.5);
  second.second->Shutdown(std::chrono::system_clock::now());
  second.first->Stop();
}

}  // namespace
}  // namespace noctua
