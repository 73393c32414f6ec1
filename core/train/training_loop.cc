#include "core/train/training_loop.h"

#include <algorithm>
#include <chrono>
#include <utility>

#include <fmt/format.h>

namespace noctua {
namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// The micro-batch this rank trains after micro-batch k of steps[s], within this epoch and the
// `steps_left` steps the loop may still take (steps[s] the first of them); null if none.
const std::vector<int64_t>* NextMicroBatch(const std::vector<PlannedStep>& steps, size_t s,
                                           size_t k, int64_t steps_left) {
  if (k + 1 < steps[s].micro_batches.size()) return &steps[s].micro_batches[k + 1];
  for (size_t j = s + 1; j < steps.size() && static_cast<int64_t>(j - s) < steps_left; ++j) {
    if (!steps[j].micro_batches.empty()) return &steps[j].micro_batches.front();
  }
  return nullptr;
}

}  // namespace

std::vector<std::vector<int64_t>> SplitMicroBatches(const std::vector<int64_t>& ids,
                                                    int64_t micro_batch_size) {
  std::vector<std::vector<int64_t>> out;
  const int64_t n = static_cast<int64_t>(ids.size());
  const int64_t m = micro_batch_size > 0 ? micro_batch_size : std::max<int64_t>(n, 1);
  for (int64_t begin = 0; begin < n; begin += m) {
    out.emplace_back(ids.begin() + begin, ids.begin() + std::min(n, begin + m));
  }
  return out;
}

ScheduleStepPlan::ScheduleStepPlan(TrainSchedule schedule, int64_t seed, int world_size, int rank,
                                   int64_t micro_batch_size)
    : schedule_(schedule), seed_(seed), world_size_(world_size), rank_(rank),
      micro_(micro_batch_size) {}

StatusOr<std::vector<PlannedStep>> ScheduleStepPlan::Epoch(int64_t epoch, int64_t first) {
  if (schedule_.num_samples <= 0 || schedule_.global_batch <= 0) {
    return InvalidArgumentError(fmt::format("a schedule of {} pairs in batches of {}",
                                            schedule_.num_samples, schedule_.global_batch));
  }
  if (world_size_ <= 0 || rank_ < 0 || rank_ >= world_size_) {
    return InvalidArgumentError(fmt::format("rank {} of a world of {}", rank_, world_size_));
  }
  const std::vector<int64_t> permutation =
      EpochPermutation(schedule_.num_samples, seed_, epoch);
  std::vector<PlannedStep> steps;
  for (int64_t s = std::max<int64_t>(first, 0); s < schedule_.steps_per_epoch(); ++s) {
    PlannedStep step;
    step.step_in_epoch = s;
    step.global_count = schedule_.StepCount(s);
    step.micro_batches =
        SplitMicroBatches(StepShardIds(permutation, schedule_, s, world_size_, rank_), micro_);
    steps.push_back(std::move(step));
  }
  return steps;
}

TrainingLoopResult RunTrainingLoop(DataParallelModel& model, StepPlan& plan,
                                   Collective& collective, CheckpointSink& sink,
                                   const TrainingLoopOptions& options) {
  using End = TrainingLoopResult::End;
  using Part = TrainingLoopResult::Part;
  TrainingLoopResult result;
  result.epoch = options.start_epoch;
  result.global_step = options.start_global_step;
  auto failed = [&result](Part part, Status status) {
    result.end = End::kFailed;
    result.failed_in = part;
    result.status = std::move(status);
    return result;
  };
  const int64_t spe = options.steps_per_epoch;
  if (spe <= 0 || options.epochs < 0) {
    return failed(Part::kPlan, InvalidArgumentError(fmt::format(
                                   "a training loop of {} epochs of {} steps", options.epochs, spe)));
  }
  const int64_t total = options.epochs * spe;
  const int64_t stop =
      options.stop_after > 0 ? std::min(options.stop_after, total) : total;
  const std::vector<std::string> names = model.LossNames();
  const auto has_gradient = std::find(names.begin(), names.end(), kHasGradientValue);
  const std::vector<at::Tensor> buffers = model.buffers();
  if (Status s = collective.Begin(model.parameters(), buffers); !s.ok()) {
    return failed(Part::kCollective, s);
  }

  const auto t_start = Clock::now();
  int64_t global_step = options.start_global_step;
  for (int64_t epoch = options.start_epoch; epoch < options.epochs && global_step < stop;
       ++epoch) {
    result.epoch = epoch;
    if (Status s = model.BeginEpoch(epoch); !s.ok()) return failed(Part::kModel, s);
    if (Status s = collective.BeginEpoch(model.parameters()); !s.ok()) {
      return failed(Part::kCollective, s);
    }
    StatusOr<std::vector<PlannedStep>> steps = plan.Epoch(epoch, global_step - epoch * spe);
    if (!steps.ok()) return failed(Part::kPlan, steps.status());
    bool current_hinted = false;  // the model was told of the micro-batch about to train
    for (size_t si = 0; si < steps->size(); ++si) {
      const PlannedStep& planned = (*steps)[si];
      if (global_step >= stop) break;
      if (options.interrupted && options.interrupted()) {
        result.end = End::kInterrupted;
        return result;
      }
      if (planned.global_count <= 0) {
        return failed(Part::kPlan, InternalError(fmt::format(
                                       "step {} of epoch {} has no pairs", planned.step_in_epoch, epoch)));
      }
      const auto t0 = Clock::now();
      model.ZeroGrad();
      std::vector<double> values(names.size(), 0.0);
      const size_t micro_batches = planned.micro_batches.size();
      for (size_t k = 0; k < micro_batches; ++k) {
        const std::vector<int64_t>& part = planned.micro_batches[k];
        if (options.on_micro_batch) {
          options.on_micro_batch(epoch, planned, global_step + 1, static_cast<int>(k));
        }
        // Hints run one micro-batch ahead, so the model can read the next while this one
        // trains.
        if (!current_hinted) model.Prefetch(part);
        const std::vector<int64_t>* next = NextMicroBatch(*steps, si, k, stop - global_step);
        if (next != nullptr) model.Prefetch(*next);
        current_hinted = next != nullptr;
        if (k + 1 == micro_batches) collective.BeforeFinalBackward();
        const double w =
            static_cast<double>(part.size()) / static_cast<double>(planned.global_count);
        StatusOr<std::map<std::string, double>> losses = model.ForwardBackward(part, w);
        if (!losses.ok()) return failed(Part::kModel, losses.status());
        for (size_t i = 0; i < names.size(); ++i) {
          auto it = losses->find(names[i]);
          if (it == losses->end()) {
            return failed(Part::kModel,
                          InternalError("the model returned no value named '" + names[i] + "'"));
          }
          values[i] += w * it->second;
        }
      }
      if (Status s = collective.ReduceGradients(); !s.ok()) return failed(Part::kCollective, s);
      if (Status s = collective.ReduceValues(&values); !s.ok()) {
        return failed(Part::kCollective, s);
      }
      const bool step_optimizer =
          has_gradient == names.end() || values[has_gradient - names.begin()] > 0;
      if (step_optimizer) {
        if (Status s = model.OptimizerStep(); !s.ok()) return failed(Part::kModel, s);
      }
      // Buffers (batch-norm statistics) each rank updated from its own micro-batches: rank
      // 0's win, as in DDP, so that parameters and buffers agree after every step.
      if (!buffers.empty()) {
        if (Status s = collective.SyncBuffers(buffers); !s.ok()) {
          return failed(Part::kCollective, s);
        }
      }
      ++global_step;
      result.global_step = global_step;

      const auto now = Clock::now();
      StepRecord record;
      record.epoch = epoch;
      record.step_in_epoch = planned.step_in_epoch + 1;
      record.global_step = global_step;
      record.pairs = planned.global_count;
      for (size_t i = 0; i < names.size(); ++i) record.values[names[i]] = values[i];
      record.stepped = step_optimizer;
      record.epoch_end = record.step_in_epoch == spe;
      record.seconds = Seconds(t_start, now);
      record.step_seconds = Seconds(t0, now);
      if (options.on_step) {
        if (Status s = options.on_step(record); !s.ok()) return failed(Part::kObserver, s);
      }

      const bool out_of_time = options.max_seconds > 0 && record.seconds >= options.max_seconds;
      const bool final = global_step == stop || out_of_time;
      if (record.epoch_end || final ||
          (options.checkpoint_every > 0 && global_step % options.checkpoint_every == 0)) {
        CheckpointPoint at;
        at.epoch = record.epoch_end ? epoch + 1 : epoch;
        at.step_in_epoch = record.epoch_end ? 0 : record.step_in_epoch;
        at.global_step = global_step;
        StatusOr<bool> stop_here = sink.Save(model, at, final);
        if (!stop_here.ok()) return failed(Part::kSink, stop_here.status());
        result.epoch = at.epoch;
        if (final) {
          result.end = global_step == stop ? End::kFinished : End::kOutOfTime;
          return result;
        }
        if (*stop_here) {
          result.end = End::kSinkStopped;
          return result;
        }
      }
    }
  }
  result.end = End::kFinished;
  return result;
}

}  // namespace noctua
