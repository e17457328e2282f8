#include "vitrine/cloud/ply_io.h"

#include <fmt/format.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"

namespace vitrine::cloud {
namespace {

static_assert(std::endian::native == std::endian::little, "PLY writer assumes a little-endian host");

constexpr std::size_t kChunk = 1 << 16;  // vertices per streamed chunk

void AppendRaw(std::string& buf, const void* p, std::size_t n) { buf.append(static_cast<const char*>(p), n); }

void FlushTo(std::ofstream& out, std::string& buf, const fs::path& path) {
  out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
  if (!out) throw InputError(path.string(), "write failed (disk full?)");
  buf.clear();
}

// `texcoords` (optional): u, v of the three corners of each triangle, named by `texture_file`.
void WritePlyImpl(const fs::path& path, const std::vector<Eigen::Vector3f>& points, const std::vector<Rgb>& colors,
                  const std::vector<Eigen::Vector3f>& normals,
                  const std::vector<std::array<std::uint32_t, 3>>* triangles, bool binary,
                  const std::vector<std::array<float, 6>>* texcoords = nullptr, const std::string& texture_file = {}) {
  const bool has_c = !colors.empty(), has_n = !normals.empty();
  if (triangles && points.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    throw InputError(path.string(), "too many vertices for PLY int indices");
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) throw InputError(path.string(), "cannot open for writing");
    std::string buf;
    buf += "ply\n";
    buf += binary ? "format binary_little_endian 1.0\n" : "format ascii 1.0\n";
    buf += "comment written by vitrine\n";
    if (texcoords) buf += fmt::format("comment TextureFile {}\n", texture_file);
    buf += fmt::format("element vertex {}\n", points.size());
    buf += "property float x\nproperty float y\nproperty float z\n";
    if (has_n) buf += "property float nx\nproperty float ny\nproperty float nz\n";
    if (has_c) buf += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    if (triangles) {
      buf += fmt::format("element face {}\n", triangles->size());
      buf += "property list uchar int vertex_indices\n";
      if (texcoords) buf += "property list uchar float texcoord\n";
    }
    buf += "end_header\n";
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (binary) {
        AppendRaw(buf, points[i].data(), 12);
        if (has_n) AppendRaw(buf, normals[i].data(), 12);
        if (has_c) AppendRaw(buf, &colors[i], 3);
      } else {
        auto it = std::back_inserter(buf);
        fmt::format_to(it, "{} {} {}", points[i].x(), points[i].y(), points[i].z());
        if (has_n) fmt::format_to(it, " {} {} {}", normals[i].x(), normals[i].y(), normals[i].z());
        if (has_c) fmt::format_to(it, " {} {} {}", colors[i].r, colors[i].g, colors[i].b);
        buf += '\n';
      }
      if ((i + 1) % kChunk == 0) FlushTo(out, buf, path);
    }
    if (triangles) {
      for (std::size_t i = 0; i < triangles->size(); ++i) {
        const auto& t = (*triangles)[i];
        if (binary) {
          const std::uint8_t three = 3;
          const std::int32_t idx[3] = {static_cast<std::int32_t>(t[0]), static_cast<std::int32_t>(t[1]),
                                       static_cast<std::int32_t>(t[2])};
          AppendRaw(buf, &three, 1);
          AppendRaw(buf, idx, 12);
          if (texcoords) {
            const std::uint8_t six = 6;
            AppendRaw(buf, &six, 1);
            AppendRaw(buf, (*texcoords)[i].data(), 24);
          }
        } else {
          fmt::format_to(std::back_inserter(buf), "3 {} {} {}", t[0], t[1], t[2]);
          if (texcoords) {
            const auto& c = (*texcoords)[i];
            fmt::format_to(std::back_inserter(buf), " 6 {} {} {} {} {} {}", c[0], c[1], c[2], c[3], c[4], c[5]);
          }
          buf += '\n';
        }
        if ((i + 1) % kChunk == 0) FlushTo(out, buf, path);
      }
    }
    FlushTo(out, buf, path);
    out.close();
    if (!out) throw InputError(path.string(), "write failed (disk full?)");
  });
}

// ---------------------------------------------------------------- reading

enum class Type { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

std::optional<Type> ParseType(std::string_view s) {
  if (s == "char" || s == "int8") return Type::kInt8;
  if (s == "uchar" || s == "uint8") return Type::kUInt8;
  if (s == "short" || s == "int16") return Type::kInt16;
  if (s == "ushort" || s == "uint16") return Type::kUInt16;
  if (s == "int" || s == "int32") return Type::kInt32;
  if (s == "uint" || s == "uint32") return Type::kUInt32;
  if (s == "float" || s == "float32") return Type::kFloat32;
  if (s == "double" || s == "float64") return Type::kFloat64;
  return std::nullopt;
}

int TypeSize(Type t) {
  switch (t) {
    case Type::kInt8:
    case Type::kUInt8: return 1;
    case Type::kInt16:
    case Type::kUInt16: return 2;
    case Type::kInt32:
    case Type::kUInt32:
    case Type::kFloat32: return 4;
    case Type::kFloat64: return 8;
  }
  return 1;
}

bool IsFloat(Type t) { return t == Type::kFloat32 || t == Type::kFloat64; }

struct Property {
  std::string name;
  Type type = Type::kFloat32;
  bool is_list = false;
  Type count_type = Type::kUInt8;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

enum class Format { kAscii, kBinaryLE, kBinaryBE };

// Reads typed values from the body, binary or ASCII, always bounds-checked.
class Reader {
 public:
  Reader(std::string_view body, Format format, const std::string& name) : data_(body), format_(format), name_(name) {}

  double Read(Type t) {
    if (format_ == Format::kAscii) return ReadAscii(t);
    const int n = TypeSize(t);
    if (pos_ + n > data_.size()) Fail("file ends before the data does (truncated?)");
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    if (format_ == Format::kBinaryBE) std::reverse(b, b + n);
    switch (t) {
      case Type::kInt8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
      case Type::kUInt8: return b[0];
      case Type::kInt16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::kUInt16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::kInt32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::kUInt32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::kFloat32: { float v; std::memcpy(&v, b, 4); return v; }
      case Type::kFloat64: { double v; std::memcpy(&v, b, 8); return v; }
    }
    return 0;
  }
  std::size_t remaining() const { return data_.size() - pos_; }
  std::string_view rest() const { return data_.substr(pos_); }
  [[noreturn]] void Fail(const std::string& problem) const { throw InputError(name_, problem); }

 private:
  double ReadAscii(Type t) {
    while (pos_ < data_.size() && std::isspace(static_cast<unsigned char>(data_[pos_]))) ++pos_;
    if (pos_ >= data_.size()) Fail("file ends before the data does (truncated?)");
    const char* begin = data_.data() + pos_;
    const char* end = data_.data() + data_.size();
    double v = 0;
    auto [ptr, ec] = std::from_chars(begin, end, v);
    if (ec != std::errc() || ptr == begin) {
      Fail(fmt::format("bad number '{}' in ASCII data", std::string(begin, std::min<std::size_t>(16, end - begin))));
    }
    if (!IsFloat(t) && v != std::floor(v)) Fail("non-integer value for an integer property");
    pos_ = ptr - data_.data();
    return v;
  }

  std::string_view data_;
  std::size_t pos_ = 0;
  Format format_;
  const std::string& name_;
};

// What a textured PLY adds: the texture file and u, v per triangle corner (in file convention).
struct PlyTexture {
  std::string file;
  std::vector<std::array<float, 6>> texcoords;  // one per triangle (after fan triangulation)
  bool has_texcoords = false;
};

TriangleMesh ParsePlyImpl(std::string_view content, const std::string& name, PlyTexture* tex);

}  // namespace

void WritePly(const fs::path& path, const PointCloud& cloud, bool binary) {
  cloud.Check(path.string());
  WritePlyImpl(path, cloud.points, cloud.colors, cloud.normals, nullptr, binary);
}

void WritePly(const fs::path& path, const TriangleMesh& mesh, bool binary) {
  mesh.Check(path.string());
  WritePlyImpl(path, mesh.vertices, mesh.colors, mesh.normals, &mesh.triangles, binary);
}

TriangleMesh ParsePly(std::string_view content, const std::string& name) { return ParsePlyImpl(content, name, nullptr); }

namespace {

TriangleMesh ParsePlyImpl(std::string_view content, const std::string& name, PlyTexture* tex) {
  // --- header
  std::size_t pos = 0;
  auto next_line = [&]() -> std::optional<std::string_view> {
    if (pos >= content.size()) return std::nullopt;
    std::size_t nl = content.find('\n', pos);
    if (nl == std::string_view::npos) nl = content.size();
    std::string_view line = content.substr(pos, nl - pos);
    pos = nl + 1;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return line;
  };
  auto first = next_line();
  if (!first || *first != "ply") throw InputError(name, "not a PLY file (no 'ply' magic line)");
  std::optional<Format> format;
  std::vector<Element> elements;
  bool ended = false;
  int line_no = 1;
  while (auto line = next_line()) {
    ++line_no;
    if (line_no > 100000) break;
    std::istringstream ls{std::string(*line)};
    std::string key;
    ls >> key;
    if (key == "comment" && tex) {
      std::string word, rest;
      ls >> word;
      if (word == "TextureFile") {
        std::getline(ls, rest);
        const auto first_char = rest.find_first_not_of(" \t");
        tex->file = first_char == std::string::npos ? "" : rest.substr(first_char);
      }
      continue;
    }
    if (key.empty() || key == "comment" || key == "obj_info") continue;
    if (key == "end_header") {
      ended = true;
      break;
    }
    auto bad = [&](const std::string& what) {
      return InputError(name, fmt::format("header line {}: {}", line_no, what));
    };
    if (key == "format") {
      std::string f, version;
      ls >> f >> version;
      if (f == "ascii") format = Format::kAscii;
      else if (f == "binary_little_endian") format = Format::kBinaryLE;
      else if (f == "binary_big_endian") format = Format::kBinaryBE;
      else throw bad(fmt::format("unknown format '{}'", f));
    } else if (key == "element") {
      Element e;
      std::string count;
      ls >> e.name >> count;
      auto [p, ec] = std::from_chars(count.data(), count.data() + count.size(), e.count);
      if (e.name.empty() || ec != std::errc() || p != count.data() + count.size()) {
        throw bad("malformed element line");
      }
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) throw bad("property before any element");
      Property p;
      std::string t;
      ls >> t;
      if (t == "list") {
        std::string ct, it;
        ls >> ct >> it >> p.name;
        auto c = ParseType(ct), i = ParseType(it);
        if (!c || !i || IsFloat(*c)) throw bad("malformed list property");
        p.is_list = true;
        p.count_type = *c;
        p.type = *i;
      } else {
        auto ty = ParseType(t);
        ls >> p.name;
        if (!ty) throw bad(fmt::format("unknown property type '{}'", t));
        p.type = *ty;
      }
      if (p.name.empty()) throw bad("property without a name");
      elements.back().properties.push_back(std::move(p));
    } else {
      throw bad(fmt::format("unknown keyword '{}'", key));
    }
  }
  if (!ended) throw InputError(name, "PLY header has no end_header");
  if (!format) throw InputError(name, "PLY header has no format line");
  Reader reader(content.substr(std::min(pos, content.size())), *format, name);

  TriangleMesh mesh;
  bool seen_vertex = false;
  for (const Element& e : elements) {
    // Each element needs at least one byte (binary) or one character (ASCII): reject
    // absurd counts before allocating anything.
    std::size_t min_bytes = 0;
    for (const auto& p : e.properties) min_bytes += p.is_list ? TypeSize(p.count_type) : TypeSize(p.type);
    if (*format == Format::kAscii) min_bytes = e.properties.size();  // at least one char per value
    if (e.properties.empty() && e.count > 0) {  // items of no bytes: a huge count would only loop or allocate
      throw InputError(name, fmt::format("element '{}' claims {} items but has no properties", e.name, e.count));
    }
    if (min_bytes > 0 && e.count > reader.remaining() / min_bytes) {
      throw InputError(name, fmt::format("element '{}' claims {} items but the file is too short", e.name, e.count));
    }
    if (e.name == "vertex" && !seen_vertex) {
      seen_vertex = true;
      int ix = -1, iy = -1, iz = -1, inx = -1, iny = -1, inz = -1, ir = -1, ig = -1, ib = -1;
      for (int k = 0; k < static_cast<int>(e.properties.size()); ++k) {
        const auto& n = e.properties[k].name;
        if (e.properties[k].is_list) continue;
        if (n == "x") ix = k;
        else if (n == "y") iy = k;
        else if (n == "z") iz = k;
        else if (n == "nx") inx = k;
        else if (n == "ny") iny = k;
        else if (n == "nz") inz = k;
        else if (n == "red" || n == "diffuse_red" || n == "r") ir = k;
        else if (n == "green" || n == "diffuse_green" || n == "g") ig = k;
        else if (n == "blue" || n == "diffuse_blue" || n == "b") ib = k;
      }
      if (ix < 0 || iy < 0 || iz < 0) throw InputError(name, "vertex element lacks x, y or z");
      const bool has_n = inx >= 0 && iny >= 0 && inz >= 0;
      const bool has_c = ir >= 0 && ig >= 0 && ib >= 0;
      // Float colours are in [0, 1]; integer colours are 8-bit unless stored wider.
      auto color_scale = [&](int k) {
        const Type t = e.properties[k].type;
        if (IsFloat(t)) return 255.0;
        if (t == Type::kUInt16 || t == Type::kInt16) return 255.0 / 65535.0;
        return 1.0;
      };
      const double sr = has_c ? color_scale(ir) : 1, sg = has_c ? color_scale(ig) : 1, sb = has_c ? color_scale(ib) : 1;
      mesh.vertices.resize(e.count);
      if (has_n) mesh.normals.resize(e.count);
      if (has_c) mesh.colors.resize(e.count);
      std::vector<double> values(e.properties.size());
      for (std::uint64_t i = 0; i < e.count; ++i) {
        for (std::size_t k = 0; k < e.properties.size(); ++k) {
          const auto& p = e.properties[k];
          if (p.is_list) {
            const double n = reader.Read(p.count_type);
            if (n < 0) reader.Fail("negative list length");
            for (double j = 0; j < n; ++j) reader.Read(p.type);
          } else {
            values[k] = reader.Read(p.type);
          }
        }
        mesh.vertices[i] = Eigen::Vector3f(values[ix], values[iy], values[iz]);
        if (!mesh.vertices[i].allFinite()) {
          throw InputError(name, fmt::format("vertex {} has a non-finite coordinate", i));
        }
        if (has_n) mesh.normals[i] = Eigen::Vector3f(values[inx], values[iny], values[inz]);
        if (has_c) {
          auto c8 = [](double v) { return static_cast<std::uint8_t>(std::clamp(std::lround(v), 0l, 255l)); };
          mesh.colors[i] = {c8(values[ir] * sr), c8(values[ig] * sg), c8(values[ib] * sb)};
        }
      }
    } else if (e.name == "face") {
      int iv = -1, itc = -1;
      for (int k = 0; k < static_cast<int>(e.properties.size()); ++k) {
        const auto& p = e.properties[k];
        if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) iv = k;
        if (p.is_list && p.name == "texcoord") itc = k;
      }
      if (iv < 0) throw InputError(name, "face element lacks a vertex_indices list");
      if (IsFloat(e.properties[iv].type)) throw InputError(name, "face indices must be integers");
      if (tex && itc >= 0) tex->has_texcoords = true;
      mesh.triangles.reserve(std::min<std::uint64_t>(e.count, 1u << 26));
      std::vector<std::uint32_t> poly;
      std::vector<float> tc;
      for (std::uint64_t i = 0; i < e.count; ++i) {
        tc.clear();
        for (int k = 0; k < static_cast<int>(e.properties.size()); ++k) {
          const auto& p = e.properties[k];
          if (!p.is_list) {
            reader.Read(p.type);
            continue;
          }
          const double n = reader.Read(p.count_type);
          if (n < 0 || n > 1e6) reader.Fail(fmt::format("face {} has an invalid vertex count", i));
          if (k == iv) poly.clear();
          for (int j = 0; j < static_cast<int>(n); ++j) {
            const double v = reader.Read(p.type);
            if (k == iv) {
              if (v < 0 || v >= static_cast<double>(mesh.vertices.size())) {
                reader.Fail(fmt::format("face {} uses vertex {} of {}", i, v, mesh.vertices.size()));
              }
              poly.push_back(static_cast<std::uint32_t>(v));
            } else if (k == itc) {
              tc.push_back(static_cast<float>(v));
            }
          }
        }
        if (poly.size() < 3) reader.Fail(fmt::format("face {} has fewer than 3 vertices", i));
        const bool with_tc = tex && itc >= 0;
        if (with_tc && tc.size() != 2 * poly.size()) {
          reader.Fail(fmt::format("face {} has {} texcoord values for {} vertices", i, tc.size(), poly.size()));
        }
        for (std::size_t j = 1; j + 1 < poly.size(); ++j) {
          mesh.triangles.push_back({poly[0], poly[j], poly[j + 1]});
          if (with_tc) {
            tex->texcoords.push_back({tc[0], tc[1], tc[2 * j], tc[2 * j + 1], tc[2 * j + 2], tc[2 * j + 3]});
          }
        }
      }
    } else {
      for (std::uint64_t i = 0; i < e.count; ++i) {
        for (const auto& p : e.properties) {
          if (p.is_list) {
            const double n = reader.Read(p.count_type);
            if (n < 0) reader.Fail("negative list length");
            for (double j = 0; j < n; ++j) reader.Read(p.type);
          } else {
            reader.Read(p.type);
          }
        }
      }
    }
  }
  if (!seen_vertex) throw InputError(name, "PLY file has no vertex element");
  // Data after the last element means the header claims fewer items than the file holds
  // (or declares the wrong properties): refuse it rather than silently drop the rest. A
  // binary file may end with a line break; ASCII data may end with any white space.
  const std::string_view rest = reader.rest();
  const bool blank = std::all_of(rest.begin(), rest.end(), [](char c) { return std::isspace(static_cast<unsigned char>(c)); });
  if (!blank || (*format != Format::kAscii && rest.size() > 2)) {
    std::string counts;
    for (const Element& e : elements) counts += fmt::format("{}{} {}", counts.empty() ? "" : ", ", e.count, e.name);
    throw InputError(name, fmt::format("{} bytes of data after the {} the header declares (does it claim too few items?)",
                                       rest.size(), counts));
  }
  return mesh;
}

}  // namespace

TriangleMesh ReadPlyMesh(const fs::path& path) {
  const std::string content = ReadFile(path);
  return ParsePly(content, path.string());
}

PointCloud ReadPly(const fs::path& path) {
  return VerticesAsCloud(ReadPlyMesh(path));
}

void WritePly(const fs::path& path, const TexturedMesh& mesh, bool binary) {
  mesh.Check(path.string());
  std::vector<std::uint32_t> first;
  const std::vector<std::uint32_t> merged = mesh.MergedVertexIndex(&first);
  const TriangleMesh& m = mesh.mesh;
  std::vector<Eigen::Vector3f> points(first.size()), normals(m.normals.empty() ? 0 : first.size());
  std::vector<Rgb> colors(m.colors.empty() ? 0 : first.size());
  for (std::size_t i = 0; i < first.size(); ++i) {
    points[i] = m.vertices[first[i]];
    if (!normals.empty()) normals[i] = m.normals[first[i]];
    if (!colors.empty()) colors[i] = m.colors[first[i]];
  }
  std::vector<std::array<std::uint32_t, 3>> triangles(m.triangles.size());
  std::vector<std::array<float, 6>> texcoords(m.triangles.size());
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = m.triangles[t][k];
      triangles[t][k] = merged[v];
      texcoords[t][2 * k] = mesh.uvs[v].x();
      texcoords[t][2 * k + 1] = 1.0f - mesh.uvs[v].y();  // glTF (v down) -> MeshLab (v up)
    }
  }
  const fs::path image = AtlasImagePath(path);
  WriteFileAtomically(image, [&] {
    const std::vector<std::uint8_t> png = EncodeAtlasPng(mesh.atlas);
    return std::string(png.begin(), png.end());
  }());
  WritePlyImpl(path, points, colors, normals, &triangles, binary, &texcoords, image.filename().string());
}

TexturedMesh ReadPlyTexturedMesh(const fs::path& path) {
  return ParsePlyTexturedMesh(ReadFile(path), path.string(), path.parent_path());
}

TexturedMesh ParsePlyTexturedMesh(std::string_view content, const std::string& name, const fs::path& base_dir) {
  PlyTexture tex;
  TriangleMesh mesh = ParsePlyImpl(content, name, &tex);
  TexturedMesh out;
  if (!tex.has_texcoords || tex.file.empty()) {
    out.mesh = std::move(mesh);
    return out;
  }
  // One vertex per (file vertex, UV) pair, in order of first use.
  TriangleMesh& m = out.mesh;
  std::vector<int> head(mesh.vertices.size(), -1);
  struct Node {
    Eigen::Vector2f uv;
    std::uint32_t vertex;
    int next;
  };
  std::vector<Node> nodes;
  m.triangles.resize(mesh.triangles.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (int k = 0; k < 3; ++k) {
      const std::uint32_t v = mesh.triangles[t][k];
      const Eigen::Vector2f uv(tex.texcoords[t][2 * k], 1.0f - tex.texcoords[t][2 * k + 1]);
      int node = head[v];
      while (node >= 0 && nodes[node].uv != uv) node = nodes[node].next;
      if (node < 0) {
        nodes.push_back({uv, static_cast<std::uint32_t>(m.vertices.size()), head[v]});
        node = head[v] = static_cast<int>(nodes.size()) - 1;
        m.vertices.push_back(mesh.vertices[v]);
        if (!mesh.normals.empty()) m.normals.push_back(mesh.normals[v]);
        if (!mesh.colors.empty()) m.colors.push_back(mesh.colors[v]);
        out.uvs.push_back(uv);
        out.source_vertices.push_back(v);
      }
      m.triangles[t][k] = nodes[node].vertex;
    }
  }
  out.atlas = ReadImage(base_dir / tex.file, 1 /* cv::IMREAD_COLOR */);
  return out;
}

}  // namespace vitrine::cloud
