#include "vitrine/twin/box_tracker.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <optional>

#include "vitrine/core/error.h"

namespace vitrine::twin {
namespace {

using Pyramid = std::vector<cv::Mat>;

double Median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

cv::Point2f Center(const cv::Rect2f& r) { return {r.x + r.width / 2, r.y + r.height / 2}; }

// `box` moved by the motion that took `from` to `to` (shift of the centre, scale of the size).
cv::Rect2f Transfer(const cv::Rect2f& box, const cv::Rect2f& from, const cv::Rect2f& to) {
  const float sx = from.width > 0 ? to.width / from.width : 1, sy = from.height > 0 ? to.height / from.height : 1;
  const cv::Point2f c = Center(box) + (Center(to) - Center(from));
  const float w = box.width * sx, h = box.height * sy;
  return {c.x - w / 2, c.y - h / 2, w, h};
}

// The box on frame `f` from a history with gaps (a track started from a late detection
// knows the detection's frame and the later ones): linear between the entries around
// `f`, the last one before it at the end; nullopt before the first.
std::optional<cv::Rect2f> BoxAt(const std::deque<std::pair<int, cv::Rect2f>>& history, int f) {
  std::optional<std::pair<int, cv::Rect2f>> before;
  for (const auto& e : history) {
    if (e.first == f) return e.second;
    if (e.first < f) {
      before = e;
      continue;
    }
    if (!before) return std::nullopt;
    const float a = static_cast<float>(f - before->first) / static_cast<float>(e.first - before->first);
    const cv::Rect2f& p = before->second;
    const cv::Rect2f& q = e.second;
    return cv::Rect2f(p.x + a * (q.x - p.x), p.y + a * (q.y - p.y), p.width + a * (q.width - p.width), p.height + a * (q.height - p.height));
  }
  if (before) return before->second;
  return std::nullopt;
}

}  // namespace

struct BoxTracker::Images {
  std::deque<std::pair<int, cv::Mat>> grey;  // recent frames, oldest first
  Pyramid current;                            // pyramid of the newest one
};

void BoxTrackerOptions::Check() const {
  ProblemList p("box tracker options");
  p.Require(grid >= 2 && grid <= 32, fmt::format("tracker grid must be in [2, 32], got {}", grid));
  p.Require(window >= 3 && window <= 101, fmt::format("tracker window must be in [3, 101] px, got {}", window));
  p.Require(levels >= 0 && levels <= 8, fmt::format("tracker pyramid levels must be in [0, 8], got {}", levels));
  p.Require(std::isfinite(max_fb_error) && max_fb_error > 0, "tracker forward-backward error must be > 0");
  p.Require(min_points >= 1 && min_points <= grid * grid, "tracker min points must be in [1, grid^2]");
  p.Require(match_iou > 0 && match_iou <= 1, fmt::format("tracker match IoU must be in (0, 1], got {}", match_iou));
  p.Require(max_missed >= 0, fmt::format("tracker max missed must be >= 0, got {}", max_missed));
  p.Require(history >= 1 && history <= 1000, fmt::format("tracker history must be in [1, 1000] frames, got {}", history));
  p.ThrowIfAny();
}

double BoxIou(const cv::Rect2f& a, const cv::Rect2f& b) {
  const float inter = (a & b).area();
  const float uni = a.area() + b.area() - inter;
  return uni > 0 ? inter / uni : 0.0;
}

BoxTracker::BoxTracker(const BoxTrackerOptions& options) : options_(options), images_(std::make_unique<Images>()) { options_.Check(); }
BoxTracker::~BoxTracker() = default;
BoxTracker::BoxTracker(BoxTracker&&) noexcept = default;
BoxTracker& BoxTracker::operator=(BoxTracker&&) noexcept = default;

namespace {

// Median flow of each box from `from` to `to`; nullopt where too few points survive.
std::vector<std::optional<cv::Rect2f>> FlowBoxes(const Pyramid& from, const Pyramid& to, const std::vector<cv::Rect2f>& boxes,
                                                  const BoxTrackerOptions& o) {
  std::vector<std::optional<cv::Rect2f>> out(boxes.size());
  std::vector<cv::Point2f> p0;
  std::vector<int> owner;
  const cv::Size size = from[0].size();
  for (std::size_t b = 0; b < boxes.size(); ++b) {
    const cv::Rect2f r = boxes[b];
    for (int i = 0; i < o.grid; ++i) {
      for (int j = 0; j < o.grid; ++j) {  // inset by half a cell: the box edge is often background
        const cv::Point2f p(r.x + r.width * (j + 0.5f) / o.grid, r.y + r.height * (i + 0.5f) / o.grid);
        if (p.x < 0 || p.y < 0 || p.x > size.width - 1 || p.y > size.height - 1) continue;
        p0.push_back(p);
        owner.push_back(static_cast<int>(b));
      }
    }
  }
  if (p0.empty()) return out;
  std::vector<cv::Point2f> p1, back;
  std::vector<uchar> st1, st2;
  std::vector<float> err;
  const cv::Size win(o.window, o.window);
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.03);
  cv::calcOpticalFlowPyrLK(from, to, p0, p1, st1, err, win, o.levels, term);
  back = p0;
  cv::calcOpticalFlowPyrLK(to, from, p1, back, st2, err, win, o.levels, term, cv::OPTFLOW_USE_INITIAL_FLOW);
  std::map<int, std::vector<int>> good;
  for (std::size_t k = 0; k < p0.size(); ++k) {
    if (!st1[k] || !st2[k]) continue;
    const cv::Point2f d = back[k] - p0[k];
    if (std::hypot(d.x, d.y) <= o.max_fb_error) good[owner[k]].push_back(static_cast<int>(k));
  }
  for (auto& [b, idx] : good) {
    if (static_cast<int>(idx.size()) < o.min_points) continue;
    std::vector<double> dx, dy, ratio;
    for (int k : idx) dx.push_back(p1[k].x - p0[k].x), dy.push_back(p1[k].y - p0[k].y);
    for (std::size_t a = 0; a < idx.size(); ++a) {
      for (std::size_t c = a + 1; c < idx.size(); ++c) {
        const double d0 = cv::norm(p0[idx[a]] - p0[idx[c]]), d1 = cv::norm(p1[idx[a]] - p1[idx[c]]);
        if (d0 > 2) ratio.push_back(d1 / d0);
      }
    }
    const double s = ratio.empty() ? 1.0 : std::clamp(Median(ratio), 0.8, 1.25);
    const cv::Rect2f r = boxes[b];
    const cv::Point2f c = Center(r) + cv::Point2f(static_cast<float>(Median(dx)), static_cast<float>(Median(dy)));
    const float w = static_cast<float>(r.width * s), h = static_cast<float>(r.height * s);
    out[b] = cv::Rect2f(c.x - w / 2, c.y - h / 2, w, h);
  }
  return out;
}

}  // namespace

void BoxTracker::Track(const cv::Mat& image, int frame_index) {
  if (image.empty()) throw std::invalid_argument("BoxTracker::Track: empty image");
  if (frame_index <= frame_) throw std::invalid_argument(fmt::format("BoxTracker::Track: frame {} after frame {}", frame_index, frame_));
  cv::Mat grey;
  if (image.channels() == 1) grey = image;
  else cv::cvtColor(image, grey, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  frame_ = frame_index;
  std::vector<int> flow_idx;
  std::vector<cv::Rect2f> flow_boxes;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    tracks_[i].flowed = false;
    const bool still = std::find(options_.still_classes.begin(), options_.still_classes.end(), tracks_[i].object_class) != options_.still_classes.end();
    if (options_.optical_flow && !still) flow_idx.push_back(static_cast<int>(i)), flow_boxes.push_back(tracks_[i].box);
  }
  Pyramid pyr;
  if (options_.optical_flow) {
    cv::buildOpticalFlowPyramid(grey, pyr, cv::Size(options_.window, options_.window), options_.levels, true);
    if (!flow_boxes.empty() && !images_->current.empty() && images_->current[0].size() == grey.size()) {
      const auto moved = FlowBoxes(images_->current, pyr, flow_boxes, options_);
      for (std::size_t k = 0; k < moved.size(); ++k) {
        if (!moved[k]) continue;
        tracks_[flow_idx[k]].box = *moved[k];
        tracks_[flow_idx[k]].flowed = true;
      }
    }
    images_->current = std::move(pyr);
    images_->grey.emplace_back(frame_index, grey.clone());
    while (static_cast<int>(images_->grey.size()) > options_.history) images_->grey.pop_front();
  }
  for (auto& t : tracks_) {
    t.history.emplace_back(frame_index, t.box);
    while (static_cast<int>(t.history.size()) > options_.history) t.history.pop_front();
  }
}

std::vector<int> BoxTracker::Correct(const std::vector<DetectedBox>& detections, int detected_on) {
  if (frame_ < 0) throw std::logic_error("BoxTracker::Correct before the first Track()");
  if (detected_on > frame_) throw std::invalid_argument(fmt::format("BoxTracker::Correct: detections of frame {} after frame {}", detected_on, frame_));
  // Each track's box on the detection's frame (tracks without one started later: left alone).
  std::vector<std::optional<cv::Rect2f>> then(tracks_.size());
  for (std::size_t i = 0; i < tracks_.size(); ++i) then[i] = BoxAt(tracks_[i].history, detected_on);
  struct Pair {
    double iou;
    int det, track;
  };
  std::vector<Pair> pairs;
  for (int d = 0; d < static_cast<int>(detections.size()); ++d) {
    for (int t = 0; t < static_cast<int>(tracks_.size()); ++t) {
      if (!then[t] || tracks_[t].object_class != detections[d].object_class) continue;
      const double iou = BoxIou(*then[t], detections[d].box);
      if (iou >= options_.match_iou) pairs.push_back({iou, d, t});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.iou != b.iou ? a.iou > b.iou : (a.det != b.det ? a.det < b.det : a.track < b.track); });
  std::vector<int> ids(detections.size(), 0);
  std::vector<bool> track_used(tracks_.size(), false);
  for (const Pair& p : pairs) {
    if (ids[p.det] != 0 || track_used[p.track]) continue;
    track_used[p.track] = true;
    twin::Track& t = tracks_[p.track];
    const DetectedBox& d = detections[p.det];
    ids[p.det] = t.id;
    const cv::Rect2f at_k = *then[p.track];
    for (auto& [f, b] : t.history)
      if (f >= detected_on) b = Transfer(d.box, at_k, b);  // the track's motion since k, applied to the detection
    t.box = t.history.back().second;
    t.score = d.score;
    t.truth_id = d.truth_id;
    t.last_detected = detected_on;
    t.missed = 0;
  }
  // Tracks this detection should have seen age; the oldest misses go.
  std::vector<twin::Track> kept;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    if (then[i] && !track_used[i] && ++tracks_[i].missed > options_.max_missed) continue;
    kept.push_back(std::move(tracks_[i]));
  }
  tracks_ = std::move(kept);
  // New tracks, brought from frame k to now by flow where the grey frame is still kept.
  std::vector<int> fresh;
  std::vector<cv::Rect2f> fresh_boxes;
  for (int d = 0; d < static_cast<int>(detections.size()); ++d) {
    if (ids[d] != 0) continue;
    twin::Track t;
    t.id = next_id_++;
    ids[d] = t.id;
    t.object_class = detections[d].object_class;
    t.box = detections[d].box;
    t.score = detections[d].score;
    t.truth_id = detections[d].truth_id;
    t.last_detected = detected_on;
    if (detected_on < frame_) t.history.emplace_back(detected_on, t.box);
    fresh.push_back(static_cast<int>(tracks_.size()));
    fresh_boxes.push_back(t.box);
    tracks_.push_back(std::move(t));
  }
  if (detected_on < frame_ && options_.optical_flow && !fresh.empty()) {
    const auto it = std::find_if(images_->grey.begin(), images_->grey.end(), [&](const auto& g) { return g.first == detected_on; });
    if (it != images_->grey.end()) {
      Pyramid from;
      cv::buildOpticalFlowPyramid(it->second, from, cv::Size(options_.window, options_.window), options_.levels, true);
      const auto moved = FlowBoxes(from, images_->current, fresh_boxes, options_);
      for (std::size_t k = 0; k < moved.size(); ++k) {
        const bool still = std::find(options_.still_classes.begin(), options_.still_classes.end(), tracks_[fresh[k]].object_class) != options_.still_classes.end();
        if (moved[k] && !still) tracks_[fresh[k]].box = *moved[k];
      }
    }
  }
  for (int k : fresh) tracks_[k].history.emplace_back(frame_, tracks_[k].box);
  return ids;
}

}  // namespace vitrine::twin
