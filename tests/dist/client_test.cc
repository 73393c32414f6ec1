// The `noctua job` client against a coordinator process: UNAUTHENTICATED without the token,
// INVALID_ARGUMENT naming the field (from the coordinator, and for a bad config before
// sending), and a small job submitted, watched to completion, listed, shown and cancelled.
#include <gtest/gtest.h>

#include "tests/dist/service_harness.h"

namespace noctua {
namespace {

TEST(ClientTest, JobCommandsTokenAndValidation) {
  Cluster cluster("client");
  cluster.StartCoordinator();
  const std::string conn = "job --coordinator " + cluster.address();
  const std::string auth = " --token-file " + cluster.token_file();
  std::string out;
  // No token: UNAUTHENTICATED.
  EXPECT_EQ(cluster.RunClient(conn + " list", &out), 1) << out;
  EXPECT_NE(out.find("UNAUTHENTICATED"), std::string::npos) << out;
  // A malformed job: INVALID_ARGUMENT naming the field, from the coordinator.
  EXPECT_EQ(cluster.RunClient(conn + auth + " submit --samples 100 --min-workers 0 --checkpoint-dir " +
                                  cluster.dir() + "/ck",
                              &out),
            2)
      << out;
  EXPECT_NE(out.find("INVALID_ARGUMENT: spec.min_workers"), std::string::npos) << out;
  // A malformed config is refused before it is sent, naming the field.
  EXPECT_EQ(cluster.RunClient("--set train.batch_size=0 " + conn + auth + " submit --samples 100",
                              &out),
            2);
  EXPECT_NE(out.find("train.batch_size"), std::string::npos) << out;
  // A small job submitted and watched through the client, one worker.
  EXPECT_EQ(cluster.RunClient("--set train.epochs=1 --set train.batch_size=10 --set train.seed=3 " +
                                  conn + auth + " submit --model toy-regression --samples 200 --checkpoint-dir " +
                                  cluster.dir() + "/ck --name via-cli",
                              &out),
            0)
      << out;
  const std::string id = out.substr(0, out.find('\n'));
  EXPECT_EQ(id.rfind("job-", 0), 0u) << out;
  cluster.StartWorker("w0");
  EXPECT_EQ(cluster.RunClient(conn + auth + " watch " + id, &out), 0) << out;
  EXPECT_NE(out.find("SUCCEEDED"), std::string::npos) << out;
  EXPECT_EQ(cluster.RunClient(conn + auth + " status " + id, &out), 0);
  EXPECT_NE(out.find("SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find("20/20"), std::string::npos) << out;
  EXPECT_EQ(cluster.RunClient(conn + auth + " list --all", &out), 0);
  EXPECT_NE(out.find("via-cli"), std::string::npos) << out;
  EXPECT_EQ(cluster.RunClient(conn + auth + " cancel " + id, &out), 1);  // already finished
  EXPECT_NE(out.find("FAILED_PRECONDITION"), std::string::npos) << out;
  EXPECT_EQ(cluster.worker("w0")->Wait(30), 0);
}

// A two-stage method's job runs both stages unless its options start it at one (issue 18):
// the client sets spec.num_stages from the method, and --stages overrides it.
TEST(ClientTest, SubmitSetsTheMethodsStages) {
  Cluster cluster("client-stages");
  cluster.StartCoordinator();
  const std::string conn = "job --coordinator " + cluster.address() + " --token-file " +
                           cluster.token_file();
  const std::string submit = conn + " submit --model transnet-after-featnet --samples 100 " +
                             "--data /data --checkpoint-dir " + cluster.dir() + "/ck";
  struct Case {
    std::string extra;
    const char* shows;  // in `noctua job status`
  };
  for (const Case& c :
       {Case{"", "stage 1/2"},
        Case{" --model-options '{\"stage\": 1, \"pretrained_featnet\": \"/f.ckpt\"}'", ""},
        Case{" --stages 1", ""}}) {
    SCOPED_TRACE(c.extra);
    std::string out;
    ASSERT_EQ(cluster.RunClient(submit + c.extra, &out), 0) << out;
    const std::string id = out.substr(0, out.find('\n'));
    ASSERT_EQ(cluster.RunClient(conn + " status " + id, &out), 0) << out;
    if (*c.shows != 0) {
      EXPECT_NE(out.find(c.shows), std::string::npos) << out;
    } else {
      EXPECT_EQ(out.find("stage "), std::string::npos) << out;  // one stage: none shown
    }
  }
  std::string out;
  EXPECT_EQ(cluster.RunClient(submit + " --stages 9", &out), 2) << out;
  EXPECT_NE(out.find("spec.num_stages"), std::string::npos) << out;
}

}  // namespace
}  // namespace noctua
