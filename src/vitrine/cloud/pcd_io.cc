#include "vitrine/cloud/pcd_io.h"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <vector>

#include "vitrine/core/error.h"

namespace vitrine::cloud {
namespace {

static_assert(std::endian::native == std::endian::little, "PCD data is little-endian like the hosts PCL runs on");

constexpr std::size_t kChunk = 1 << 16;  // points per streamed chunk

float PackRgb(const Rgb& c) {
  const std::uint32_t v = (std::uint32_t{c.r} << 16) | (std::uint32_t{c.g} << 8) | c.b;
  return std::bit_cast<float>(v);
}

Rgb UnpackRgb(std::uint32_t v) {
  return {static_cast<std::uint8_t>(v >> 16), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v)};
}

void AppendRaw(std::string& buf, const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); }

void FlushTo(std::ofstream& out, std::string& buf, const fs::path& path) {
  out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!out) throw InputError(path.string(), "write failed (disk full?)");
  buf.clear();
}

// ---------------------------------------------------------------- reading

enum class DataFormat { kAscii, kBinary, kBinaryCompressed };

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  std::size_t count = 1;
  std::size_t offset = 0;  // byte offset in a binary record
  std::size_t column = 0;  // first token in an ASCII line
};

struct Header {
  std::vector<Field> fields;
  std::size_t width = 0, height = 0, points = 0;
  bool has_size = false, has_type = false, has_count = false, has_width = false, has_height = false,
       has_points = false;
  Eigen::Vector3d viewpoint = Eigen::Vector3d::Zero();
  DataFormat format = DataFormat::kAscii;
  std::size_t record_bytes = 0, tokens = 0;
};

std::vector<std::string_view> Split(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    const std::size_t b = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
    if (i > b) out.push_back(line.substr(b, i - b));
  }
  return out;
}

template <typename T>
std::optional<T> ParseNumber(std::string_view s) {
  T v{};
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size()) return std::nullopt;
  return v;
}

// LZF decompression (the format of PCL's binary_compressed: liblzf by Marc Lehmann). Every
// read and write is bounds-checked, so corrupt data throws instead of overrunning.
std::string LzfDecompress(std::string_view in, std::size_t out_size, const std::string& name) {
  std::string out(out_size, '\0');
  std::size_t ip = 0, op = 0;
  auto corrupt = [&] { return InputError(name, "corrupt binary_compressed data"); };
  while (ip < in.size()) {
    std::size_t ctrl = static_cast<unsigned char>(in[ip++]);
    if (ctrl < 32) {  // a run of ctrl + 1 literal bytes
      ++ctrl;
      if (ip + ctrl > in.size() || op + ctrl > out_size) throw corrupt();
      std::memcpy(out.data() + op, in.data() + ip, ctrl);
      ip += ctrl;
      op += ctrl;
    } else {  // a back reference: length (3 bits, extended by a byte) and distance (13 bits)
      std::size_t len = ctrl >> 5;
      std::size_t back = (ctrl & 0x1f) << 8;
      if (len == 7) {
        if (ip >= in.size()) throw corrupt();
        len += static_cast<unsigned char>(in[ip++]);
      }
      if (ip >= in.size()) throw corrupt();
      back += static_cast<unsigned char>(in[ip++]);
      len += 2;
      if (back + 1 > op || op + len > out_size) throw corrupt();
      // Byte by byte: the source may overlap what is being written (run-length repeats).
      for (std::size_t k = 0; k < len; ++k, ++op) out[op] = out[op - back - 1];
    }
  }
  if (op != out_size) throw InputError(name, fmt::format("binary_compressed data gives {} bytes, header says {}", op, out_size));
  return out;
}

Header ParseHeader(std::string_view content, const std::string& name, std::size_t* body_start) {
  Header h;
  std::size_t pos = 0;
  int line_no = 0;
  bool have_fields = false, have_data = false;
  while (pos < content.size() && !have_data) {
    std::size_t nl = content.find('\n', pos);
    if (nl == std::string_view::npos) nl = content.size();
    std::string_view line = content.substr(pos, nl - pos);
    pos = std::min(nl + 1, content.size());
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find('\0') != std::string_view::npos) {
      throw InputError(name, fmt::format("header line {}: binary bytes before DATA (not a PCD header)", line_no));
    }
    const auto tok = Split(line);
    if (tok.empty() || tok[0][0] == '#') continue;
    auto bad = [&](const std::string& what) { return InputError(name, fmt::format("header line {}: {}", line_no, what)); };
    const std::string_view key = tok[0];
    const std::size_t n = tok.size() - 1;
    auto per_field = [&]() {
      if (!have_fields) throw bad(fmt::format("{} before FIELDS", key));
      if (n != h.fields.size()) throw bad(fmt::format("{} has {} entries for {} fields", key, n, h.fields.size()));
    };
    if (key == "VERSION") {
      if (n != 1) throw bad("VERSION needs one value");
    } else if (key == "FIELDS" || key == "COLUMNS") {
      if (have_fields) throw bad("second FIELDS line");
      if (n == 0) throw bad("FIELDS lists no fields");
      for (std::size_t i = 1; i < tok.size(); ++i) {
        Field f;
        f.name = std::string(tok[i]);
        // "_" is PCL's padding field and may repeat; real names must be unique.
        if (f.name != "_") {
          for (const auto& g : h.fields) {
            if (g.name == f.name) throw bad(fmt::format("field '{}' listed twice", f.name));
          }
        }
        h.fields.push_back(std::move(f));
      }
      have_fields = true;
    } else if (key == "SIZE") {
      per_field();
      for (std::size_t i = 0; i < n; ++i) {
        const auto s = ParseNumber<int>(tok[i + 1]);
        if (!s || (*s != 1 && *s != 2 && *s != 4 && *s != 8)) throw bad(fmt::format("SIZE '{}' is not 1, 2, 4 or 8", tok[i + 1]));
        h.fields[i].size = *s;
      }
      h.has_size = true;
    } else if (key == "TYPE") {
      per_field();
      for (std::size_t i = 0; i < n; ++i) {
        if (tok[i + 1].size() != 1 || std::string_view("FIU").find(tok[i + 1][0]) == std::string_view::npos) {
          throw bad(fmt::format("TYPE '{}' is not F, I or U", tok[i + 1]));
        }
        h.fields[i].type = tok[i + 1][0];
      }
      h.has_type = true;
    } else if (key == "COUNT") {
      per_field();
      for (std::size_t i = 0; i < n; ++i) {
        const auto c = ParseNumber<std::size_t>(tok[i + 1]);
        if (!c || *c == 0 || *c > 1000000) throw bad(fmt::format("COUNT '{}' is not a positive count", tok[i + 1]));
        h.fields[i].count = *c;
      }
      h.has_count = true;
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      const auto v = n == 1 ? ParseNumber<std::size_t>(tok[1]) : std::nullopt;
      if (!v) throw bad(fmt::format("{} needs one non-negative integer", key));
      if (key == "WIDTH") h.width = *v, h.has_width = true;
      else if (key == "HEIGHT") h.height = *v, h.has_height = true;
      else h.points = *v, h.has_points = true;
    } else if (key == "VIEWPOINT") {
      if (n != 7) throw bad("VIEWPOINT needs 7 numbers (tx ty tz qw qx qy qz)");
      for (std::size_t i = 0; i < 7; ++i) {
        const auto v = ParseNumber<double>(tok[i + 1]);
        if (!v || !std::isfinite(*v)) throw bad(fmt::format("VIEWPOINT value '{}' is not a number", tok[i + 1]));
        if (i < 3) h.viewpoint[static_cast<int>(i)] = *v;
      }
    } else if (key == "DATA") {
      if (n != 1) throw bad("DATA needs one of ascii, binary, binary_compressed");
      if (tok[1] == "ascii") h.format = DataFormat::kAscii;
      else if (tok[1] == "binary") h.format = DataFormat::kBinary;
      else if (tok[1] == "binary_compressed") h.format = DataFormat::kBinaryCompressed;
      else throw bad(fmt::format("unknown DATA format '{}'", tok[1]));
      have_data = true;
    } else {
      throw bad(fmt::format("unknown keyword '{}'", key));
    }
  }
  if (!have_data) throw InputError(name, line_no == 0 ? "empty file (not a PCD file)" : "PCD header has no DATA line (truncated?)");
  if (!have_fields) throw InputError(name, "PCD header has no FIELDS line");
  if (!h.has_size) throw InputError(name, "PCD header has no SIZE line");
  if (!h.has_type) throw InputError(name, "PCD header has no TYPE line");
  if (!h.has_width || !h.has_height) throw InputError(name, "PCD header needs WIDTH and HEIGHT");
  if (h.height != 0 && h.width > std::numeric_limits<std::size_t>::max() / h.height) {
    throw InputError(name, "WIDTH x HEIGHT overflows");
  }
  if (!h.has_points) h.points = h.width * h.height;
  if (h.points != h.width * h.height) {
    throw InputError(name, fmt::format("POINTS {} differs from WIDTH x HEIGHT = {}", h.points, h.width * h.height));
  }
  for (auto& f : h.fields) {
    if (f.type == 'F' && f.size != 4 && f.size != 8) throw InputError(name, fmt::format("field '{}': float of size {}", f.name, f.size));
    f.offset = h.record_bytes;
    f.column = h.tokens;
    h.record_bytes += static_cast<std::size_t>(f.size) * f.count;
    h.tokens += f.count;
  }
  if (h.record_bytes > 0 && h.points > std::numeric_limits<std::size_t>::max() / h.record_bytes) {
    throw InputError(name, "POINTS x record size overflows");
  }
  *body_start = pos;
  return h;
}

// Value of one scalar in a binary record (little-endian).
double ReadBinary(const char* p, const Field& f) {
  switch (f.type) {
    case 'F':
      if (f.size == 4) { float v; std::memcpy(&v, p, 4); return v; }
      { double v; std::memcpy(&v, p, 8); return v; }
    case 'I':
      switch (f.size) {
        case 1: { std::int8_t v; std::memcpy(&v, p, 1); return v; }
        case 2: { std::int16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::int32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::int64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
    default:
      switch (f.size) {
        case 1: { std::uint8_t v; std::memcpy(&v, p, 1); return v; }
        case 2: { std::uint16_t v; std::memcpy(&v, p, 2); return v; }
        case 4: { std::uint32_t v; std::memcpy(&v, p, 4); return v; }
        default: { std::uint64_t v; std::memcpy(&v, p, 8); return static_cast<double>(v); }
      }
  }
}

}  // namespace

void WritePcd(const fs::path& path, const PointCloud& cloud, const PcdWriteOptions& options) {
  cloud.Check(path.string());
  if (!options.viewpoint.allFinite()) throw OptionsError("PCD viewpoint must be finite");
  const bool has_c = cloud.HasColors(), has_n = cloud.HasNormals();
  const std::size_t n = cloud.size();
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string(), "cannot open for writing");
    const int fields = 3 + (has_c ? 1 : 0) + (has_n ? 3 : 0);
    auto repeat = [&](const char* s) {
      std::string r;
      for (int i = 0; i < fields; ++i) {
        if (i) r += ' ';
        r += s;
      }
      return r;
    };
    std::string buf = "# .PCD v0.7 - Point Cloud Data file format (written by vitrine)\nVERSION 0.7\nFIELDS x y z";
    if (has_c) buf += " rgb";
    if (has_n) buf += " normal_x normal_y normal_z";
    const Eigen::Vector3d& v = options.viewpoint;
    buf += fmt::format("\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT 1\nVIEWPOINT {} {} {} 1 0 0 0\nPOINTS {}\nDATA {}\n",
                       repeat("4"), repeat("F"), repeat("1"), n, v.x(), v.y(), v.z(), n,
                       options.binary ? "binary" : "ascii");
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f& p = cloud.points[i];
      if (options.binary) {
        AppendRaw(buf, p.data(), 12);
        if (has_c) {
          const float rgb = PackRgb(cloud.colors[i]);
          AppendRaw(buf, &rgb, 4);
        }
        if (has_n) AppendRaw(buf, cloud.normals[i].data(), 12);
      } else {
        auto it = std::back_inserter(buf);
        fmt::format_to(it, "{} {} {}", p.x(), p.y(), p.z());
        // Shortest round-trip form of the packed (subnormal) float: exact for strtof and from_chars.
        if (has_c) fmt::format_to(it, " {}", PackRgb(cloud.colors[i]));
        if (has_n) fmt::format_to(it, " {} {} {}", cloud.normals[i].x(), cloud.normals[i].y(), cloud.normals[i].z());
        buf += '\n';
      }
      if ((i + 1) % kChunk == 0) FlushTo(out, buf, path);
    }
    FlushTo(out, buf, path);
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

PointCloud ParsePcd(std::string_view content, const std::string& name, PcdInfo* info) {
  std::size_t body_at = 0;
  const Header h = ParseHeader(content, name, &body_at);
  auto find = [&](std::initializer_list<const char*> names) -> const Field* {
    for (const char* want : names) {
      for (const auto& f : h.fields) {
        if (f.name == want) return &f;
      }
    }
    return nullptr;
  };
  const Field *fx = find({"x"}), *fy = find({"y"}), *fz = find({"z"});
  if (!fx || !fy || !fz) throw InputError(name, "PCD fields lack x, y or z");
  const Field *nx = find({"normal_x"}), *ny = find({"normal_y"}), *nz = find({"normal_z"});
  const bool has_n = nx && ny && nz;
  const Field* fc = find({"rgb", "rgba"});
  if (fc && fc->size != 4) throw InputError(name, fmt::format("field '{}' has size {}, expected 4", fc->name, fc->size));

  std::string_view body = content.substr(body_at);
  std::string decompressed;
  if (h.format == DataFormat::kBinaryCompressed) {
    if (body.size() < 8) throw InputError(name, "binary_compressed data lacks its size words (truncated?)");
    std::uint32_t packed = 0, unpacked = 0;
    std::memcpy(&packed, body.data(), 4);
    std::memcpy(&unpacked, body.data() + 4, 4);
    if (unpacked != h.points * h.record_bytes) {
      throw InputError(name, fmt::format("binary_compressed holds {} bytes, {} points need {}", unpacked, h.points,
                                         h.points * h.record_bytes));
    }
    // LZF expands at most ~90x (a 3-byte back reference gives 264 bytes): a larger claim is corrupt
    // and must not make us allocate gigabytes.
    if (unpacked / 100 > packed) throw InputError(name, "binary_compressed sizes are inconsistent (corrupt?)");
    if (packed > body.size() - 8) throw InputError(name, "binary_compressed data is shorter than its size word (truncated?)");
    if (unpacked > 0) decompressed = LzfDecompress(body.substr(8, packed), unpacked, name);
  } else if (h.format == DataFormat::kBinary) {
    if (h.record_bytes > 0 && h.points > body.size() / h.record_bytes) {
      throw InputError(name, fmt::format("{} points need {} bytes of data, the file has {} (truncated?)", h.points,
                                         h.points * h.record_bytes, body.size()));
    }
  } else if (h.points > body.size() / 2 + 1) {
    // Every ASCII point needs at least a digit and a line break: reject absurd counts before allocating.
    throw InputError(name, fmt::format("{} points claimed but only {} bytes of data (truncated?)", h.points, body.size()));
  }

  PointCloud cloud;
  cloud.points.reserve(h.points);
  if (has_n) cloud.normals.reserve(h.points);
  if (fc) cloud.colors.reserve(h.points);
  std::size_t dropped = 0;
  // Appends one point from a getter of each field's first value (colours get the raw bits).
  auto add = [&](auto&& value, auto&& color_bits) {
    const Eigen::Vector3d p(value(*fx), value(*fy), value(*fz));
    if (!p.allFinite() || !p.cast<float>().allFinite()) {
      ++dropped;
      return;
    }
    cloud.points.push_back(p.cast<float>());
    if (has_n) cloud.normals.emplace_back(value(*nx), value(*ny), value(*nz));
    if (fc) cloud.colors.push_back(UnpackRgb(color_bits()));
  };

  if (h.format == DataFormat::kBinary) {
    for (std::size_t i = 0; i < h.points; ++i) {
      const char* rec = body.data() + i * h.record_bytes;
      add([&](const Field& f) { return ReadBinary(rec + f.offset, f); },
          [&] {
            std::uint32_t bits;
            std::memcpy(&bits, rec + fc->offset, 4);
            return bits;
          });
    }
  } else if (h.format == DataFormat::kBinaryCompressed) {
    // Compressed data is stored field by field (all x, then all y, ...), not point by point.
    auto at = [&](const Field& f, std::size_t i) { return decompressed.data() + f.offset * h.points + i * f.size * f.count; };
    for (std::size_t i = 0; i < h.points; ++i) {
      add([&](const Field& f) { return ReadBinary(at(f, i), f); },
          [&] {
            std::uint32_t bits;
            std::memcpy(&bits, at(*fc, i), 4);
            return bits;
          });
    }
  } else {
    std::size_t pos = 0, line_no = 0, got = 0;
    std::vector<std::string_view> tok;
    while (got < h.points) {
      if (pos >= body.size()) {
        throw InputError(name, fmt::format("ASCII data ends after {} of {} points (truncated?)", got, h.points));
      }
      std::size_t nl = body.find('\n', pos);
      if (nl == std::string_view::npos) nl = body.size();
      std::string_view line = body.substr(pos, nl - pos);
      pos = nl + 1;
      ++line_no;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      tok = Split(line);
      if (tok.empty()) continue;
      if (tok.size() != h.tokens) {
        throw InputError(name, fmt::format("data line {}: {} values, the fields need {}", line_no, tok.size(), h.tokens));
      }
      auto number = [&](const Field& f) {
        const auto t = tok[f.column];
        // PCL writes the holes of organised clouds as "nan".
        if (t == "nan" || t == "NaN" || t == "-nan") return std::numeric_limits<double>::quiet_NaN();
        const auto v = ParseNumber<double>(t);
        if (!v || (f.type != 'F' && *v != std::floor(*v))) {
          throw InputError(name, fmt::format("data line {}: bad value '{}' for field '{}'", line_no, t, f.name));
        }
        return *v;
      };
      add(number, [&]() -> std::uint32_t {
        const auto t = tok[fc->column];
        // Integers are the packed bits (PCL >= 1.8 and U/I fields); anything else is the float itself.
        if (const auto u = ParseNumber<std::uint32_t>(t)) return *u;
        if (const auto s = ParseNumber<std::int32_t>(t)) return static_cast<std::uint32_t>(*s);
        const auto f = fc->type == 'F' ? ParseNumber<float>(t) : std::nullopt;
        if (!f) throw InputError(name, fmt::format("data line {}: bad colour '{}'", line_no, t));
        return std::bit_cast<std::uint32_t>(*f);
      });
      ++got;
    }
    // More data lines than POINTS: the header claims too few points.
    const std::string_view rest = body.substr(std::min(pos, body.size()));
    if (!std::all_of(rest.begin(), rest.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); })) {
      throw InputError(name, fmt::format("data after the {} points the header declares (does POINTS claim too few?)", h.points));
    }
  }
  // Likewise for binary data (a final line break aside).
  std::size_t used = body.size();
  if (h.format == DataFormat::kBinary) used = h.points * h.record_bytes;
  if (h.format == DataFormat::kBinaryCompressed) {  // body holds at least the two size words (checked above)
    std::uint32_t packed = 0;
    std::memcpy(&packed, body.data(), 4);
    used = 8 + static_cast<std::size_t>(packed);
  }
  if (used < body.size()) {
    const std::string_view rest = body.substr(used);
    const bool line_break = rest.size() <= 2 && std::all_of(rest.begin(), rest.end(), [](char c) { return c == '\n' || c == '\r'; });
    if (!line_break) {
      throw InputError(name, fmt::format("{} bytes of data after the {} points the header declares (does POINTS claim too few?)",
                                         rest.size(), h.points));
    }
  }
  if (info) {
    info->width = h.width;
    info->height = h.height;
    info->viewpoint = h.viewpoint;
    info->dropped_non_finite = dropped;
  }
  return cloud;
}

PointCloud ReadPcd(const fs::path& path, PcdInfo* info) {
  const std::string content = ReadFile(path);
  return ParsePcd(content, path.string(), info);
}

}  // namespace vitrine::cloud
