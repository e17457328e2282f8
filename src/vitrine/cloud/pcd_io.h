#pragma once
// PCD v0.7 import/export (Point Cloud Library format,
// https://pointclouds.org/documentation/tutorials/pcd_file_format.html).
//
// Writing: FIELDS x y z [rgb] [normal_x normal_y normal_z], all 4-byte floats, WIDTH = points,
// HEIGHT 1, DATA ascii or binary. Colours are packed like PCL's PointXYZRGB:
// uint32 (r << 16 | g << 8 | b) with alpha byte 0, stored in the float's bits; ASCII writes that
// float in shortest round-trip form (what Open3D's reader parses; alpha 0 keeps it finite). The
// body is streamed in chunks (no second copy of the cloud) into a temporary file that replaces
// `path` only when complete.
//
// Reading (our own parser, not PCL's or Open3D's): DATA ascii, binary and binary_compressed
// (LZF), any field order, F4/F8/I/U x y z and normals, rgb/rgba as F4, U4 or I4 (low 24 bits),
// COUNT > 1 and unknown fields skipped. ASCII rgb written as an integer (what PCL >= 1.8 writes)
// is read as the packed bits. Points with a non-finite coordinate (the holes of organised
// clouds) are dropped. Malformed headers and short bodies throw InputError naming the file.
#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <string_view>

#include "vitrine/cloud/point_cloud.h"
#include "vitrine/core/file_util.h"

namespace vitrine::cloud {

struct PcdWriteOptions {
  bool binary = true;
  // Written as VIEWPOINT (translation, identity rotation): the sensor position that
  // PCL tools and ReadPcd report, e.g. for orienting normals later.
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();
};

void WritePcd(const fs::path& path, const PointCloud& cloud, const PcdWriteOptions& options = {});

struct PcdInfo {
  std::size_t width = 0, height = 0;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();  // VIEWPOINT translation
  std::size_t dropped_non_finite = 0;                   // points skipped for NaN/inf coordinates
};

PointCloud ReadPcd(const fs::path& path, PcdInfo* info = nullptr);
// Parses PCD content held in memory; `name` is used in error messages.
PointCloud ParsePcd(std::string_view content, const std::string& name, PcdInfo* info = nullptr);

}  // namespace vitrine::cloud
