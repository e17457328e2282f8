#include "vitrine/twin/detector_worker.h"

#include <chrono>
#include <stdexcept>

namespace vitrine::twin {

DetectorWorker::DetectorWorker(std::unique_ptr<BoxDetector> detector) : detector_(std::move(detector)) {
  if (!detector_) throw std::invalid_argument("DetectorWorker: no detector");
  thread_ = std::thread([this] { Run(); });
}

DetectorWorker::~DetectorWorker() { Stop(); }

void DetectorWorker::Submit(const Frame& frame) {
  Frame copy;
  copy.image = frame.image.clone();  // the source may reuse its buffer
  copy.time_s = frame.time_s;
  copy.index = frame.index;
  copy.name = frame.name;
  copy.truth = frame.truth;
  {
    std::lock_guard lock(mutex_);
    if (stop_) throw std::logic_error("DetectorWorker::Submit after Stop");
    if (pending_) dropped_++;
    pending_ = std::move(copy);
  }
  wake_.notify_one();
}

std::vector<std::shared_ptr<const DetectionResult>> DetectorWorker::TakeResults() {
  std::lock_guard lock(mutex_);
  if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
  std::vector<std::shared_ptr<const DetectionResult>> out(results_.begin(), results_.end());
  results_.clear();
  return out;
}

void DetectorWorker::WaitIdle() {
  std::unique_lock lock(mutex_);
  idle_.wait(lock, [this] { return stop_ || (!pending_ && !running_); });
}

bool DetectorWorker::Busy() const {
  std::lock_guard lock(mutex_);
  return pending_.has_value() || running_;
}

int DetectorWorker::dropped() const {
  std::lock_guard lock(mutex_);
  return dropped_;
}

void DetectorWorker::Stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
    pending_.reset();
  }
  wake_.notify_one();
  if (thread_.joinable()) thread_.join();
  idle_.notify_all();
}

void DetectorWorker::Run() {
  while (true) {
    Frame frame;
    {
      std::unique_lock lock(mutex_);
      wake_.wait(lock, [this] { return stop_ || pending_.has_value(); });
      if (stop_) break;
      frame = std::move(*pending_);
      pending_.reset();
      running_ = true;
    }
    auto result = std::make_shared<DetectionResult>();
    result->frame_index = frame.index;
    result->time_s = frame.time_s;
    std::exception_ptr error;
    const auto t0 = std::chrono::steady_clock::now();
    try {
      result->boxes = detector_->Detect(frame);
    } catch (...) {
      error = std::current_exception();
    }
    result->detect_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    {
      std::lock_guard lock(mutex_);
      running_ = false;
      if (error) error_ = error;
      else results_.push_back(std::move(result));
    }
    idle_.notify_all();
  }
}

}  // namespace vitrine::twin
