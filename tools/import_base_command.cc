// `rcm import-base FILE --output BASE`: converts a pretrained encoder and
// detector (MagicPoint with its BatchNorms folded, SuperPoint in Magic Leap's
// layout, or an RCM model's extractor) into RCM's `extractor.*` names
// (rcm/model/extractor_base.h), for `rcm train --init-extractor` and for
// inspection. `rcm train --init-extractor` also reads the original files
// directly; this writes the converted tensors once, as float32 safetensors.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "rcm/io/safetensors.h"
#include "rcm/model/extractor_base.h"
#include "rcm/util/check.h"
#include "tools/commands.h"

namespace rcm {
namespace {

namespace fs = std::filesystem;

struct ImportBaseOptions {
  std::string input, output;
  bool force = false;
};

void RunImportBase(const ImportBaseOptions& o) {
  std::error_code ec;
  RCM_CHECK(fs::exists(o.input, ec), "base file ", o.input, " does not exist");
  if (fs::exists(o.output, ec)) {
    RCM_CHECK(!fs::equivalent(o.input, o.output, ec),
              "refusing to write --output over the input ", o.input);
    RCM_CHECK(o.force, "output ", o.output, " exists; pass --force to replace it");
  }
  const auto dir = fs::path(o.output).parent_path();
  RCM_CHECK(dir.empty() || fs::is_directory(dir), "cannot write ", o.output, ": folder ",
            dir.string(), " does not exist");
  const ExtractorBase base = ReadExtractorBase(o.input);
  std::string modules;
  for (const auto& m : base.modules) modules += (modules.empty() ? "" : " ") + m;
  WriteSafetensors(o.output, base.tensors,
                   {{"format", "rcm-extractor-base-1"},
                    {"layout", BaseLayoutName(base.layout)},
                    {"source", fs::path(o.input).filename().string()},
                    {"modules", modules}});
  std::cout << "rcm import-base: " << BaseLayoutName(base.layout) << " base, "
            << base.tensors.size() << " tensors (" << modules << ")"
            << (base.layout == BaseLayout::kMagicPoint ? ", BatchNorms folded" : "")
            << (base.has_descriptor_head() ? "" : "; no descriptor head (rcm train trains it)")
            << ", written to " << o.output << std::endl;
}

}  // namespace

void AddImportBaseCommand(CLI::App& app) {
  auto o = std::make_shared<ImportBaseOptions>();
  CLI::App* cmd = app.add_subcommand(kImportBaseCommand.name, kImportBaseCommand.description);
  cmd->add_option("input", o->input, "MagicPoint / SuperPoint / RCM safetensors file")->required();
  cmd->add_option("--output", o->output, "converted base (safetensors)")->required();
  cmd->add_flag("--force", o->force, "replace an existing --output");
  cmd->callback([o] { RunImportBase(*o); });
}

}  // namespace rcm
