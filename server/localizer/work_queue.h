// A fixed pool of worker threads fed from a bounded FIFO: the localizer's request queue.
// Submitting never blocks: when the jobs do not fit, TrySubmit returns false and the caller
// answers RESOURCE_EXHAUSTED. Jobs decide themselves whether they are still worth running
// (deadlines are checked by the job when it starts).
// Thread-safety: every method may be called from any thread; jobs run on the workers.
#ifndef NOCTUA_SERVER_LOCALIZER_WORK_QUEUE_H_
#define NOCTUA_SERVER_LOCALIZER_WORK_QUEUE_H_

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace noctua {

class WorkQueue {
 public:
  using Job = std::function<void()>;

  // `workers` >= 1 threads; at most `capacity` >= 0 jobs wait (jobs being run do not count,
  // nor jobs an idle worker takes at once: with capacity 0 a job is taken only when a worker
  // is free).
  WorkQueue(int workers, int capacity);
  // Stop()s.
  ~WorkQueue();

  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;

  // Queues all of `jobs` or none: false when the queue is stopped or more jobs would wait than
  // the capacity. A batch too large ever to fit (more jobs than capacity + workers) is taken
  // whole when nothing waits, and refused while anything does (the caller bounds batch sizes).
  bool TrySubmit(std::vector<Job> jobs);
  bool TrySubmit(Job job);

  // Stops accepting jobs, runs those already queued, joins the workers. Idempotent.
  void Stop();

  int workers() const { return num_workers_; }
  int capacity() const { return capacity_; }
  int queued() const;  // waiting, not yet started
  int running() const;

 private:
  void WorkerLoop();

  const int num_workers_;
  const int capacity_;
  std::mutex stop_mu_;  // serialises Stop()
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> jobs_;
  int running_ = 0;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_WORK_QUEUE_H_
