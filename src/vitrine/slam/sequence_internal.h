#pragma once
// Pieces the sequence readers share (sequence*.cc only; not part of the slam API).
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "vitrine/slam/sequence.h"

namespace vitrine::calib {
class Rectifier;
}  // namespace vitrine::calib

namespace vitrine::slam::detail {

// One "timestamp filename" line of a TUM-style list (rgb.txt, depth.txt, right.txt, ...).
struct StampedFile {
  double timestamp = 0;
  std::string file;  // as written, relative to the dataset folder
};

// Reads a TUM-style list: '#' lines and blank lines are comments, then "timestamp filename"
// (further columns are ignored). Throws InputError naming the file and line for a malformed
// line or a timestamp that is not after the previous one, and for a list without entries.
std::vector<StampedFile> ReadStampedList(const fs::path& path);

// Rows of an "t_rgb rgb t_depth depth" association file (ORB-SLAM2 style); the same checks,
// on the first timestamp.
struct AssociatedPair {
  StampedFile first, second;
};
std::vector<AssociatedPair> ReadAssociations(const fs::path& path);

// TUM associate.py: every pair (i, j) with |a[i] - b[j]| < max_dt, taken greedily by
// smallest difference (ties: smaller i, then smaller j), each element used at most once;
// returned sorted by i. a and b must be sorted.
std::vector<std::pair<std::size_t, std::size_t>> AssociateByTime(const std::vector<double>& a, const std::vector<double>& b,
                                                                  double max_dt);

// The files of one frame (empty paths: not used).
struct FrameFiles {
  double timestamp = 0;
  fs::path image, right, depth, mask;
};

// Drops the frames whose files are missing on disk; logs one warning (`what`: the dataset)
// giving their count, and returns it.
int DropMissingFrames(std::vector<FrameFiles>& frames, const std::string& what);

// Applies options.first_frame and options.max_frames. Throws InputError naming
// options.path when no frame is left.
void ApplyFrameWindow(std::vector<FrameFiles>& frames, const SequenceOptions& options, int missing);

// An 8-bit image (CV_8UC1 or CV_8UC3; BGRA becomes BGR). Throws InputError naming the file
// for an unreadable, corrupt or non-8-bit image.
cv::Mat ReadFrameImage(const fs::path& path);
// Depth as CV_32F metres: 16-bit single-channel PNG / depth_scale, or a float PFM in metres
// (non-finite = 0). Throws InputError naming the file for any other type ("depth of the wrong type").
cv::Mat ReadDepthImage(const fs::path& path, double depth_scale);

// Fills info.camera's size from the first frame's image, or, when the camera already has a
// size (from a calibration), checks it: InputError naming `calibration_name` when it differs.
void FitCameraToFirstFrame(SequenceInfo& info, const FrameFiles& first, const std::string& calibration_name);

// Rigid transform from a 3x3 rotation (cv::Mat, double) and optional 3x1 translation.
Eigen::Isometry3d IsometryFromCv(const cv::Mat& R, const cv::Mat& t = {});

struct FileSequenceOptions {
  double depth_scale = 5000;
  bool mask_marks_person = false;  // the mask files mark the person with 255 (synth): invert to InputFrame's 0 = ignore
  std::shared_ptr<const calib::Rectifier> rectifier;  // stereo pairs to undistort + rectify (EuRoC)
};

// A sequence read frame by frame from files (TUM, synth, KITTI, EuRoC).
std::unique_ptr<Sequence> MakeFileSequence(SequenceInfo info, std::vector<FrameFiles> frames, FileSequenceOptions options);

// The readers (options already checked).
std::unique_ptr<Sequence> OpenTum(const SequenceOptions& options);
std::unique_ptr<Sequence> OpenSynth(const SequenceOptions& options);
std::unique_ptr<Sequence> OpenKitti(const SequenceOptions& options);
std::unique_ptr<Sequence> OpenEuroc(const SequenceOptions& options);
std::unique_ptr<Sequence> OpenComposite(const SequenceOptions& options);

// "640x480".
std::string SizeText(int width, int height);
// The dataset folder's own name ("rgbd_dataset_freiburg1_rpy"), also for paths ending in '/'.
std::string FolderName(const fs::path& path);

}  // namespace vitrine::slam::detail
