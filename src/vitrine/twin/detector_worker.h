#pragma once
// A detector on its own thread: it owns its BoxDetector, takes the latest offered
// frame through a queue of one (an offered frame replaces one not yet started), and
// hands back immutable results tagged with the frame they were made on.
#include <condition_variable>
#include <deque>
#include <exception>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "vitrine/twin/box_detector.h"

namespace vitrine::twin {

struct DetectionResult {
  int frame_index = 0;
  double time_s = 0;
  std::vector<DetectedBox> boxes;
  double detect_ms = 0;  // wall time of the call on the worker
};

class DetectorWorker {
 public:
  explicit DetectorWorker(std::unique_ptr<BoxDetector> detector);
  ~DetectorWorker();  // Stop()
  DetectorWorker(const DetectorWorker&) = delete;
  DetectorWorker& operator=(const DetectorWorker&) = delete;

  // Offers `frame` (its image is copied); replaces a frame still waiting. Throws
  // std::logic_error after Stop().
  void Submit(const Frame& frame);
  // Results finished since the last call, oldest first. Rethrows (once) what the
  // detector threw on the worker.
  std::vector<std::shared_ptr<const DetectionResult>> TakeResults();
  // Blocks until nothing is waiting or running; then TakeResults() has every result.
  void WaitIdle();
  // True while a frame is waiting or being detected.
  bool Busy() const;
  // Frames replaced before the worker took them.
  int dropped() const;
  // Finishes the frame being detected (a waiting one is dropped) and joins the thread.
  void Stop();

 private:
  void Run();

  std::unique_ptr<BoxDetector> detector_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  std::optional<Frame> pending_;
  bool running_ = false, stop_ = false;
  int dropped_ = 0;
  std::deque<std::shared_ptr<const DetectionResult>> results_;
  std::exception_ptr error_;
  std::thread thread_;
};

}  // namespace vitrine::twin
