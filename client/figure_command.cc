#include "client/figure_command.h"

#include <memory>
#include <optional>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "core/data/image_codec.h"
#include "core/data/loader.h"
#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/inference/checkpoint.h"
#include "core/inference/model_bundle.h"
#include "core/models/device_name.h"
#include "core/train/figure.h"
#include "core/util/files.h"

namespace noctua {
namespace {

constexpr const char* kCommand = "noctua figure";

struct FigureFlags {
  std::string data, manifest, method = "joint", checkpoint, pretrained_featnet, out;
  std::string split = "test";
  std::string device = "cpu";
  int pairs = 3;
};

int Run(const CommonFlags& common, const FigureFlags& f) {
  StatusOr<NoctuaConfig> config = SetUpProcess(common, "noctua");
  if (!config.ok()) return ReportFatal(kCommand, config.status());
  StatusOr<Method> method = ParseMethod(f.method);
  if (!method.ok()) return ReportFatal(kCommand, method.status().WithContext("--method"));
  if (f.out.empty()) return ReportFatal(kCommand, InvalidArgumentError("--out is required"));
  StatusOr<UtiasDataset> dataset = ReadUtiasDataset(f.data);
  if (!dataset.ok()) return ReportFatal(kCommand, dataset.status());
  StatusOr<Manifest> manifest = ReadManifest(f.manifest);
  if (!manifest.ok()) return ReportFatal(kCommand, manifest.status());
  const std::vector<Sample>& samples = f.split == "train" ? manifest->train : manifest->test;
  if (f.split != "train" && f.split != "test") {
    return ReportFatal(kCommand, InvalidArgumentError("--split: train or test"));
  }
  std::optional<Checkpoint> ck;
  if (!f.checkpoint.empty()) {
    StatusOr<Checkpoint> read = ReadCheckpoint(f.checkpoint);
    if (!read.ok()) return ReportFatal(kCommand, read.status());
    ck = std::move(*read);
    StatusOr<NoctuaConfig> trained = ConfigForCheckpoint(*ck, *config);
    if (!trained.ok()) return ReportFatal(kCommand, trained.status().WithContext(f.checkpoint));
    *config = std::move(*trained);
  }
  StatusOr<at::Device> device = ParseDevice(f.device);
  if (!device.ok()) return ReportFatal(kCommand, device.status());
  StatusOr<ModelBundle> bundle =
      CreateModelBundle(*method, *config, *device, /*for_training=*/false, 0);
  if (!bundle.ok()) return ReportFatal(kCommand, bundle.status());
  if (!f.pretrained_featnet.empty()) {
    if (Status s = LoadPretrainedFeatNet(f.pretrained_featnet, &*bundle); !s.ok()) {
      return ReportFatal(kCommand, s);
    }
  }
  if (ck) {
    if (Status s = LoadBundle(*ck, &*bundle); !s.ok()) {
      return ReportFatal(kCommand, s.WithContext(f.checkpoint));
    }
  } else {
    spdlog::warn("no --checkpoint: drawing the untrained networks of {}", f.method);
  }
  LoaderOptions lo = config->data.loader;
  lo.batch_size = 1;
  lo.shuffle = false;
  lo.workers = 0;
  StatusOr<std::unique_ptr<PairLoader>> loader =
      PairLoader::Create(*dataset, samples, lo, config->data.sgbm);
  if (!loader.ok()) return ReportFatal(kCommand, loader.status());
  if (Status s = MakeDirectories(f.out); !s.ok()) return ReportFatal(kCommand, s);
  // Spread the pairs over the split (the test split is ordered by run).
  const size_t n = (*loader)->num_samples();
  for (int k = 0; k < f.pairs && static_cast<size_t>(k) < n; ++k) {
    const size_t index = n * static_cast<size_t>(k) / static_cast<size_t>(f.pairs);
    StatusOr<PairBatch> batch = (*loader)->Read({index});
    if (!batch.ok()) return ReportFatal(kCommand, batch.status());
    StatusOr<Image> image = RenderPairFigure(*bundle, *batch, *config);
    if (!image.ok()) return ReportFatal(kCommand, image.status());
    const std::string path = fmt::format("{}/figure4-{}-{}.png", f.out, f.method, k);
    if (Status s = WriteImageFile(path, *image); !s.ok()) return ReportFatal(kCommand, s);
    std::printf("%s (sample %lld)\n", path.c_str(),
                static_cast<long long>(batch->samples[0].id));
  }
  return 0;
}

}  // namespace

void AddFigureCommand(CLI::App* app, const CommonFlags* common, std::function<int()>* run) {
  auto f = std::make_shared<FigureFlags>();
  CLI::App* cmd = app->add_subcommand(
      "figure", "Draw the paper's Figure 4 for a few pairs (images, transform, maps, matches)");
  cmd->add_option("--data", f->data, "Dataset root in the UTIAS layout")->required();
  cmd->add_option("--manifest", f->manifest, "Manifest whose pairs are drawn")->required();
  cmd->add_option("--split", f->split, "Which split: test or train")->capture_default_str();
  cmd->add_option("--method", f->method, "A learned method with FeatNet features")
      ->capture_default_str();
  cmd->add_option("--checkpoint", f->checkpoint, "Checkpoint of that method");
  cmd->add_option("--pretrained-featnet", f->pretrained_featnet,
                  "FeatNet checkpoint (transnet and the colourspace rows)");
  cmd->add_option("--pairs", f->pairs, "How many pairs, spread over the split")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--out", f->out, "Directory for figure4-<method>-<k>.png")->required();
  cmd->add_option("--device", f->device, "cpu, cuda or cuda:N")->capture_default_str();
  cmd->callback([common, f, run] { *run = [common, f] { return Run(*common, *f); }; });
}

}  // namespace noctua
