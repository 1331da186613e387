// Model-free report arithmetic of the ensemble and robustness commands on in-memory reports:
// the mean of the members (eval/ensemble_report.h) and the robustness summary
// (eval/robustness_report.h), against values worked out by hand.
#include <catch2/catch.hpp>
#include <nlohmann/json.hpp>

#include "eval/ensemble_report.h"
#include "eval/format.h"
#include "eval/robustness_report.h"

using namespace roadfuse::eval;
using nlohmann::json;

namespace {

json scores(double maxf, double precision) {
  return {{"maxf", maxf}, {"ap", maxf - 0.01}, {"precision", precision}, {"recall", 0.9}, {"iou", 0.8}};
}

// A robustness row: clean MaxF 0.8 (perspective only); corruption "a" at severities 0..2.
json robustness_row() {
  json row;
  row["clean"]["perspective"] = {{"maxf", 0.8}};
  row["corruptions"]["a"] = {{"applies", true},
                             {"severities",
                              {{"0", {{"perspective", {{"maxf", 0.8}}}}},
                               {"1", {{"perspective", {{"maxf", 0.6}}}}},
                               {"2", {{"perspective", {{"maxf", 0.4}}}}}}}};
  row["corruptions"]["b"] = {{"applies", false}, {"severities", json::object()}};
  return row;
}

}  // namespace

TEST_CASE("eval: the mean of ensemble members, per view and category every member has", "[eval][ensemble]") {
  json members = json::array();
  members.push_back({{"scores", {{"perspective", {{"all", scores(0.9, 0.8)}, {"um", scores(0.8, 0.7)}}}}}});
  members.push_back({{"scores", {{"perspective", {{"all", scores(0.7, 0.6)}}}, {"bev", {{"all", scores(0.5, 0.5)}}}}}});
  const json mean = mean_of_members(members);
  CHECK(mean.at("perspective").at("all").at("maxf").get<double>() == Approx(0.8));
  CHECK(mean.at("perspective").at("all").at("precision").get<double>() == Approx(0.7));
  CHECK(mean.at("perspective").at("all").at("ap").get<double>() == Approx(0.79));
  CHECK_FALSE(mean.at("perspective").contains("um"));  // the second member has no um
  CHECK_FALSE(mean.contains("bev"));                   // nor the first a BEV view
}

TEST_CASE("eval: robustness summary: mean over severities 1-5, relative to clean", "[eval][robustness]") {
  json row = robustness_row();
  summarise_robustness(row, {"a", "b"}, {0, 1, 2});
  // Severity 0, the identity, is not averaged: (0.6 + 0.4) / 2.
  CHECK(row.at("corruptions").at("a").at("mean_maxf").at("perspective").get<double>() == Approx(0.5));
  CHECK(row.at("corruptions").at("a").at("relative").at("perspective").get<double>() == Approx(0.625));
  CHECK_FALSE(row.at("corruptions").at("b").contains("mean_maxf"));  // does not apply
  CHECK(row.at("mean_maxf").at("perspective").get<double>() == Approx(0.5));
  CHECK(row.at("mean_relative").at("perspective").get<double>() == Approx(0.625));
  CHECK_FALSE(row.at("mean_maxf").contains("bev"));
}

TEST_CASE("eval: a robustness run of severity 0 alone summarises severity 0, not n/a", "[eval][robustness]") {
  json row = robustness_row();
  summarise_robustness(row, {"a"}, {0});
  CHECK(row.at("corruptions").at("a").at("mean_maxf").at("perspective").get<double>() == Approx(0.8));
  CHECK(row.at("mean_relative").at("perspective").get<double>() == Approx(1.0));
  CHECK(percent_text(row.at("mean_maxf").at("perspective")) == "80.00");
  CHECK(percent_text(json()) == "n/a");
}
