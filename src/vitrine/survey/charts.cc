#include "vitrine/survey/charts.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"

namespace vitrine::survey {

namespace {

struct Rgb {
  int r, g, b;
};

// ColorBrewer RdYlGn, interpolated to any number of scores.
Rgb ScoreColor(int index, int count) {
  static const Rgb kStops[] = {{215, 25, 28}, {253, 174, 97}, {255, 255, 191}, {166, 217, 106}, {26, 150, 65}};
  const double t = count <= 1 ? 1.0 : static_cast<double>(index) / (count - 1);
  const double x = t * 4.0;
  const int i = std::min(3, static_cast<int>(x));
  const double f = x - i;
  auto mix = [&](int a, int b) { return static_cast<int>(std::lround(a + (b - a) * f)); };
  return {mix(kStops[i].r, kStops[i + 1].r), mix(kStops[i].g, kStops[i + 1].g), mix(kStops[i].b, kStops[i + 1].b)};
}

// 1, 2, 5 x 10^n step giving about `ticks` intervals up to at least `max_value`.
double NiceStep(double max_value, int ticks) {
  const double raw = std::max(max_value, 1e-9) / ticks;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) return m * mag;
  return 10 * mag;
}

// Geometry shared by both renderers.
struct Layout {
  int width = 0, height = 0;
  int plot_x0 = 0, plot_x1 = 0, plot_y0 = 0, plot_y1 = 0;  // y0 top, y1 bottom (axis)
  int cluster_w = 0, bar_w = 0, cluster_pad = 0;
  double y_max = 1, y_step = 1;
  int legend_y = 0;
  double Value(const DistributionChart& c, int item, int score) const {
    if (!c.percent) return c.counts[item][score];
    int total = 0;
    for (int v : c.counts[item]) total += v;
    return total > 0 ? 100.0 * c.counts[item][score] / total : 0.0;
  }
  int Y(double v) const { return plot_y1 - static_cast<int>(std::lround((plot_y1 - plot_y0) * v / y_max)); }
  int BarX(int item, int score) const { return plot_x0 + item * cluster_w + cluster_pad + score * bar_w; }
};

Layout MakeLayout(const DistributionChart& c) {
  Layout L;
  const int scores = static_cast<int>(c.legend.size());
  const int items = static_cast<int>(c.items.size());
  L.bar_w = std::clamp(110 / std::max(1, scores), 6, 22);
  L.cluster_pad = std::max(8, L.bar_w);
  L.cluster_w = scores * L.bar_w + 2 * L.cluster_pad;
  L.plot_x0 = 78;
  L.width = std::max(640, L.plot_x0 + items * L.cluster_w + 24);
  // Spread the clusters over the width when there are few items.
  L.cluster_w = (L.width - 24 - L.plot_x0) / std::max(1, items);
  L.cluster_pad = (L.cluster_w - scores * L.bar_w) / 2;
  L.plot_x1 = L.plot_x0 + items * L.cluster_w;
  L.height = std::max(300, c.height);
  L.plot_y0 = 58;
  L.legend_y = L.height - 16;
  L.plot_y1 = L.height - 104;
  double max_v = 0;
  for (int i = 0; i < items; ++i)
    for (int s = 0; s < scores; ++s) max_v = std::max(max_v, L.Value(c, i, s));
  if (c.percent) {
    L.y_step = NiceStep(std::max(max_v, 10.0), 5);
  } else {
    L.y_step = std::max(1.0, NiceStep(std::max(max_v, 1.0), 5));
  }
  L.y_max = std::ceil(std::max(max_v, 1e-9) / L.y_step) * L.y_step;
  if (L.y_max < max_v * 1.08) L.y_max += L.y_step;  // head room for the count labels
  return L;
}

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += ch;
    }
  }
  return out;
}

std::string Ascii(const std::string& s) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = s[i];
    if (c < 0x80) {
      out += static_cast<char>(c);
    } else if ((c & 0xC0) != 0x80) {
      out += '?';  // Hershey fonts are ASCII only; one '?' per non-ASCII character
    }
  }
  return out;
}

std::string TickLabel(double v, bool percent) {
  const std::string num = std::abs(v - std::round(v)) < 1e-9 ? fmt::format("{:.0f}", v) : fmt::format("{:.1f}", v);
  return percent ? num + "%" : num;
}

std::string ValueLabel(double v, bool percent) { return percent ? fmt::format("{:.0f}", v) : fmt::format("{:.0f}", v); }

const char* YLabel(bool percent) { return percent ? "Share of answers (%)" : "Respondents"; }

}  // namespace

void ChartOptions::Check() const {
  ProblemList p("chart options");
  p.Require(height >= 300 && height <= 4000, "height must be within 300..4000 pixels");
  p.ThrowIfAny();
}

std::string Slug(const std::string& name) {
  std::string s;
  for (unsigned char c : name) {
    if (std::isalnum(c) && c < 0x80) {
      s += static_cast<char>(std::tolower(c));
    } else if (!s.empty() && s.back() != '_') {
      s += '_';
    }
  }
  while (!s.empty() && s.back() == '_') s.pop_back();
  return s.empty() ? "group" : s;
}

std::vector<DistributionChart> MakeDistributionCharts(const SurveyReport& rep, const ChartOptions& options) {
  options.Check();
  std::vector<DistributionChart> charts;
  std::vector<std::string> legend;
  for (int s = rep.scale.min; s <= rep.scale.max; ++s) {
    const std::string& label = rep.score_labels[s - rep.scale.min];
    legend.push_back(label.empty() ? std::to_string(s) : fmt::format("{} {}", s, label));
  }
  auto make = [&](const std::string& title, const std::vector<std::string>& columns) {
    DistributionChart c;
    c.legend = legend;
    c.percent = options.percent;
    c.height = options.height;
    int n = 0;
    for (const auto& col : columns) {
      const auto it = std::find_if(rep.items.begin(), rep.items.end(), [&](const ItemStats& i) { return i.column == col; });
      if (it == rep.items.end()) continue;
      c.items.push_back(it->column);
      c.questions.push_back(it->text);
      c.mos.push_back(it->mean);
      c.counts.push_back(it->counts);
      n = std::max(n, it->n);
    }
    c.title = fmt::format("{}: score distribution per item (n = {})", title, n);
    charts.push_back(std::move(c));
  };
  for (const auto& g : rep.groups) make(g.name, g.items);
  make("All items", rep.overall.items);
  return charts;
}

std::string RenderChartSvg(const DistributionChart& c) {
  const Layout L = MakeLayout(c);
  const int scores = static_cast<int>(c.legend.size());
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
      "font-family=\"Helvetica, Arial, sans-serif\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
      L.width, L.height);
  s += fmt::format("<text x=\"{}\" y=\"30\" font-size=\"17\" font-weight=\"bold\" text-anchor=\"middle\">{}</text>\n",
                   L.width / 2, XmlEscape(c.title));
  // Grid and y ticks.
  for (double v = 0; v <= L.y_max + 1e-9; v += L.y_step) {
    const int y = L.Y(v);
    s += fmt::format("<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"{}\" stroke-width=\"1\"/>\n", L.plot_x0, y,
                     L.plot_x1, y, v == 0 ? "#000" : "#e0e0e0");
    s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"12\" text-anchor=\"end\">{}</text>\n", L.plot_x0 - 6, y + 4,
                     TickLabel(v, c.percent));
  }
  s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"#000\"/>\n", L.plot_x0, L.plot_y0,
                   L.plot_y1);
  s += fmt::format(
      "<text x=\"20\" y=\"{0}\" font-size=\"13\" text-anchor=\"middle\" transform=\"rotate(-90 20 {0})\">{1}</text>\n",
      (L.plot_y0 + L.plot_y1) / 2, YLabel(c.percent));
  // Bars.
  for (std::size_t i = 0; i < c.items.size(); ++i) {
    s += fmt::format("<g><title>{}{}{}</title>\n", XmlEscape(c.items[i]), c.questions[i].empty() ? "" : ": ",
                     XmlEscape(c.questions[i]));
    for (int sc = 0; sc < scores; ++sc) {
      const double v = L.Value(c, static_cast<int>(i), sc);
      const int x = L.BarX(static_cast<int>(i), sc), y = L.Y(v);
      const Rgb col = ScoreColor(sc, scores);
      s += fmt::format(
          "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"rgb({},{},{})\" stroke=\"#555\" "
          "stroke-width=\"0.6\"><title>{}: {} {}</title></rect>\n",
          x, y, L.bar_w - 1, L.plot_y1 - y, col.r, col.g, col.b, XmlEscape(c.items[i]), XmlEscape(c.legend[sc]),
          c.percent ? fmt::format("{:.1f}%", v)
                    : fmt::format("{} respondent{}", c.counts[i][sc], c.counts[i][sc] == 1 ? "" : "s"));
      if (v > 0 && L.bar_w >= 12) {
        s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"10\" text-anchor=\"middle\">{}</text>\n",
                         x + (L.bar_w - 1) / 2.0, y - 3, ValueLabel(v, c.percent));
      }
    }
    const int cx = L.plot_x0 + static_cast<int>(i) * L.cluster_w + L.cluster_w / 2;
    s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"13\" font-weight=\"bold\" text-anchor=\"middle\">{}</text>\n",
                     cx, L.plot_y1 + 18, XmlEscape(c.items[i]));
    if (!std::isnan(c.mos[i])) {
      s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"11\" fill=\"#444\" text-anchor=\"middle\">MOS {:.2f}</text>\n",
                       cx, L.plot_y1 + 34, c.mos[i]);
    }
    s += "</g>\n";
  }
  s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"13\" text-anchor=\"middle\">Item</text>\n",
                   (L.plot_x0 + L.plot_x1) / 2, L.plot_y1 + 54);
  // Legend, centred; entry widths estimated from the text length.
  std::vector<int> widths;
  int total = 0;
  for (const auto& l : c.legend) total += widths.emplace_back(22 + static_cast<int>(l.size()) * 7 + 14);
  int x = std::max(4, (L.width - total) / 2);
  for (int sc = 0; sc < scores; ++sc) {
    const Rgb col = ScoreColor(sc, scores);
    s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"14\" height=\"14\" fill=\"rgb({},{},{})\" stroke=\"#555\" "
                     "stroke-width=\"0.6\"/>\n",
                     x, L.legend_y - 11, col.r, col.g, col.b);
    s += fmt::format("<text x=\"{}\" y=\"{}\" font-size=\"12\">{}</text>\n", x + 19, L.legend_y, XmlEscape(c.legend[sc]));
    x += widths[sc];
  }
  s += "</svg>\n";
  return s;
}

cv::Mat RenderChartPng(const DistributionChart& c) {
  const Layout L = MakeLayout(c);
  const int scores = static_cast<int>(c.legend.size());
  cv::Mat img(L.height, L.width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const cv::Scalar black(0, 0, 0), grey(85, 85, 85), grid(224, 224, 224);
  auto text = [&](const std::string& str, int x, int y, double scale, int thickness, int align, cv::Scalar color) {
    // align: -1 left, 0 centre, 1 right; y is the baseline.
    const std::string a = Ascii(str);
    int base = 0;
    const cv::Size ts = cv::getTextSize(a, font, scale, thickness, &base);
    const int tx = align < 0 ? x : align == 0 ? x - ts.width / 2 : x - ts.width;
    cv::putText(img, a, {tx, y}, font, scale, color, thickness, cv::LINE_AA);
  };
  text(c.title, L.width / 2, 32, 0.62, 2, 0, black);
  for (double v = 0; v <= L.y_max + 1e-9; v += L.y_step) {
    const int y = L.Y(v);
    cv::line(img, {L.plot_x0, y}, {L.plot_x1, y}, v == 0 ? black : grid, 1, cv::LINE_AA);
    text(TickLabel(v, c.percent), L.plot_x0 - 6, y + 5, 0.42, 1, 1, black);
  }
  cv::line(img, {L.plot_x0, L.plot_y0}, {L.plot_x0, L.plot_y1}, black, 1, cv::LINE_AA);
  {
    // Rotated y-axis label: draw horizontally into a strip, rotate it 90 degrees counter-clockwise.
    const std::string label = YLabel(c.percent);
    int base = 0;
    const cv::Size ts = cv::getTextSize(label, font, 0.5, 1, &base);
    cv::Mat strip(ts.height + base + 4, ts.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
    cv::putText(strip, label, {2, ts.height + 2}, font, 0.5, black, 1, cv::LINE_AA);
    cv::Mat rotated;
    cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
    const int y = std::max(0, (L.plot_y0 + L.plot_y1) / 2 - rotated.rows / 2);
    if (y + rotated.rows <= img.rows && 8 + rotated.cols <= img.cols) {
      rotated.copyTo(img(cv::Rect(8, y, rotated.cols, rotated.rows)));
    }
  }
  for (std::size_t i = 0; i < c.items.size(); ++i) {
    for (int sc = 0; sc < scores; ++sc) {
      const double v = L.Value(c, static_cast<int>(i), sc);
      const int x = L.BarX(static_cast<int>(i), sc), y = L.Y(v);
      const Rgb col = ScoreColor(sc, scores);
      if (y < L.plot_y1) {
        cv::rectangle(img, cv::Rect(x, y, L.bar_w - 1, L.plot_y1 - y), cv::Scalar(col.b, col.g, col.r), cv::FILLED);
        cv::rectangle(img, cv::Rect(x, y, L.bar_w - 1, L.plot_y1 - y + 1), grey, 1);
      }
      if (v > 0 && L.bar_w >= 12) text(ValueLabel(v, c.percent), x + (L.bar_w - 1) / 2, y - 4, 0.34, 1, 0, black);
    }
    const int cx = L.plot_x0 + static_cast<int>(i) * L.cluster_w + L.cluster_w / 2;
    text(c.items[i], cx, L.plot_y1 + 20, 0.5, 2, 0, black);
    if (!std::isnan(c.mos[i])) text(fmt::format("MOS {:.2f}", c.mos[i]), cx, L.plot_y1 + 38, 0.4, 1, 0, grey);
  }
  text("Item", (L.plot_x0 + L.plot_x1) / 2, L.plot_y1 + 58, 0.48, 1, 0, black);
  std::vector<int> widths;
  int total = 0;
  for (const auto& l : c.legend) {
    int base = 0;
    total += widths.emplace_back(22 + cv::getTextSize(Ascii(l), font, 0.45, 1, &base).width + 16);
  }
  int x = std::max(4, (L.width - total) / 2);
  for (int sc = 0; sc < scores; ++sc) {
    const Rgb col = ScoreColor(sc, scores);
    cv::rectangle(img, cv::Rect(x, L.legend_y - 12, 14, 14), cv::Scalar(col.b, col.g, col.r), cv::FILLED);
    cv::rectangle(img, cv::Rect(x, L.legend_y - 12, 14, 14), grey, 1);
    text(c.legend[sc], x + 19, L.legend_y, 0.45, 1, -1, black);
    x += widths[sc];
  }
  return img;
}

std::vector<std::filesystem::path> WriteDistributionCharts(const SurveyReport& report, const std::filesystem::path& dir,
                                                           const ChartOptions& options) {
  EnsureDirectory(dir);
  const std::vector<DistributionChart> charts = MakeDistributionCharts(report, options);
  std::vector<std::filesystem::path> written;
  std::set<std::string> used;
  for (std::size_t g = 0; g < charts.size(); ++g) {
    const std::string stem =
        "distribution_" + (g < report.groups.size() ? Slug(report.groups[g].name) : std::string("overall"));
    // Distinct group names can share a slug ("A-B", "A B"): number the later ones.
    std::string base = stem;
    for (int n = 2; !used.insert(base).second; ++n) base = fmt::format("{}_{}", stem, n);
    const auto svg = dir / (base + ".svg"), png = dir / (base + ".png");
    WriteFileAtomically(svg, RenderChartSvg(charts[g]));
    const cv::Mat img = RenderChartPng(charts[g]);
    WriteAtomically(png, [&](const std::filesystem::path& tmp) {
      if (!cv::imwrite(tmp.string(), img)) throw InputError(png.string(), "cannot write PNG");
    });
    written.push_back(svg);
    written.push_back(png);
  }
  return written;
}

}  // namespace vitrine::survey
