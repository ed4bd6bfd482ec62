// Embedding motionspace in a C++ program: pose a body, decode a motion from a latent code and
// train briefly with a progress callback. `embed_motionspace [RUN_DIR]` decodes z = 0 of a trained
// run when one is given.
#include <motionspace/body/body_spec.h>
#include <motionspace/data/motion_dataset.h>
#include <motionspace/data/synthetic_locomotion.h>
#include <motionspace/motion/motion.h>
#include <motionspace/process.h>
#include <motionspace/train/trainer.h>

#include <cstdio>
#include <filesystem>

int main(int argc, char** argv) {
  motionspace::configure_memory_allocator();  // opt-in: keep freed pages (process.h)
  motionspace::BodyModel body = motionspace::load_body("procedural");

  // 1. One body in the rest pose, 1 m up.
  const auto betas = torch::zeros({1, body->num_betas()});
  const auto rotations = torch::eye(3).expand({1, body->num_joints(), 3, 3});
  const auto posed = body->forward(betas, rotations, torch::tensor({{0.0f, 1.0f, 0.0f}}));
  std::printf("body: %lld vertices, %lld joints\n", static_cast<long long>(posed.vertices.size(1)),
              static_cast<long long>(posed.joints.size(1)));

  // 2. A motion space: a trained run, or a two-epoch run on synthetic motions.
  std::string run_dir = argc > 1 ? argv[1] : (std::filesystem::temp_directory_path() / "motionspace_embedding_run").string();
  if (argc <= 1) {
    motionspace::SyntheticOptions data_options;
    data_options.count = 24;
    const auto data = motionspace::anchor_dataset(motionspace::synthesize_locomotion(*body, data_options), *body);
    motionspace::TrainConfig config;
    config.epochs_phase1 = 2;
    config.epochs_phase2 = 0;
    config.model.latent_dim(16).hidden(64);
    config.init_components = 16;
    motionspace::TrainRunOptions run;
    run.run_dir = run_dir;
    motionspace::StopOnSignals stop;  // opt-in: Ctrl-C saves last.pt and returns
    run.stop = &stop.requested();
    run.callback = [](const motionspace::TrainProgress& p) {
      if (p.end_of_epoch) std::printf("phase %d epoch %d/%d: validation %.1f mm\n", p.phase, p.epoch, p.epochs, p.val_mm);
      return motionspace::CallbackReturn::kContinue;
    };
    std::printf("%s\n", motionspace::train(data, *body, config, run).brief_report().c_str());
  }
  motionspace::TrainedModel trained = motionspace::load_trained_model(run_dir);
  torch::NoGradGuard no_grad;
  const auto z = torch::zeros({1, trained.model->options().latent_dim()});
  const motionspace::DecodedMotion chi = trained.model->decode(z, betas);
  const auto meshes = motionspace::anchor_meshes(*body, chi.theta, chi.gamma, betas);
  std::printf("decoded: %lld anchors over %.2f s, meshes [%lld,%lld,%lld,3]\n", static_cast<long long>(chi.tau.size(1)),
              chi.tau[0][-1].item<double>(), static_cast<long long>(meshes.size(0)), static_cast<long long>(meshes.size(1)),
              static_cast<long long>(meshes.size(2)));
  return 0;
}
