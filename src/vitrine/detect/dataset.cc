#include "vitrine/detect/dataset.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <boost/property_tree/ptree.hpp>
#include <boost/property_tree/xml_parser.hpp>
#include <cmath>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/detect/classes.h"

namespace vitrine::detect {

namespace pt = boost::property_tree;
using eval::CocoAnnotation;
using eval::CocoCategory;
using eval::CocoDataset;
using eval::CocoImage;

namespace {

// COCO ids when every name is a COCO class, else 1..n.
std::vector<CocoCategory> CategoriesFor(const std::vector<std::string>& names) {
  std::vector<CocoCategory> cats;
  bool all_coco = !names.empty();
  for (const auto& n : names) all_coco = all_coco && FindCocoCategory(n) != nullptr;
  for (size_t i = 0; i < names.size(); ++i) {
    if (all_coco) {
      const CocoCategory* c = FindCocoCategory(names[i]);
      cats.push_back(*c);
    } else {
      cats.push_back({static_cast<int>(i) + 1, names[i], ""});
    }
  }
  return cats;
}

double ParseDouble(const std::string& s, const std::string& file, const std::string& where) {
  try {
    size_t used = 0;
    double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    throw InputError(file, fmt::format("{}: \"{}\" is not a number", where, s));
  }
}

int64_t ParseInt(const std::string& s, const std::string& file, const std::string& where) {
  double v = ParseDouble(s, file, where);
  if (std::floor(v) != v) throw InputError(file, fmt::format("{}: \"{}\" is not an integer", where, s));
  // Beyond 2^53 a double no longer holds every integer (and past 2^63 the cast is undefined).
  if (std::abs(v) > 9007199254740992.0) throw InputError(file, fmt::format("{}: {} is out of range", where, s));
  return static_cast<int64_t>(v);
}

bool IsImageFile(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".bmp" || ext == ".tif" || ext == ".tiff" ||
         ext == ".webp";
}

void SortCategories(std::vector<CocoCategory>& cats) {
  std::sort(cats.begin(), cats.end(), [](const auto& a, const auto& b) { return a.id < b.id; });
}

}  // namespace

DatasetFormat ParseDatasetFormat(const std::string& name) {
  if (name == "coco") return DatasetFormat::kCoco;
  if (name == "yolo") return DatasetFormat::kYolo;
  if (name == "cvat") return DatasetFormat::kCvat;
  throw OptionsError(fmt::format("unknown dataset format \"{}\" (coco, yolo, cvat)", name));
}

DatasetFormat GuessDatasetFormat(const fs::path& path) {
  if (path.extension() == ".json") return DatasetFormat::kCoco;
  if (path.extension() == ".xml") return DatasetFormat::kCvat;
  if (fs::is_directory(path) || path.extension().empty()) return DatasetFormat::kYolo;
  throw OptionsError(fmt::format("{}: cannot tell the format (give --from/--to)", path.string()));
}

// ---------------------------------------------------------------- CVAT XML

CocoDataset ReadCvatXml(const fs::path& path) { return ParseCvatXml(ReadFile(path), path.string()); }

CocoDataset ParseCvatXml(const std::string& text, const std::string& file) {
  pt::ptree tree;
  try {
    std::istringstream in(text);
    pt::read_xml(in, tree);
  } catch (const pt::xml_parser_error& e) {
    throw InputError(file, fmt::format("not valid XML (line {}: {})", e.line(), e.message()));
  }
  auto root = tree.get_child_optional("annotations");
  if (!root) throw InputError(file, "no <annotations> root: not a CVAT for images XML");
  if (auto v = root->get_optional<std::string>("version"); v && *v != "1.1")
    spdlog::warn("{}: CVAT version {} (reading as 1.1)", file, *v);

  // Labels: declared ones (task or project) first, then any used by boxes.
  std::vector<std::string> labels;
  auto add_label = [&](const std::string& l) {
    if (std::find(labels.begin(), labels.end(), l) == labels.end()) labels.push_back(l);
  };
  for (const char* where : {"meta.task.labels", "meta.project.labels", "meta.job.labels"})
    if (auto ls = root->get_child_optional(where))
      for (const auto& [tag, node] : *ls)
        if (tag == "label") add_label(node.get<std::string>("name", ""));
  struct RawBox {
    size_t image;
    std::string label;
    std::array<double, 4> box;
  };
  std::vector<RawBox> boxes;
  CocoDataset ds;
  std::set<int64_t> ids;
  std::map<std::string, int> skipped;
  int image_index = 0;
  for (const auto& [tag, node] : *root) {
    if (tag != "image") continue;
    const std::string where = fmt::format("<image> #{}", image_index++);
    auto attr = [&](const pt::ptree& n, const char* key, const std::string& w) {
      auto v = n.get_optional<std::string>(std::string("<xmlattr>.") + key);
      if (!v) throw InputError(file, fmt::format("{} has no {} attribute", w, key));
      return *v;
    };
    CocoImage im;
    im.id = ParseInt(attr(node, "id", where), file, where + " id");
    im.file_name = attr(node, "name", where);
    const int64_t width = ParseInt(attr(node, "width", where), file, where + " width");
    const int64_t height = ParseInt(attr(node, "height", where), file, where + " height");
    if (width <= 0 || height <= 0 || width > std::numeric_limits<int>::max() || height > std::numeric_limits<int>::max())
      throw InputError(file, fmt::format("{} ({}): bad size {}x{}", where, im.file_name, width, height));
    im.width = static_cast<int>(width);
    im.height = static_cast<int>(height);
    if (!ids.insert(im.id).second) throw InputError(file, fmt::format("{}: duplicate image id {}", where, im.id));
    int box_index = 0;
    for (const auto& [shape, sn] : node) {
      if (shape == "<xmlattr>") continue;
      if (shape != "box") {
        skipped[shape]++;
        continue;
      }
      const std::string bw = fmt::format("{} ({}) <box> #{}", where, im.file_name, box_index++);
      double xtl = ParseDouble(attr(sn, "xtl", bw), file, bw), ytl = ParseDouble(attr(sn, "ytl", bw), file, bw);
      double xbr = ParseDouble(attr(sn, "xbr", bw), file, bw), ybr = ParseDouble(attr(sn, "ybr", bw), file, bw);
      if (xbr < xtl || ybr < ytl) throw InputError(file, bw + ": xbr/ybr before xtl/ytl");
      std::string label = attr(sn, "label", bw);
      add_label(label);
      boxes.push_back({ds.images.size(), label, {xtl, ytl, xbr - xtl, ybr - ytl}});
    }
    ds.images.push_back(im);
  }
  for (const auto& [shape, n] : skipped) spdlog::warn("{}: skipped {} <{}> shape(s) (only boxes are read)", file, n, shape);
  ds.categories = CategoriesFor(labels);
  std::map<std::string, int> label_id;
  for (size_t i = 0; i < labels.size(); ++i) label_id[labels[i]] = ds.categories[i].id;
  SortCategories(ds.categories);
  int64_t next = 1;
  for (const auto& b : boxes) {
    CocoAnnotation a;
    a.id = next++;
    a.image_id = ds.images[b.image].id;
    a.category_id = label_id[b.label];
    a.bbox = b.box;
    a.area = b.box[2] * b.box[3];
    ds.annotations.push_back(a);
  }
  return ds;
}

void WriteCvatXml(const fs::path& path, const CocoDataset& ds) {
  pt::ptree root;
  pt::ptree& ann = root.add("annotations", "");
  ann.add("version", "1.1");
  pt::ptree& labels = ann.add("meta.task.labels", "");
  for (const auto& c : ds.categories) {
    pt::ptree& l = labels.add("label", "");
    l.add("name", c.name);
    l.add("type", "rectangle");
    l.add("attributes", "");
  }
  std::map<int64_t, std::vector<const CocoAnnotation*>> by_image;
  for (const auto& a : ds.annotations) by_image[a.image_id].push_back(&a);
  for (const auto& im : ds.images) {
    pt::ptree& node = ann.add("image", "");
    node.put("<xmlattr>.id", im.id);
    node.put("<xmlattr>.name", im.file_name);
    node.put("<xmlattr>.width", im.width);
    node.put("<xmlattr>.height", im.height);
    for (const CocoAnnotation* a : by_image[im.id]) {
      const CocoCategory* c = ds.FindCategory(a->category_id);
      if (!c) throw InputError("dataset", fmt::format("annotation {} has unknown category {}", a->id, a->category_id));
      if (a->iscrowd) spdlog::warn("annotation {}: crowd region written as a plain CVAT box", a->id);
      pt::ptree& b = node.add("box", "");
      b.put("<xmlattr>.label", c->name);
      b.put("<xmlattr>.occluded", 0);
      b.put("<xmlattr>.source", "manual");
      b.put("<xmlattr>.xtl", fmt::format("{:.2f}", a->bbox[0]));
      b.put("<xmlattr>.ytl", fmt::format("{:.2f}", a->bbox[1]));
      b.put("<xmlattr>.xbr", fmt::format("{:.2f}", a->bbox[0] + a->bbox[2]));
      b.put("<xmlattr>.ybr", fmt::format("{:.2f}", a->bbox[1] + a->bbox[3]));
      b.put("<xmlattr>.z_order", 0);
    }
  }
  std::ostringstream out;
  pt::write_xml(out, root, pt::xml_writer_make_settings<std::string>(' ', 2));
  WriteFileAtomically(path, out.str());
}

// ---------------------------------------------------------------- YOLO txt

std::vector<std::string> ParseYoloClassNames(const std::string& text, const std::string& name) {
  std::vector<std::string> class_names;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) class_names.push_back(line);
  }
  if (class_names.empty()) throw InputError(name, "no class names");
  return class_names;
}

std::vector<CocoAnnotation> ParseYoloLabels(const std::string& text, const std::string& name, const CocoImage& image,
                                            const std::vector<int>& category_ids, const std::string& names_file) {
  std::vector<CocoAnnotation> out;
  std::istringstream in(text);
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    std::istringstream ls(line);
    std::vector<std::string> tok;
    for (std::string t; ls >> t;) tok.push_back(t);
    if (tok.empty()) continue;
    const std::string where = fmt::format("line {}", line_no);
    if (tok.size() != 5 && tok.size() != 6)
      throw InputError(name, fmt::format("{}: expected \"class cx cy w h\", got {} fields", where, tok.size()));
    int64_t cls = ParseInt(tok[0], name, where + " class");
    if (cls < 0 || cls >= static_cast<int64_t>(category_ids.size()))
      throw InputError(name, fmt::format("{}: class {} not in {} ({} names)", where, cls, names_file, category_ids.size()));
    double v[4];
    for (int k = 0; k < 4; ++k) {
      v[k] = ParseDouble(tok[k + 1], name, where);
      if (v[k] < -1e-3 || v[k] > 1 + 1e-3)
        throw InputError(name, fmt::format("{}: {} is outside [0, 1] (YOLO boxes are normalised)", where, tok[k + 1]));
    }
    CocoAnnotation a;
    a.image_id = image.id;
    a.category_id = category_ids[cls];
    a.bbox = {(v[0] - v[2] / 2) * image.width, (v[1] - v[3] / 2) * image.height, v[2] * image.width, v[3] * image.height};
    a.area = a.bbox[2] * a.bbox[3];
    if (tok.size() == 6) a.score = ParseDouble(tok[5], name, where + " score");
    out.push_back(a);
  }
  return out;
}

CocoDataset ReadYoloDataset(const fs::path& labels_dir, const fs::path& images_dir_in, const fs::path& names_in) {
  if (!fs::is_directory(labels_dir)) throw InputError(labels_dir.string(), "not a directory of YOLO label files");
  const fs::path images_dir = images_dir_in.empty() ? labels_dir : images_dir_in;
  if (!fs::is_directory(images_dir)) throw InputError(images_dir.string(), "not a directory of images");
  fs::path names = names_in;
  if (names.empty())
    for (const char* n : {"classes.txt", "obj.names", "classes.names"})
      if (fs::exists(labels_dir / n)) names = labels_dir / n;
  if (names.empty()) throw InputError(labels_dir.string(), "no classes.txt or obj.names (class names) found");
  const std::vector<std::string> class_names = ParseYoloClassNames(ReadFile(names), names.string());
  CocoDataset ds;
  ds.categories = CategoriesFor(class_names);
  std::vector<int> index_to_id;
  for (const auto& c : ds.categories) index_to_id.push_back(c.id);
  SortCategories(ds.categories);

  std::vector<fs::path> images;
  for (const auto& e : fs::directory_iterator(images_dir))
    if (e.is_regular_file() && IsImageFile(e.path())) images.push_back(e.path());
  std::sort(images.begin(), images.end(), [](const fs::path& a, const fs::path& b) {
    return NaturalLess(a.filename().string(), b.filename().string());
  });
  std::set<std::string> stems;
  for (const auto& p : images) stems.insert(p.stem().string());
  for (const auto& e : fs::directory_iterator(labels_dir)) {
    const fs::path& p = e.path();
    if (p.extension() != ".txt" || p == names || p.filename() == "classes.txt") continue;
    if (!stems.count(p.stem().string()))
      throw InputError(p.string(), fmt::format("no image with this name in {}", images_dir.string()));
  }
  bool numeric = !images.empty();
  for (const auto& p : images) {
    const std::string s = p.stem().string();
    numeric = numeric && !s.empty() && s.size() < 18 && std::all_of(s.begin(), s.end(), ::isdigit);
  }
  std::set<int64_t> used_ids;
  int64_t next_ann = 1;
  for (size_t i = 0; i < images.size(); ++i) {
    CocoImage im;
    im.id = numeric ? std::stoll(images[i].stem().string()) : static_cast<int64_t>(i) + 1;
    if (!used_ids.insert(im.id).second) throw InputError(images[i].string(), "two images with the same id");
    im.file_name = images[i].filename().string();
    const cv::Mat img = ReadImage(images[i], cv::IMREAD_UNCHANGED);  // for its size; names a corrupt file
    im.width = img.cols;
    im.height = img.rows;
    const fs::path label_file = labels_dir / (images[i].stem().string() + ".txt");
    if (fs::exists(label_file)) {
      for (CocoAnnotation& a : ParseYoloLabels(ReadFile(label_file), label_file.string(), im, index_to_id, names.filename().string())) {
        a.id = next_ann++;
        ds.annotations.push_back(std::move(a));
      }
    }
    ds.images.push_back(im);
  }
  return ds;
}

void WriteYoloDataset(const fs::path& labels_dir, const CocoDataset& ds) {
  EnsureDirectory(labels_dir);
  std::vector<CocoCategory> cats = ds.categories;
  SortCategories(cats);
  std::map<int, int> id_to_index;
  std::string names;
  for (size_t i = 0; i < cats.size(); ++i) {
    id_to_index[cats[i].id] = static_cast<int>(i);
    names += cats[i].name + "\n";
  }
  std::map<int64_t, std::vector<const CocoAnnotation*>> by_image;
  for (const auto& a : ds.annotations) by_image[a.image_id].push_back(&a);
  int crowd = 0;
  std::set<std::string> stems;
  for (const auto& im : ds.images) {
    if (im.width <= 0 || im.height <= 0)
      throw InputError(im.file_name, "image size unknown: YOLO boxes need it to normalise");
    const std::string stem = fs::path(im.file_name).stem().string();
    if (!stems.insert(stem).second) throw InputError(im.file_name, "two images with the same file stem");
    std::string text;
    for (const CocoAnnotation* a : by_image[im.id]) {
      if (a->iscrowd) {
        ++crowd;
        continue;
      }
      auto it = id_to_index.find(a->category_id);
      if (it == id_to_index.end())
        throw InputError(im.file_name, fmt::format("annotation {} has unknown category {}", a->id, a->category_id));
      text += fmt::format("{} {:.6f} {:.6f} {:.6f} {:.6f}\n", it->second, (a->bbox[0] + a->bbox[2] / 2) / im.width,
                          (a->bbox[1] + a->bbox[3] / 2) / im.height, a->bbox[2] / im.width, a->bbox[3] / im.height);
    }
    WriteFileAtomically(labels_dir / (stem + ".txt"), text);
  }
  WriteFileAtomically(labels_dir / "classes.txt", names);
  if (crowd) spdlog::warn("{}: skipped {} crowd annotation(s) (YOLO has no crowd flag)", labels_dir.string(), crowd);
}

CocoDataset ReadDataset(const fs::path& path, DatasetFormat f, const fs::path& images_dir) {
  switch (f) {
    case DatasetFormat::kCoco: return eval::ReadCocoDataset(path);
    case DatasetFormat::kYolo: return ReadYoloDataset(path, images_dir);
    case DatasetFormat::kCvat: return ReadCvatXml(path);
  }
  return {};
}

void WriteDataset(const fs::path& path, DatasetFormat f, const CocoDataset& ds) {
  switch (f) {
    case DatasetFormat::kCoco: eval::WriteCocoDataset(path, ds); break;
    case DatasetFormat::kYolo: WriteYoloDataset(path, ds); break;
    case DatasetFormat::kCvat: WriteCvatXml(path, ds); break;
  }
}

// ---------------------------------------------------------------- filter

CocoDataset FilterDataset(const CocoDataset& ds, const FilterOptions& opt) {
  std::set<int> keep(opt.category_ids.begin(), opt.category_ids.end());
  CocoDataset out;
  out.info_json = ds.info_json;
  out.licenses_json = ds.licenses_json;
  std::map<int, int> remap;
  for (const auto& c : ds.categories)
    if (keep.count(c.id)) {
      CocoCategory k = c;
      if (opt.remap_ids) k.id = static_cast<int>(out.categories.size()) + 1;
      remap[c.id] = k.id;
      out.categories.push_back(k);
    }
  for (int id : keep)
    if (!remap.count(id)) throw OptionsError(fmt::format("category {} is not in the dataset", id));
  std::set<int64_t> used;
  for (const auto& a : ds.annotations)
    if (keep.count(a.category_id)) {
      CocoAnnotation k = a;
      k.category_id = remap[a.category_id];
      out.annotations.push_back(k);
      used.insert(a.image_id);
    }
  for (const auto& im : ds.images)
    if (!opt.drop_empty_images || used.count(im.id)) out.images.push_back(im);
  return out;
}

std::vector<int> ParseClassList(const std::string& spec, const CocoDataset* ds) {
  if (spec == "all" || spec.empty()) return {};
  if (spec == "interest") return DefaultClassConfig().CategoryIds();
  std::vector<int> ids;
  std::stringstream in(spec);
  for (std::string item; std::getline(in, item, ',');) {
    while (!item.empty() && item.front() == ' ') item.erase(item.begin());
    while (!item.empty() && item.back() == ' ') item.pop_back();
    if (item.empty()) continue;
    const CocoCategory* c = nullptr;
    if (std::all_of(item.begin(), item.end(), ::isdigit)) {
      int id = std::stoi(item);
      const auto& list = ds ? ds->categories : eval::Coco80Categories();
      for (const auto& k : list)
        if (k.id == id) c = &k;
    } else if (ds) {
      c = ds->FindCategory(item);
      if (!c)
        if (const CocoCategory* coco = FindCocoCategory(item)) c = ds->FindCategory(coco->name);
    } else {
      c = FindCocoCategory(item);
    }
    if (!c) throw OptionsError(fmt::format("unknown class \"{}\"", item));
    ids.push_back(c->id);
  }
  if (ids.empty()) throw OptionsError(fmt::format("empty class list \"{}\"", spec));
  return ids;
}

}  // namespace vitrine::detect
