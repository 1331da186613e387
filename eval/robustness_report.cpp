// The tables of `roadfuse robustness` (eval/robustness_report.h).
#include "eval/robustness_report.h"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "eval/format.h"

namespace roadfuse::eval {
namespace {

std::vector<std::string> views_of(const nlohmann::json& report) {
  std::vector<std::string> views = {"perspective"};
  for (const auto& model : report.at("models"))
    if (model.at("clean").contains("bev")) return {"perspective", "bev"};
  return views;
}

}  // namespace

void summarise_robustness(nlohmann::json& model, const std::vector<std::string>& corruptions,
               const std::vector<int>& severities) {
  for (const std::string view : {"perspective", "bev"}) {
    if (!model.at("clean").contains(view)) continue;
    const double clean = model.at("clean").at(view).at("maxf").get<double>();
    double sum_mean = 0, sum_relative = 0;
    int counted = 0;
    // Severity 0 is the identity: a check, not a corrupted score, so it is averaged only when a
    // run asked for nothing else.
    const bool only_identity =
        std::all_of(severities.begin(), severities.end(), [](int s) { return s == 0; });
    for (const std::string& name : corruptions) {
      nlohmann::json& c = model.at("corruptions").at(name);
      if (!c.at("applies").get<bool>()) continue;
      double sum = 0;
      int n = 0;
      for (int s : severities) {
        if (s == 0 && !only_identity) continue;
        const nlohmann::json& cell = c.at("severities").at(std::to_string(s));
        if (!cell.contains(view)) continue;
        sum += cell.at(view).at("maxf").get<double>();
        ++n;
      }
      if (n == 0) continue;
      const double mean = sum / n;
      c["mean_maxf"][view] = mean;
      c["relative"][view] = clean > 0 ? nlohmann::json(mean / clean) : nlohmann::json();
      sum_mean += mean;
      if (clean > 0) sum_relative += mean / clean;
      ++counted;
    }
    model["mean_maxf"][view] = counted ? nlohmann::json(sum_mean / counted) : nlohmann::json();
    model["mean_relative"][view] =
        counted && clean > 0 ? nlohmann::json(sum_relative / counted) : nlohmann::json();
  }
}

std::string robustness_markdown(const nlohmann::json& report) {
  std::ostringstream md;
  std::vector<std::string> names;
  for (const auto& c : report.at("corruptions")) names.push_back(c.at("name").get<std::string>());
  std::string severities;
  for (const auto& s : report.at("severities")) severities += (severities.empty() ? "" : ", ") + std::to_string(s.get<int>());
  md << "# Robustness\n\n"
     << "Test split, seed " << report.at("seed").get<uint64_t>() << ", severities " << severities
     << ". MaxF in %; a corruption's cell is the mean over its severities (1-5; severity 0, the "
        "identity, is listed per severity but not averaged); \"rel\" is relative "
        "robustness (corrupted MaxF / clean MaxF, in %); \"n/a\": the model has no input that "
        "the corruption changes. The mean columns average the corruptions that apply.\n";
  auto header = [&](const std::string& first) {
    md << "| Model | inputs | " << first;
    for (const auto& n : names) md << " | " << n;
    md << " | mean |\n|---|---|---:";
    for (std::size_t i = 0; i <= names.size(); ++i) md << "|---:";
    md << "|\n";
  };
  for (const std::string& view : views_of(report)) {
    const std::string title = view == "bev" ? "bird's-eye view" : "perspective view";
    // One table per measure: the clean MaxF, then each corruption's `cell` and the model's `mean`.
    auto table = [&](const std::string& heading, const char* clean_header, const char* cell,
                     const char* mean) {
      md << "\n## " << heading << ", " << title << "\n\n";
      header(clean_header);
      for (const auto& m : report.at("models")) {
        md << "| " << m.at("name").get<std::string>() << " | " << m.at("inputs").get<std::string>() << " | "
           << percent_text(m.at("clean").contains(view) ? m.at("clean").at(view).at("maxf") : nlohmann::json());
        for (const auto& n : names) {
          const auto& c = m.at("corruptions").at(n);
          md << " | " << (c.contains(cell) && c.at(cell).contains(view) ? percent_text(c.at(cell).at(view)) : "n/a");
        }
        md << " | " << (m.contains(mean) && m.at(mean).contains(view) ? percent_text(m.at(mean).at(view)) : "n/a") << " |\n";
      }
    };
    table("MaxF", "clean", "mean_maxf", "mean_maxf");
    table("Relative robustness (rel)", "clean MaxF", "relative", "mean_relative");
  }
  md << "\n## Per severity, perspective view (MaxF %)\n";
  for (const auto& m : report.at("models")) {
    md << "\n### " << m.at("name").get<std::string>() << "\n\n| corruption | parameter";
    for (const auto& s : report.at("severities")) md << " | " << s.get<int>();
    md << " | mean |\n|---|---";
    for (std::size_t i = 0; i <= report.at("severities").size(); ++i) md << "|---:";
    md << "|\n";
    for (const auto& c : report.at("corruptions")) {
      const std::string n = c.at("name").get<std::string>();
      const auto& mc = m.at("corruptions").at(n);
      md << "| " << n << " | " << c.at("parameter").get<std::string>();
      for (const auto& s : report.at("severities")) {
        const std::string key = std::to_string(s.get<int>());
        md << " | " << (mc.at("severities").contains(key) ? percent_text(mc.at("severities").at(key).at("perspective").at("maxf")) : "n/a");
      }
      md << " | " << (mc.contains("mean_maxf") ? percent_text(mc.at("mean_maxf").at("perspective")) : "n/a") << " |\n";
    }
  }
  return md.str();
}

std::string robustness_csv(const nlohmann::json& report) {
  // Long format: one row per model, view, corruption and severity ("clean" and "mean" rows too).
  std::ostringstream csv;
  csv << "model,inputs,view,corruption,severity,maxf,ap,precision,recall,iou,relative\n";
  auto number = [](const nlohmann::json& v) {
    if (v.is_null()) return std::string("n/a");
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6f", v.get<double>());
    return std::string(buf);
  };
  auto metrics = [&](const nlohmann::json& m) {
    return number(m.at("maxf")) + "," + number(m.at("ap")) + "," + number(m.at("precision")) + "," +
           number(m.at("recall")) + "," + number(m.at("iou"));
  };
  for (const auto& m : report.at("models")) {
    const std::string prefix = m.at("name").get<std::string>() + "," + m.at("inputs").get<std::string>() + ",";
    for (const std::string view : {"perspective", "bev"}) {
      if (!m.at("clean").contains(view)) continue;
      const double clean = m.at("clean").at(view).at("maxf").get<double>();
      csv << prefix << view << ",clean,0," << metrics(m.at("clean").at(view)) << ",1.000000\n";
      for (const auto& c : report.at("corruptions")) {
        const std::string n = c.at("name").get<std::string>();
        const auto& mc = m.at("corruptions").at(n);
        for (const auto& s : report.at("severities")) {
          const std::string key = std::to_string(s.get<int>());
          csv << prefix << view << "," << n << "," << key << ",";
          if (!mc.at("applies").get<bool>() || !mc.at("severities").at(key).contains(view)) {
            csv << "n/a,n/a,n/a,n/a,n/a,n/a\n";
            continue;
          }
          const auto& cell = mc.at("severities").at(key).at(view);
          csv << metrics(cell) << ","
              << (clean > 0 ? number(cell.at("maxf").get<double>() / clean) : "n/a") << "\n";
        }
        const bool has = mc.contains("mean_maxf") && mc.at("mean_maxf").contains(view);
        csv << prefix << view << "," << n << ",mean," << (has ? number(mc.at("mean_maxf").at(view)) : "n/a")
            << ",,,,," << (has ? number(mc.at("relative").at(view)) : "n/a") << "\n";
      }
      const bool has = m.contains("mean_maxf") && m.at("mean_maxf").contains(view);
      csv << prefix << view << ",mean,mean," << (has ? number(m.at("mean_maxf").at(view)) : "n/a") << ",,,,,"
          << (has ? number(m.at("mean_relative").at(view)) : "n/a") << "\n";
    }
  }
  return csv.str();
}

}  // namespace roadfuse::eval
