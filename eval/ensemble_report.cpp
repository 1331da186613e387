// The tables of `roadfuse ensemble` (eval/ensemble_report.h).
#include "eval/ensemble_report.h"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <utility>
#include <vector>

#include "eval/format.h"
#include "eval/report.h"

namespace roadfuse::eval {

nlohmann::json mean_of_members(const nlohmann::json& members) {
  nlohmann::json out = nlohmann::json::object();
  const nlohmann::json& first = members.front().at("scores");
  for (const auto& [view, categories] : first.items())
    for (const auto& [category, metrics] : categories.items()) {
      bool everywhere = true;
      for (const auto& m : members)
        everywhere &= m.at("scores").contains(view) && m.at("scores").at(view).contains(category);
      if (!everywhere) continue;
      nlohmann::json mean = nlohmann::json::object();
      for (const char* key : {"maxf", "ap", "precision", "recall", "iou"}) {
        double sum = 0;
        for (const auto& m : members) sum += m.at("scores").at(view).at(category).at(key).get<double>();
        mean[key] = sum / static_cast<double>(members.size());
      }
      out[view][category] = mean;
    }
  return out;
}


namespace {

// (label, scores) rows: the ensemble, each member, then the members' mean.
std::vector<std::pair<std::string, const nlohmann::json*>> report_rows(const nlohmann::json& report) {
  std::vector<std::pair<std::string, const nlohmann::json*>> rows;
  rows.push_back({"ensemble (" + report.at("method").get<std::string>() + ")", &report.at("ensemble").at("scores")});
  for (const auto& m : report.at("members")) rows.push_back({m.at("name").get<std::string>(), &m.at("scores")});
  rows.push_back({"mean of members", &report.at("mean_of_members")});
  return rows;
}

}  // namespace

std::string ensemble_markdown(const nlohmann::json& report) {
  std::ostringstream md;
  const std::size_t members = report.at("members").size();
  md << "# Ensemble\n\n" << members << " members merged by `" << report.at("method").get<std::string>()
     << "` on " << report.at("frames").size() << " "
     << (report.value("split", std::string("test")) == "val" ? "validation" : "test")
     << " frames. In %, the KITTI devkit's metrics at each row's MaxF threshold; \"mean of "
        "members\" averages the member rows (for the folds of a cv run: the mean of folds).\n\n";
  md << "| member | inputs | topology | val MaxF | threshold |"
     << (report.at("members").front().contains("weight") ? " weight |" : "") << "\n|---|---|---|---:|---:|"
     << (report.at("members").front().contains("weight") ? "---:|" : "") << "\n";
  for (const auto& m : report.at("members")) {
    md << "| " << m.at("name").get<std::string>() << " | " << m.at("inputs").get<std::string>() << " | "
       << m.at("topology").get<std::string>() << " | "
       << (m.at("val_maxf").get<double>() > 0 ? percent_text(m.at("val_maxf")) : std::string("-")) << " | "
       << m.at("threshold_byte").get<int>() << "/255 |";
    if (m.contains("weight")) {
      char buf[32];
      std::snprintf(buf, sizeof buf, " %.4f |", m.at("weight").get<double>());
      md << buf;
    }
    md << "\n";
  }
  const auto rows = report_rows(report);
  for (const char* view : {"perspective", "bev"}) {
    if (!report.at("ensemble").at("scores").contains(view)) continue;
    const std::string title = std::string(view) == "bev" ? "bird's-eye view" : "perspective view";
    std::vector<std::string> categories;
    for (const auto& [c, v] : report.at("ensemble").at("scores").at(view).items()) categories.push_back(c);
    if (categories.empty()) continue;
    categories = ordered_categories(categories);
    // "all" first: the headline table.
    std::rotate(categories.begin(), categories.end() - 1, categories.end());
    for (const std::string& category : categories) {
      md << "\n## " << category << ", " << title << "\n\n| | PRE | REC | MaxF | AP | IoU |\n|---|---:|---:|---:|---:|---:|\n";
      for (const auto& [label, scores] : rows) {
        if (!scores->contains(view) || !scores->at(view).contains(category)) continue;
        const nlohmann::json& s = scores->at(view).at(category);
        md << "| " << label << " | " << percent_text(s.at("precision")) << " | " << percent_text(s.at("recall")) << " | "
           << percent_text(s.at("maxf")) << " | " << percent_text(s.at("ap")) << " | " << percent_text(s.at("iou")) << " |\n";
      }
    }
  }
  if (report.at("ensemble").contains("indices")) {
    const nlohmann::json& e = report.at("ensemble");
    char buf[256];
    std::snprintf(buf, sizeof buf,
                  "\n## Confidence indices (kernel_size %d, alpha %g, L_C %.4f)\n\n| view | mean I1 | mean I2 |\n|---|---:|---:|\n",
                  e.at("kernel_size").get<int>(), e.at("alpha").get<double>(), e.at("level").get<double>());
    md << buf;
    for (const auto& [view, idx] : e.at("indices").items()) {
      std::snprintf(buf, sizeof buf, "| %s | %.4f | %.4f |\n", view.c_str(), idx.at("mean_i1").get<double>(),
                    idx.at("mean_i2").get<double>());
      md << buf;
    }
  }
  return md.str();
}

std::string ensemble_csv(const nlohmann::json& report) {
  std::ostringstream csv;
  csv << "view,category,row,precision,recall,maxf,ap,iou\n";
  char buf[512];
  for (const auto& [label, scores] : report_rows(report))
    for (const auto& [view, categories] : scores->items())
      for (const auto& [category, s] : categories.items()) {
        std::snprintf(buf, sizeof buf, "%s,%s,\"%s\",%.6f,%.6f,%.6f,%.6f,%.6f\n", view.c_str(), category.c_str(),
                      label.c_str(), s.at("precision").get<double>(), s.at("recall").get<double>(),
                      s.at("maxf").get<double>(), s.at("ap").get<double>(), s.at("iou").get<double>());
        csv << buf;
      }
  return csv.str();
}

}  // namespace roadfuse::eval
