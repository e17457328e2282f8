#include "vitrine/survey/simulate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "vitrine/core/error.h"

namespace vitrine::survey {

namespace {

// SplitMix64: tiny, well-mixed and fully specified, so the sample data is reproducible everywhere.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t Next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform() { return (Next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double Normal() {                                         // Box-Muller
    const double u1 = 1.0 - Uniform(), u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  std::uint64_t state_;
};

}  // namespace

void SimulationOptions::Check() const {
  ProblemList p("survey simulation options");
  p.Require(respondents >= 1 && respondents <= 1000000, "respondents must be within 1..1000000");
  p.Require(stages >= 1 && stages <= 100, "stages must be within 1..100");
  p.Require(missing_rate >= 0 && missing_rate < 1, "missing_rate must be within [0, 1)");
  p.Require(general_loading >= 0 && general_loading <= 1, "general_loading must be within [0, 1]");
  p.Require(item_noise >= 0, "item_noise must be >= 0");
  p.ThrowIfAny();
}

RawResponses SimulateResponses(const Questionnaire& q, const SimulationOptions& options) {
  options.Check();
  q.Validate("questionnaire");
  Rng params(options.seed * 0x2545F4914F6CDD1Dull + 17);
  Rng rng(options.seed);

  const std::vector<const Item*> items = q.AllItems();
  const double lo = q.scale.min, hi = q.scale.max, span = hi - lo;
  // Per item: mean around 70-85% of the scale (visitors tend to like what they try), loading, noise.
  // Items differ in how clearly they measure their group (noise factor 0.7-1.6), so groups differ in alpha.
  std::vector<double> centre, loading, noise;
  for (std::size_t i = 0; i < items.size(); ++i) {
    centre.push_back(lo + span * (0.62 + 0.2 * params.Uniform()));
    loading.push_back(span * (0.16 + 0.06 * params.Uniform()));
    noise.push_back(options.item_noise * (0.7 + 0.9 * params.Uniform()));
  }

  RawResponses raw;
  raw.source = fmt::format("simulated(seed={})", options.seed);
  const std::string id_col = q.demographics.id.empty() ? "respondent" : q.demographics.id;
  const std::string stage_col = q.demographics.stage.empty() ? "stage" : q.demographics.stage;
  const std::string age_col = q.demographics.age.empty() ? "age" : q.demographics.age;
  const std::string sex_col = q.demographics.sex.empty() ? "sex" : q.demographics.sex;
  raw.columns = {id_col, stage_col, age_col, sex_col};
  for (const Item* it : items) raw.columns.push_back(it->column);

  const double gl = options.general_loading, gu = std::sqrt(1 - gl * gl);
  for (int r = 0; r < options.respondents; ++r) {
    const int stage = r * options.stages / options.respondents;
    std::vector<std::string> cells = {fmt::format("R{:03d}", r + 1), fmt::format("stage {}", stage + 1)};
    // Later stages recruit a slightly older public (first: students, then general visitors).
    const double age = std::clamp(std::round(22.0 + 7.0 * stage + 6.0 * std::abs(rng.Normal())), 16.0, 80.0);
    cells.push_back(fmt::format("{:.0f}", age));
    cells.push_back(rng.Uniform() < 0.48 ? "M" : "F");
    const double general = rng.Normal();
    std::size_t idx = 0;
    for (const auto& g : q.groups) {
      const double factor = gl * general + gu * rng.Normal();
      for (const auto& item : g.items) {
        const double y = centre[idx] + loading[idx] * (factor + noise[idx] * rng.Normal());
        double v = std::clamp(std::round(y), lo, hi);
        if (item.reversed) v = lo + hi - v;
        const bool missing = rng.Uniform() < options.missing_rate;
        cells.push_back(missing ? "" : fmt::format("{:.0f}", v));
        ++idx;
      }
    }
    raw.rows.push_back({fmt::format("row {}", r + 1), std::move(cells)});
  }
  return raw;
}

std::string SimulateResponsesCsv(const Questionnaire& q, const SimulationOptions& options) {
  const RawResponses raw = SimulateResponses(q, options);
  std::vector<std::vector<std::string>> rows;
  for (const auto& r : raw.rows) rows.push_back(r.cells);
  return ToCsv(raw.columns, rows);
}

}  // namespace vitrine::survey
