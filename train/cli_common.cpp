// Option boilerplate shared by the subcommands that run configs (declared in train/cli.h).
#include "train/cli.h"

#include <sstream>
#include <stdexcept>

#include "train/interrupt.h"

namespace roadfuse::cli {

void add_run_options(CLI::App* cmd, RunArgs& args, const std::string& input_help,
                     const std::string& set_example, const std::string& out_help) {
  cmd->add_option(args.input_name(), args.input, input_help)->required();
  cmd->add_option("--set", args.overrides, "Override a config key: --set " + set_example + " (repeatable)");
  cmd->add_option("--out", args.out, out_help);
  add_strict_flag(cmd, args.strict);
}

CLI::Option* add_strict_flag(CLI::App* cmd, bool& strict) {
  return cmd->add_flag("--strict", strict,
                       "Refuse a frame without LiDAR coverage (0 points, or fewer than 3 in the "
                       "image) when the inputs use LiDAR; default: a warning naming the frame");
}

void exit_if_interrupted() {
  if (train::interrupt_requested()) throw ExitCode{128 + train::interrupt_signal()};
}

std::vector<double> parse_number_list(const std::string& text, const std::string& what) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size())
      throw std::runtime_error(what + ": \"" + item + "\" is not a number (one per member, comma-separated)");
    out.push_back(v);
  }
  return out;
}

}  // namespace roadfuse::cli
