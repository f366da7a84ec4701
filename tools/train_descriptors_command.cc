// `rcm train-descriptors --photos PACK --output DIR`: the descriptor stage
// (rcm/train/descriptor_trainer.h) on synthetic homography pairs, writing a
// whole RCM model whose matcher starts from the trained descriptors
// (DIR/model.safetensors), for `rcm match --weights` or `rcm train --init`.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <string>

#include <torch/torch.h>

#include "rcm/train/alike_teacher.h"
#include "rcm/train/descriptor_trainer.h"
#include "rcm/train/homography_pairs.h"
#include "rcm/util/check.h"
#include "rcm/util/cpus.h"
#include "tools/commands.h"
#include "tools/training_flags.h"

namespace rcm {
namespace {

struct TrainDescriptorsCommandOptions {
  std::string photos;
  std::string variant = "rcm";
  PairFlags pairs = [] {
    PairFlags p;
    p.max_scale = 3.0;  // the descriptors learn on milder scale changes than the matcher
    return p;
  }();
  int threads = 2;
  std::string teacher;
  std::string distill_loss = "l2";
  DescriptorStageOptions stage;
};

void RunTrainDescriptors(TrainDescriptorsCommandOptions o) {
  torch::set_num_threads(ThreadsOrAllCpus(o.threads));
  DescriptorStageOptions& s = o.stage;
  TrainerOptions& t = s.trainer;
  t.variant = ParseVariantFlag(o.variant);
  const HomographyPairOptions pairs = o.pairs.Parse();
  s.distill_type = ParseDistillationLossType(o.distill_loss);
  RCM_CHECK(s.distill_weight == 0 || !o.teacher.empty(),
            "--distill-weight > 0 needs --teacher (e.g. ../shared/pretrained/alike-l.safetensors)");
  s.Check();
  const PackPairs data = ReadPackPairs(o.photos, t.init_extractor, pairs);
  DescriptorTeacher teacher;
  if (!o.teacher.empty()) teacher = AlikeTeacher(o.teacher, torch::Device(t.device));
  std::cerr << "rcm train-descriptors: " << VariantName(t.variant) << ", " << data.train->Describe()
            << ", GT weight " << s.gt_weight << ", distillation weight " << s.distill_weight
            << (o.teacher.empty() ? "" : " (teacher " + o.teacher + ")") << std::endl;
  DescriptorTrainer trainer(s, data.train, data.val, teacher);
  const DescriptorStageResult r = trainer.Run();
  std::cerr << "rcm train-descriptors: " << r.steps << " steps in " << FormatDuration(r.seconds)
            << "; matcher initialised at temperature " << r.chosen_temperature
            << (r.proj_from_distillation ? " with proj from the distillation map" : "")
            << "; model written to " << r.model_path << std::endl;
}

}  // namespace

void AddTrainDescriptorsCommand(CLI::App& app) {
  auto o = std::make_shared<TrainDescriptorsCommandOptions>();
  DescriptorStageOptions& s = o->stage;
  TrainerOptions& t = s.trainer;
  // The stage's own defaults (issue 18's probe: batch 4, Adam 1e-3).
  t.batch_size = 4;
  t.lr = 1e-3;
  t.weight_decay = 0.01;
  t.warmup_steps = 50;
  t.final_lr_ratio = 0.05;
  t.steps = 1000;
  t.validate_every = 250;
  t.validation_pairs = 32;
  t.pad_keypoints_to = 0;
  t.workers = 1;
  s.cached_pairs = 400;
  CLI::App* cmd =
      app.add_subcommand(kTrainDescriptorsCommand.name, kTrainDescriptorsCommand.description);
  cmd->option_defaults()->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
  cmd->add_option("--photos", o->photos, "photo pack (.safetensors, see rcm pack)")->required();
  cmd->add_option("--output", t.output_dir,
                  "output folder (model.safetensors, log.csv, loss_curve.svg, stage.json)")
      ->required();
  cmd->add_flag("--force", t.force, "write into a non-empty --output");
  cmd->add_option("--variant", o->variant, "rcm or rcm-lite")->capture_default_str();
  AddScheduleFlags(cmd, t);
  cmd->add_option("--gt-weight", s.gt_weight, "weight of the dual-softmax NLL on GT cells (a)")
      ->capture_default_str();
  cmd->add_option("--temperature", s.temperature, "temperature of the dual softmax")
      ->capture_default_str();
  cmd->add_option("--teacher", o->teacher, "ALIKE weights (alike-n/l.safetensors) to distil from");
  cmd->add_option("--distill-weight", s.distill_weight, "weight of the distillation loss (b)")
      ->capture_default_str();
  cmd->add_option("--distill-loss", o->distill_loss, "l2 (squared error) or cosine")
      ->capture_default_str();
  cmd->add_option("--descriptor-gain", s.initial_descriptor_gain,
                  "merge_c starts at this multiple of its random initialisation")
      ->capture_default_str();
  cmd->add_option("--switch-weight", s.switch_weight, "weight of the switcher's loss")
      ->capture_default_str();
  cmd->add_option("--assignment-temperatures", s.assignment_temperatures,
                  "temperatures measured at validation; the best initialises the matcher")
      ->delimiter(',')
      ->multi_option_policy(CLI::MultiOptionPolicy::TakeAll)
      ->capture_default_str();
  cmd->add_flag("--proj-from-distillation,!--proj-identity", s.proj_from_distillation,
                "after distillation, let the matcher's proj start from the distillation map "
                "when it matches better (else the identity)")
      ->capture_default_str();
  cmd->add_option("--cached-pairs", s.cached_pairs,
                  "train on this many pairs cached once (frozen parts run once; 0: new pairs "
                  "every step)")
      ->capture_default_str();
  cmd->add_flag("--train-decoder", s.train_decoder,
                "train the decoder's 1/4 and 1/2 levels too (3x the step time)");
  AddPairFlags(cmd, o->pairs);
  cmd->add_option("--threads", o->threads, "LibTorch intra-op threads (0: one per CPU available)")
      ->capture_default_str();
  cmd->callback([o] { RunTrainDescriptors(*o); });
}

}  // namespace rcm
