#include <algorithm>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "commands.h"
#include "graspmap/core/error.h"
#include "graspmap/core/paths.h"

namespace {

// Edit distance (insertions, deletions, substitutions, adjacent swaps), for suggestions.
std::size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i)
    for (std::size_t j = 1; j <= b.size(); ++j) {
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1)});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[a.size()][b.size()];
}

// The closest of names to word, if close enough to be a typo.
std::string Closest(const std::string& word, const std::vector<std::string>& names) {
  std::string best;
  std::size_t best_d = std::max<std::size_t>(2, word.size() / 3) + 1;
  for (const auto& n : names)
    if (const std::size_t d = EditDistance(word, n); d < best_d) best_d = d, best = n;
  return best;
}

// After a parse error: a subcommand or a long option that looks like a typo of a known
// one gets a suggestion (issue 42: `graspmap biuld` said only "A subcommand is required").
void Suggest(CLI::App& app, int argc, char** argv) {
  CLI::App* at = &app;
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (word.rfind("--", 0) == 0) {
      const std::string name = word.substr(0, word.find('='));
      std::vector<std::string> options;
      for (CLI::App* a = at; a != nullptr; a = a->get_parent())
        for (const CLI::Option* o : a->get_options())
          for (const auto& l : o->get_lnames()) options.push_back("--" + l);
      if (std::find(options.begin(), options.end(), name) != options.end()) continue;
      if (const std::string s = Closest(name, options); !s.empty()) std::fprintf(stderr, "graspmap: did you mean %s?\n", s.c_str());
      return;
    }
    if (word.rfind("-", 0) == 0) continue;
    const auto subs = at->get_subcommands([](const CLI::App*) { return true; });
    if (subs.empty()) continue;  // a positional argument
    std::vector<std::string> names;
    CLI::App* next = nullptr;
    for (CLI::App* sub : subs) {
      names.push_back(sub->get_name());
      if (sub->get_name() == word) next = sub;
    }
    if (next == nullptr) {
      if (const std::string s = Closest(word, names); !s.empty())
        std::fprintf(stderr, "graspmap: unknown command \"%s\"; did you mean \"%s\"?\n", word.c_str(), s.c_str());
      return;
    }
    at = next;
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"graspmap: graspability maps for multi-finger hands (Hertkorn 2015, Ch. 3-4)", "graspmap"};
  app.set_version_flag("--version", "graspmap " + graspmap::Version());
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Log progress to stderr");
  app.parse_complete_callback([&] { spdlog::set_level(verbose ? spdlog::level::info : spdlog::level::warn); });
  graspmap::cli::RegisterHandCommands(app);
  graspmap::cli::RegisterObjectCommands(app);
  graspmap::cli::RegisterQualityCommand(app);
  graspmap::cli::RegisterIcrCommand(app);
  graspmap::cli::RegisterPlanCommand(app);
  graspmap::cli::RegisterBuildCommands(app);
  graspmap::cli::RegisterStatsCommands(app);
  graspmap::cli::RegisterReportCommand(app);
  graspmap::cli::RegisterVerifyCommand(app);
  graspmap::cli::RegisterServerCommands(app);
  graspmap::cli::RegisterExportCommand(app);
  graspmap::cli::RegisterViewCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    if (code != 0) Suggest(app, argc, argv);
    return code;
  } catch (const graspmap::Error& e) {
    std::fprintf(stderr, "graspmap: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "graspmap: internal error: %s\n", e.what());
    return 2;
  }
  return 0;
}
