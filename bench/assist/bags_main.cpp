// unveil_assist_bags: writes a set of labelled bags (NRRD) and their labels (labels.json) for the candidate bench.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include <nlohmann/json.hpp>

#include "bench/assist/assist_bags.h"
#include "vector/nrrd_writer.h"

using namespace unveil;
using namespace unveil::assist_bench;

namespace {

constexpr const char* kUsage =
    "usage: unveil_assist_bags --set fit|measure --out DIR [--threat-bags N] [--clean-bags M] [--first K]\n"
    "                          [--dims 256] [--spec PACKING.json] [--data-root DIR] [--view VIEW.json] [--threads N]\n"
    "Threat bag i of a set has seed first + i, clean bag j first + 500 + j (fit: 1000-1999, measure: 5000-5999).\n"
    "--first K starts at threat bag K and clean bag K. Writes DIR/SET-SEED.nrrd (the bag), DIR/SET-SEED-without.nrrd\n"
    "(a threat bag without its threat), DIR/labels.json and DIR/fit-bags.json (the list `unveil assist fit` takes).\n";

void writeJson(const std::filesystem::path& path, const nlohmann::json& j) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    f << j.dump(1) << "\n";
    if (!f) throw std::runtime_error("cannot write " + tmp.string());
  }
  std::filesystem::rename(tmp, path);
}

// labels.json, and fit-bags.json: the same bags as `unveil assist fit --bags` takes them (file, threat box).
void writeLabels(const std::filesystem::path& out, const nlohmann::json& header, const nlohmann::json& bags) {
  writeJson(out / "labels.json", {{"generator", header}, {"bags", bags}});
  nlohmann::json list = nlohmann::json::array();
  for (const auto& b : bags) {
    nlohmann::json entry{{"file", b.at("file")}};
    if (b.at("hasThreat").get<bool>()) entry["threatBoxMm"] = {b.at("boxMinMm"), b.at("boxMaxMm")};
    list.push_back(entry);
  }
  writeJson(out / "fit-bags.json", {{"bags", list}});
}

}  // namespace

int main(int argc, char** argv) {
  try {
    GeneratorSettings settings;
    settings.spec = UNVEIL_SOURCE_DIR "/examples/packs/real-items-bag.json";
    const BagSetInfo* set = nullptr;
    std::filesystem::path out;
    int threatBags = 40, cleanBags = 20, first = 0;
    std::string command = "unveil_assist_bags";
    // The default view a hidden threat hides from, on screen as by the placement's rays.
    std::filesystem::path view = UNVEIL_SOURCE_DIR "/examples/packs/real-items-default.json";
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      command += " " + a;
      auto next = [&]() -> std::string {
        if (i + 1 >= argc) throw std::runtime_error(a + " needs a value");
        command += std::string(" ") + argv[i + 1];
        return argv[++i];
      };
      if (a == "--set") {
        const std::string name = next();
        set = bagSetByName(name);
        if (!set) throw std::runtime_error("--set must be fit or measure, not " + name);
      } else if (a == "--out") out = next();
      else if (a == "--threat-bags") threatBags = std::stoi(next());
      else if (a == "--clean-bags") cleanBags = std::stoi(next());
      else if (a == "--first") first = std::stoi(next());
      else if (a == "--dims") settings.dims = std::stoi(next());
      else if (a == "--spec") settings.spec = next();
      else if (a == "--data-root") settings.dataRoot = next();
      else if (a == "--threads") settings.threads = std::stoi(next());
      else if (a == "--view") view = next();
      else {
        std::fputs(kUsage, stderr);
        return 2;
      }
    }
    if (!set || out.empty()) {
      std::fputs(kUsage, stderr);
      return 2;
    }
    if (first < 0 || threatBags < 0 || cleanBags < 0 || first + threatBags > kMaxBagsPerKind || first + cleanBags > kMaxBagsPerKind) {
      throw std::runtime_error("bag indices must lie in [0, " + std::to_string(kMaxBagsPerKind) + ")");
    }
    settings.view = readViewFile(view);
    std::filesystem::create_directories(out);
    const BagGenerator generator(settings);
    const nlohmann::json header{{"command", command}, {"set", set->name}, {"firstSeed", set->firstSeed},
                                {"lastSeed", set->lastSeed}, {"dims", settings.dims},
                                {"spacingMm", GeneratorSettings::kGridEdgeMm / static_cast<float>(settings.dims)},
                                {"spec", settings.spec.filename().string()}, {"view", view.filename().string()}};
    nlohmann::json bags = nlohmann::json::array();
    auto write = [&](GeneratedBag& bag) {
      const std::string stem = std::string(set->name) + "-" + std::to_string(bag.label.seed);
      vector::NrrdWriteOptions options;
      options.gzip = true;
      options.keyValues = bag.keyValues;
      bag.label.file = stem + ".nrrd";
      vector::writeNrrd(out / bag.label.file, bag.volume, options);
      if (bag.without) {
        bag.label.withoutFile = stem + "-without.nrrd";
        vector::writeNrrd(out / bag.label.withoutFile, *bag.without, options);
      }
      bags.push_back(labelJson(bag.label));
      writeLabels(out, header, bags);
    };
    for (int i = first; i < first + threatBags; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      GeneratedBag bag = generator.threatBag(*set, i);
      write(bag);
      std::fprintf(stderr, "threat bag %d (seed %u, layout %d): %s %s, visible %.3f (hidden %.3f, occluded %.3f), seen %.3f, %.1f s\n",
                   i, bag.label.seed, bag.label.layout, bag.label.threat.c_str(), hidingName(bag.label.hiding),
                   static_cast<double>(bag.label.visibleShare), static_cast<double>(bag.label.hiddenShare),
                   static_cast<double>(bag.label.occludedShare), static_cast<double>(bag.label.seenShare),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    for (int i = first; i < first + cleanBags; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      GeneratedBag bag = generator.cleanBag(*set, i);
      write(bag);
      std::fprintf(stderr, "clean bag %d (seed %u): %zu decoys, %.1f s\n", i, bag.label.seed, bag.label.decoys.size(),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "unveil_assist_bags: %s\n", e.what());
    return 1;
  }
}
